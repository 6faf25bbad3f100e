"""The object labeller reproduces the labels of its first (un-staged) implementation, bit for bit.

``data/antipodal_reference.npz`` holds the labels that ``label_object`` wrote before the staged ray
casting of issue #14 (commit 81ae241) for :data:`REFERENCE_POINTS` label points on each of the
:func:`reference_objects`: a capsule (curved and cylindrical), a torus (a hole: rays that start inside
the object, palm contacts) and a box (flat faces, grazing rays), each with the evaluator points of its
dense mesh. Regenerate it only on purpose, with ``python tests/labels/test_labels_reference.py`` run on
the implementation the labels must match.
"""

from __future__ import annotations

import hashlib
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
        f"{name}_sha256": np.frombuffer(label_digest(labels), np.uint8),
    }


def label_digest(labels: GraspLabels) -> bytes:
    """SHA-256 of the bytes of every label array (points, normals, offsets, scores, collision)."""
    h = hashlib.sha256()
    for a in (labels.points, labels.normals, labels.offsets, labels.scores, labels.collision):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.digest()


@pytest.fixture(scope="module")
def reference():
    with np.load(REFERENCE_FILE) as f:
        return dict(f)


@pytest.mark.parametrize("name", sorted(reference_objects()))
def test_labels_equal_the_recorded_reference(reference, name):
    labels = reference_labels(reference_objects()[name])
    np.testing.assert_array_equal(labels.points, reference[f"{name}_points"])
    np.testing.assert_array_equal(labels.offsets[..., 2], reference[f"{name}_widths"])
    np.testing.assert_array_equal(labels.scores, reference[f"{name}_scores"])
    np.testing.assert_array_equal(np.packbits(labels.collision), reference[f"{name}_collision"])
    assert label_digest(labels) == reference[f"{name}_sha256"].tobytes()
    # the reference is not trivial: it has grasps, collisions of both kinds and several μ levels
    assert labels.good.any() and labels.collision.any()
    assert len(np.unique(labels.scores[labels.good])) >= 3


if __name__ == "__main__":
    arrays: dict[str, np.ndarray] = {}
    for obj_name, obj_mesh in reference_objects().items():
        arrays.update(label_arrays(obj_name, reference_labels(obj_mesh)))
    REFERENCE_FILE.parent.mkdir(exist_ok=True)
    np.savez_compressed(REFERENCE_FILE, **arrays)
    print(f"{REFERENCE_FILE}: {REFERENCE_FILE.stat().st_size / 1e3:.0f} kB")
