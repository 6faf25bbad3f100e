"""The object labeller reproduces the labels of its first (un-staged) implementation, on any CPU.

``data/antipodal_reference.npz`` holds the labels that ``label_object`` wrote before the staged ray
casting of issue #14 (commit 81ae241) for :data:`REFERENCE_POINTS` label points on each of the
:func:`reference_objects`: a capsule (curved and cylindrical), a torus (a hole: rays that start inside
the object, palm contacts) and a box (flat faces, grazing rays), each with the evaluator points of its
dense mesh. Regenerate it only on purpose, with ``python tests/labels/test_labels_reference.py`` run on
the implementation the labels must match.

The file was recorded on one machine; Embree's SIMD kernels, BLAS (face normals, view cosines) and
numpy's trigonometry may round differently on another CPU, so the labels are compared by criteria that
such rounding cannot break (issue 26): the same label points, widths within one float16 step, and at
most :data:`LABEL_FLIPS_MAX` entries per object whose score or collision differs. Bit-identity of the
staged and the first labeller is checked where both run on one machine: ``benchmarks/bench_labels.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from edgegrasp.labels.antipodal import AntipodalConfig, GraspLabels, label_object
from edgegrasp.labels.eval_points import voxel_average
from edgegrasp.synth.objects import dense_mesh

REFERENCE_FILE = Path(__file__).parent / "data" / "antipodal_reference.npz"
"""Recorded labels of the reference objects (about 100 kB)."""
REFERENCE_POINTS = 4
"""Label points per reference object (farthest-point sampled), enough to reach every code path."""
REFERENCE_SEED = 3
"""Seed of the label-point sampling."""
REFERENCE_BATCH = 1000
"""Orientations per batch: smaller than the default so that batches split points and views."""
POINT_TOL_M = 1e-6
"""Label points are float32 surface samples (float32 step 4e-9 m here): 1 µm lets the sampling round
to the neighbouring float32 and still fails any other choice of points."""
WIDTH_TOL_M = 1e-4
"""Widths are stored in float16, whose step is 6.1e-5 m at 0.06-0.1 m: a ray hit moved by rounding can
round a width to the neighbouring float16 (an 8-ulp perturbation of every rotation, or of every hit
distance and normal, moved up to 16 of 57,600 widths by exactly one step); a real change moves mm."""
LABEL_FLIPS_MAX = 8
"""Entries (of 57,600 per object) whose score or collision may differ, or whose width is off by more
than :data:`WIDTH_TOL_M`: rounding flips only an entry whose μ sits on a 0.1 step or whose slab sits on
the gripper's opening (none did under those 8-ulp perturbations); real changes flip more (one probing
column left out: 130-190 per object; one more evaluator point needed for "empty": 44 on the box)."""


def reference_objects() -> dict[str, trimesh.Trimesh]:
    """The deterministic test meshes, metres, model frame."""
    return {
        "capsule": trimesh.creation.capsule(height=0.06, radius=0.025, count=[16, 16]),
        "torus": trimesh.creation.torus(
            major_radius=0.035, minor_radius=0.012, major_sections=24, minor_sections=12
        ),
        "box": trimesh.creation.box((0.05, 0.03, 0.08)),
    }


def reference_labels(mesh: trimesh.Trimesh) -> GraspLabels:
    """Labels of ``mesh`` at the reference settings, with its dense mesh's evaluator points."""
    config = AntipodalConfig(max_points=REFERENCE_POINTS, batch_orientations=REFERENCE_BATCH)
    return label_object(mesh, voxel_average(dense_mesh(mesh).vertices), config, seed=REFERENCE_SEED)


def label_arrays(name: str, labels: GraspLabels) -> dict[str, np.ndarray]:
    """The stored arrays of one object (widths only: angle and depth columns are the grid's)."""
    return {
        f"{name}_points": labels.points,
        f"{name}_widths": labels.offsets[..., 2],
        f"{name}_scores": labels.scores,
        f"{name}_collision": np.packbits(labels.collision),
    }


def label_mismatches(got: dict[str, np.ndarray], want: dict[str, np.ndarray], name: str) -> list[str]:
    """What differs between two :func:`label_arrays` of object ``name`` beyond cross-CPU rounding."""
    p, w, s, c = (f"{name}_{k}" for k in ("points", "widths", "scores", "collision"))
    if got[p].shape != want[p].shape or got[s].shape != want[s].shape:
        return [f"{name}: shapes {got[p].shape}, {got[s].shape}; recorded {want[p].shape}, {want[s].shape}"]
    bad = []
    moved = float(np.abs(got[p] - want[p]).max(initial=0.0))
    if moved > POINT_TOL_M:
        bad.append(f"{name}: label points moved by {moved:.2e} m")
    n = got[s].size
    collision_flips = (np.unpackbits(got[c])[:n] != np.unpackbits(want[c])[:n]).reshape(got[s].shape)
    flips = (got[s] != want[s]) | collision_flips
    flips |= np.abs(got[w].astype(np.float32) - want[w].astype(np.float32)) > WIDTH_TOL_M
    if flips.sum() > LABEL_FLIPS_MAX:
        bad.append(f"{name}: {flips.sum()} of {n} label entries differ (at most {LABEL_FLIPS_MAX})")
    return bad


@pytest.fixture(scope="module")
def reference():
    with np.load(REFERENCE_FILE) as f:
        return dict(f)


@pytest.mark.parametrize("name", sorted(reference_objects()))
def test_labels_equal_the_recorded_reference(reference, name):
    labels = reference_labels(reference_objects()[name])
    assert label_mismatches(label_arrays(name, labels), reference, name) == []
    # the reference is not trivial: it has grasps, collisions of both kinds and several μ levels
    assert labels.good.any() and labels.collision.any()
    assert len(np.unique(labels.scores[labels.good])) >= 3


def test_the_criterion_bites(reference):
    """Rounding-sized differences pass; widths moved by 0.2 mm, a few more flipped scores or collisions
    than allowed, or other label points fail."""
    name = "box"
    got = {k: v.copy() for k, v in reference.items() if k.startswith(name)}
    w = got[f"{name}_widths"]
    w.flat[:20] = np.nextafter(w.flat[:20], np.float16(1))  # one float16 step
    assert label_mismatches(got, reference, name) == []
    wider = (w.astype(np.float32) + 2e-4).astype(np.float16)
    assert len(label_mismatches({**got, f"{name}_widths": wider}, reference, name)) == 1
    scores = got[f"{name}_scores"].copy()
    scores.flat[: LABEL_FLIPS_MAX + 1] += np.float16(0.1)
    assert len(label_mismatches({**got, f"{name}_scores": scores}, reference, name)) == 1
    collision = got[f"{name}_collision"].copy()
    collision[: LABEL_FLIPS_MAX + 1] ^= 1  # one entry in each of 9 bytes
    assert len(label_mismatches({**got, f"{name}_collision": collision}, reference, name)) == 1
    points = got[f"{name}_points"][::-1].copy()
    assert len(label_mismatches({**got, f"{name}_points": points}, reference, name)) == 1


if __name__ == "__main__":
    arrays: dict[str, np.ndarray] = {}
    for obj_name, obj_mesh in reference_objects().items():
        arrays.update(label_arrays(obj_name, reference_labels(obj_mesh)))
    REFERENCE_FILE.parent.mkdir(exist_ok=True)
    np.savez_compressed(REFERENCE_FILE, **arrays)
    print(f"{REFERENCE_FILE}: {REFERENCE_FILE.stat().st_size / 1e3:.0f} kB")
