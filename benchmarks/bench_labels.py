"""Object grasp labels: the staged labeller against its first implementation, same objects, one run.

    python benchmarks/bench_labels.py [--objects random_urdf_000,random_urdf_001,duck] [--points 300]
                                      [--rounds 1] [--seed 7] [--out J]

For each object (built as the synth library builds it: ``clean_mesh``, evaluator points from the dense
mesh) it labels ``--points`` label points with the legacy labeller (a verbatim copy, below, of
``label_object`` and ``MeshRayCaster`` as of commit 81ae241, which cast every probing line of every
orientation) and with :func:`edgegrasp.labels.antipodal.label_object`, alternating which goes first each
round, one process, one thread. Prints wall and CPU (``time.process_time``) seconds per object for
both (best of the rounds), their ratios, whether every label array is byte-identical, and the load
average (``os.getloadavg``) before and after: on a shared machine compare the ratios, not the seconds,
across runs.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from edgegrasp.errors import InputError
from edgegrasp.geometry.views import views_to_rotation
from edgegrasp.grasp.grid import GridMismatchError
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.labels.antipodal import (
    GEOM_TOL,
    NO_GRASP_SCORE,
    SURFACE_LINE_NUDGE,
    AntipodalConfig,
    GraspLabels,
    label_object,
    sample_label_points,
)
from edgegrasp.labels.eval_points import voxel_average
from edgegrasp.labels.raycast import NO_HIT, RayHits
from edgegrasp.synth.objects import (
    NAMED_MESHES,
    ObjectSource,
    clean_mesh,
    dense_mesh,
    named_source,
    random_urdf_source,
)

log = logging.getLogger(__name__)

DEFAULT_OBJECTS = "random_urdf_000,random_urdf_001,duck"
"""A blob and a blocky random_urdf and a named mesh, as the ``small`` preset's library holds them."""
DEFAULT_POINTS = 300
"""Label points per object: the ``small`` preset's ``max_points``."""
LABEL_ARRAYS = ("points", "normals", "offsets", "scores", "collision")
"""``GraspLabels`` fields compared byte for byte."""


def object_source(name: str) -> ObjectSource:
    """``random_urdf_NNN`` or a name from ``NAMED_MESHES``."""
    if name.startswith("random_urdf_"):
        return random_urdf_source(int(name.rsplit("_", 1)[1]))
    for named in NAMED_MESHES:
        if named.name == name:
            return named_source(named)
    raise InputError(f"unknown object {name!r}: random_urdf_NNN or one of {[n.name for n in NAMED_MESHES]}")


def identical(a: GraspLabels, b: GraspLabels) -> bool:
    """Every label array has the same dtype, shape and bytes."""
    return all(
        getattr(a, f).dtype == getattr(b, f).dtype
        and getattr(a, f).shape == getattr(b, f).shape
        and getattr(a, f).tobytes() == getattr(b, f).tobytes()
        for f in LABEL_ARRAYS
    )


def bench_object(name: str, points: int, rounds: int, seed: int) -> dict:
    """Time both labellers on one object; ``rounds`` alternating pairs, best time of each."""
    clean = clean_mesh(object_source(name))
    eval_points = voxel_average(np.asarray(dense_mesh(clean.mesh).vertices))
    config = AntipodalConfig(max_points=points)
    times: dict[str, list[float]] = {"legacy": [], "new": []}
    cpu: dict[str, list[float]] = {"legacy": [], "new": []}
    results: dict[str, GraspLabels] = {}
    labellers = {"legacy": legacy_label_object, "new": label_object}
    for r in range(rounds):
        for which in ("new", "legacy") if r % 2 else ("legacy", "new"):
            t, c = time.perf_counter(), time.process_time()
            results[which] = labellers[which](clean.mesh, eval_points, config, seed=seed)
            times[which].append(time.perf_counter() - t)
            cpu[which].append(time.process_time() - c)
    row = {
        "object": name,
        "faces": int(len(clean.mesh.faces)),
        "eval_points": int(len(eval_points)),
        "label_points": int(len(results["new"].points)),
        "legacy_s": min(times["legacy"]),
        "new_s": min(times["new"]),
        "legacy_cpu_s": min(cpu["legacy"]),
        "new_cpu_s": min(cpu["new"]),
        "identical": identical(results["legacy"], results["new"]),
        "good_fraction": float(results["new"].good.mean()),
    }
    row["speedup"] = row["legacy_s"] / row["new_s"]
    row["cpu_speedup"] = row["legacy_cpu_s"] / row["new_cpu_s"]
    print(
        f"  {name:18s} {row['faces']:5d} faces  legacy {row['legacy_s']:6.2f} s  new {row['new_s']:6.2f} s  "
        f"x{row['speedup']:.2f} (CPU {row['legacy_cpu_s']:.2f} / {row['new_cpu_s']:.2f} s, "
        f"x{row['cpu_speedup']:.2f})  identical={row['identical']}  good {row['good_fraction']:.3f}",
        flush=True,
    )
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", default=DEFAULT_OBJECTS, help="comma-separated object names")
    ap.add_argument("--points", type=int, default=DEFAULT_POINTS, help="label points per object")
    ap.add_argument("--rounds", type=int, default=1, help="alternating legacy/new pairs per object")
    ap.add_argument("--seed", type=int, default=7, help="label-point sampling seed")
    ap.add_argument("--out", type=Path, help="write the results as JSON")
    args = ap.parse_args()
    load_before = os.getloadavg()
    print(f"load average before: {' '.join(f'{x:.2f}' for x in load_before)}", flush=True)
    rows = [bench_object(n, args.points, args.rounds, args.seed) for n in args.objects.split(",")]
    load_after = os.getloadavg()
    legacy = sum(r["legacy_s"] for r in rows) / len(rows)
    new = sum(r["new_s"] for r in rows) / len(rows)
    legacy_cpu = sum(r["legacy_cpu_s"] for r in rows) / len(rows)
    new_cpu = sum(r["new_cpu_s"] for r in rows) / len(rows)
    print(
        f"mean s/object: legacy {legacy:.2f}  new {new:.2f}  ratio x{legacy / new:.2f}; CPU s/object: "
        f"legacy {legacy_cpu:.2f}  new {new_cpu:.2f}  ratio x{legacy_cpu / new_cpu:.2f}; "
        f"all identical: {all(r['identical'] for r in rows)}"
    )
    print(f"load average after: {' '.join(f'{x:.2f}' for x in load_after)}")
    if args.out:
        summary = {"legacy_s_per_object": legacy, "new_s_per_object": new, "ratio": legacy / new}
        summary |= {"legacy_cpu_s_per_object": legacy_cpu, "new_cpu_s_per_object": new_cpu}
        summary |= {"load_before": load_before, "load_after": load_after, "objects": rows}
        args.out.write_text(json.dumps(summary, indent=1))


# ----- the legacy labeller: commit 81ae241's antipodal.label_object and raycast.MeshRayCaster -----


@dataclass(frozen=True)
class _LegacyProbeLines:
    """The first ``_ProbeLines``: finger-slab lines then palm lines, each at every z level."""

    x: np.ndarray  # (Lx,) x of every line column, m: finger columns (ascending) then palm columns
    z: np.ndarray  # (Lz,) z levels, m
    n_finger: int  # the first n_finger columns are in the finger slab
    depth_cols: np.ndarray  # (D,) finger column of each depth (the closing line's x)
    z_centre: int  # index of z = 0
    reach: float  # rays start at y = ±reach, m


def _legacy_probe_lines(config: AntipodalConfig, gripper: GripperSpec) -> _LegacyProbeLines:
    depths = config.grid.depths
    d_max = max(depths)
    finger_x = np.arange(-gripper.base_depth, d_max + GEOM_TOL, config.line_spacing)
    finger_x[np.abs(finger_x) < GEOM_TOL] = SURFACE_LINE_NUDGE
    finger_x = np.unique(np.round(np.concatenate([finger_x, depths]), 9))
    finger_x = finger_x[finger_x <= d_max + GEOM_TOL]
    depth_cols = np.array([int(np.argmin(np.abs(finger_x - d))) for d in depths])
    palm_x = -gripper.base_depth - np.asarray(config.palm_levels) * gripper.finger_width
    z = np.asarray(config.height_levels, np.float64) * gripper.height / 2
    return _LegacyProbeLines(
        x=np.concatenate([finger_x, palm_x]),
        z=z,
        n_finger=len(finger_x),
        depth_cols=depth_cols,
        z_centre=int(np.argmin(np.abs(z))),
        reach=gripper.max_width / 2 + gripper.finger_width,
    )


class LegacyRayCaster:
    """The first ``MeshRayCaster`` (commit 81ae241), verbatim: an Embree scene of one triangle mesh.

    Args:
        mesh: triangle mesh, metres; its face normals must point outwards (a consistently wound,
            watertight mesh) for ``backface`` to mean "started inside".
    """

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        if len(mesh.faces) == 0:
            raise InputError("LegacyRayCaster: the mesh has no faces")
        self._scene = rtcore_scene.EmbreeScene()
        # the TriangleMesh object registers itself in the scene; keep a reference so it is not collected
        self._geometry = TriangleMesh(
            self._scene,
            np.ascontiguousarray(mesh.vertices, np.float32),
            np.ascontiguousarray(mesh.faces, np.int32),
        )
        self._face_normals = np.asarray(mesh.face_normals, np.float32)

    def first_hits(
        self, origins: np.ndarray, directions: np.ndarray, max_dist: float | np.ndarray = np.inf
    ) -> RayHits:
        """First hit of each ray within ``max_dist``.

        Args:
            origins: (N, 3) ray origins, m, mesh frame.
            directions: (N, 3) unit directions.
            max_dist: scalar or (N,) largest accepted hit distance, m.
        Returns:
            ``RayHits`` for the N rays.
        """
        o = np.ascontiguousarray(origins, np.float32).reshape(-1, 3)
        d = np.ascontiguousarray(directions, np.float32).reshape(-1, 3)
        if o.shape != d.shape:
            raise InputError(f"first_hits: origins {o.shape} and directions {d.shape} differ")
        if len(o) == 0:
            return RayHits(
                np.zeros(0, np.float32),
                np.zeros(0, np.int64),
                np.zeros((0, 3), np.float32),
                np.zeros(0, bool),
            )
        res = self._scene.run(o, d, output=1)
        face = res["primID"].astype(np.int64)
        t = res["tfar"].astype(np.float32)
        face[(face != NO_HIT) & ~(t <= np.asarray(max_dist, np.float32))] = NO_HIT
        hit = face != NO_HIT
        t = np.where(hit, t, np.float32(np.inf))
        normal = np.zeros_like(o)
        normal[hit] = self._face_normals[face[hit]]
        backface = (normal * d).sum(axis=1) > 0
        return RayHits(t, face, normal, backface)


def legacy_label_object(
    mesh: trimesh.Trimesh,
    eval_points: np.ndarray,
    config: AntipodalConfig,
    gripper: GripperSpec = GRASPNET_GRIPPER,
    seed: int = 0,
    points: tuple[np.ndarray, np.ndarray] | None = None,
    progress: bool = False,
) -> GraspLabels:
    """The first ``label_object`` (commit 81ae241), verbatim: every line of every orientation is cast.

    Args:
        mesh: watertight, outward-wound triangle mesh, metres, model frame.
        eval_points: (M, 3) the evaluator's model points (``voxel_average`` of the written ply's vertices).
        config: grid and thresholds.
        gripper: the evaluator's gripper.
        seed: seeds the label-point sampling.
        points: optional (points (Np, 3), outward normals (Np, 3)) to label instead of sampling.
        progress: show a tqdm bar over orientation batches.
    Returns:
        ``GraspLabels`` with (Np, V, A, D) arrays.
    Raises:
        GridMismatchError: the gripper opens wider or less wide than the grid's ``max_width``.
    """
    grid = config.grid
    if abs(gripper.max_width - grid.max_width) > GEOM_TOL:
        raise GridMismatchError(
            f"label_object: the gripper opens {gripper.max_width:g} m but the grid's max width is "
            f"{grid.max_width:g} m; they must agree"
        )
    if points is None:
        pts, normals = sample_label_points(mesh, config.point_spacing, config.max_points, seed)
    else:
        pts, normals = (np.asarray(a, np.float32).reshape(-1, 3) for a in points)
    n_pts, (n_v, n_a, n_d) = len(pts), grid.shape
    views, angles = grid.views(), grid.angles()
    rot = views_to_rotation(-views[:, None, :], angles[None, :]).astype(np.float32)  # (V, A, 3, 3)

    widths = np.full((n_pts, n_v, n_a, n_d), gripper.max_width, np.float32)
    scores = np.full((n_pts, n_v, n_a, n_d), NO_GRASP_SCORE, np.float32)
    collision = np.ones((n_pts, n_v, n_a, n_d), bool)

    pi, vi = np.nonzero(normals @ views.T.astype(np.float32) > config.view_cone_cos)  # (P·V) kept pairs
    pi = np.repeat(pi, n_a)
    vi = np.repeat(vi, n_a)
    ai = np.tile(np.arange(n_a), len(pi) // n_a if n_a else 0)
    caster = LegacyRayCaster(mesh)
    lines = _legacy_probe_lines(config, gripper)
    eval_pts = np.asarray(eval_points, np.float32)
    batches = range(0, len(pi), config.batch_orientations)
    if progress:
        from tqdm import tqdm

        batches = tqdm(batches, desc="labels", unit="batch", leave=False)
    for start in batches:
        sl = slice(start, start + config.batch_orientations)
        w, s, c = _legacy_label_batch(
            pts[pi[sl]], rot[vi[sl], ai[sl]], caster, eval_pts, lines, config, gripper
        )
        widths[pi[sl], vi[sl], ai[sl]] = w
        scores[pi[sl], vi[sl], ai[sl]] = s
        collision[pi[sl], vi[sl], ai[sl]] = c

    offsets = np.empty((n_pts, n_v, n_a, n_d, 3), np.float16)
    offsets[..., 0] = angles[None, None, :, None]
    offsets[..., 1] = grid.depth_bins()[None, None, None, :]
    offsets[..., 2] = widths
    return GraspLabels(pts, normals, offsets, scores.astype(np.float16), collision)


def _legacy_label_batch(
    centre: np.ndarray,
    rot: np.ndarray,
    caster: LegacyRayCaster,
    eval_pts: np.ndarray,
    lines: _LegacyProbeLines,
    config: AntipodalConfig,
    gripper: GripperSpec,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Widths, scores and object collision of B grasp orientations at all depths.

    Args:
        centre: (B, 3) float32 grasp centres (label points), model frame.
        rot: (B, 3, 3) float32 gripper axes (columns x approach, y closing, z height).
    Returns:
        widths (B, D) float32 m, scores (B, D) float32 μ or −1, collision (B, D) bool.
    """
    b, lx, lz = len(centre), len(lines.x), len(lines.z)
    ax, ay, az = rot[:, :, 0], rot[:, :, 1], rot[:, :, 2]
    base = (
        centre[:, None, None, :]
        + lines.x[None, :, None, None].astype(np.float32) * ax[:, None, None, :]
        + lines.z[None, None, :, None].astype(np.float32) * az[:, None, None, :]
    )  # (B, Lx, Lz, 3) line points at y = 0
    step = (lines.reach * ay)[:, None, None, :]
    dirs = np.broadcast_to(ay[:, None, None, :], base.shape)
    origins = np.concatenate([(base + step).reshape(-1, 3), (base - step).reshape(-1, 3)])
    directions = np.concatenate([-dirs.reshape(-1, 3), dirs.reshape(-1, 3)])
    hits = caster.first_hits(origins, directions, max_dist=2 * lines.reach)
    n = b * lx * lz
    t_pos, t_neg = hits.t[:n].reshape(b, lx, lz), hits.t[n:].reshape(b, lx, lz)
    inside = (hits.backface[:n] | hits.backface[n:]).reshape(b, lx, lz)
    y_right = lines.reach - t_pos  # outermost object surface on the +y side (-inf: none)
    y_left = t_neg - lines.reach  # outermost on the -y side (+inf: none)
    extent = np.where(inside, np.inf, np.maximum(y_right, -y_left))  # (B, Lx, Lz) max |y| on each line

    # finger slab: cumulative extent over columns x <= depth
    slab = np.maximum.accumulate(extent[:, : lines.n_finger].max(axis=2), axis=1)[
        :, lines.depth_cols
    ]  # (B, D)
    widths = 2 * slab + config.width_margin
    ok = np.isfinite(slab) & (widths <= gripper.max_width)
    half_span = (widths / 2 + gripper.finger_width)[:, :, None, None]  # (B, D, 1, 1)
    palm_in = inside[:, None, lines.n_finger :] | (
        (y_right[:, None, lines.n_finger :] >= -half_span) & (y_left[:, None, lines.n_finger :] <= half_span)
    )
    ok &= ~palm_in.any(axis=(2, 3))

    # contacts on the closing line x = depth, z = 0
    cols, zc = lines.depth_cols, lines.z_centre
    yr, yl = y_right[:, cols, zc], y_left[:, cols, zc]
    normal_pos = hits.normal[:n].reshape(b, lx, lz, 3)[:, cols, zc]
    normal_neg = hits.normal[n:].reshape(b, lx, lz, 3)[:, cols, zc]
    cos_r = np.einsum("bdk,bk->bd", normal_pos, ay)  # right contact: inward normal · (-y)
    cos_l = -np.einsum("bdk,bk->bd", normal_neg, ay)  # left contact: inward normal · (+y)
    cos = np.minimum(cos_r, cos_l)
    contact = (yr >= 0) & (yl <= 0) & (cos > 0) & ~inside[:, cols, zc]
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = np.sqrt(np.clip(1 - cos**2, 0, None)) / cos
    mu_label = np.maximum(np.ceil(mu / config.mu_step - 1e-4), 1) * config.mu_step
    fc = contact & (mu_label <= config.mu_max + GEOM_TOL)

    cand = ok & fc
    rows = np.nonzero(cand.any(axis=1))[0]
    if len(rows) and len(eval_pts):
        ok[rows] &= _legacy_inner_counts(
            centre[rows], rot[rows], eval_pts, widths[rows], config, gripper
        ) >= (config.empty_min_points)
    scores = np.where(ok & fc, mu_label, NO_GRASP_SCORE).astype(np.float32)
    # an empty slab (no object between the fingers) has width -inf: store the full opening instead, so
    # every stored width is finite (it is no grasp either way: ok is False there)
    widths = np.where(np.isfinite(widths), np.minimum(widths, gripper.max_width), gripper.max_width)
    return widths.astype(np.float32), scores, ~ok


def _legacy_inner_counts(
    centre: np.ndarray,
    rot: np.ndarray,
    eval_pts: np.ndarray,
    widths: np.ndarray,
    config: AntipodalConfig,
    gripper: GripperSpec,
) -> np.ndarray:
    """(C, D) number of eval points between the fingers.

    Between the fingers: ``-base_depth < x < depth``, ``|y| < w/2``, ``|z| < h/2`` (graspnetAPI's inner mask).
    """
    counts = np.zeros(widths.shape, np.int64)
    chunk = max(1, 2_000_000 // max(len(eval_pts), 1))
    for s in range(0, len(centre), chunk):
        local = np.einsum(
            "cmk,ckj->cmj", eval_pts[None] - centre[s : s + chunk, None], rot[s : s + chunk]
        )  # (C, M, 3)
        x, ay, az = local[..., 0], np.abs(local[..., 1]), np.abs(local[..., 2])
        base = (x > -gripper.base_depth) & (az < gripper.height / 2)
        for k, d in enumerate(config.grid.depths):
            inner = base & (x < d) & (ay < widths[s : s + chunk, k, None] / 2)
            counts[s : s + chunk, k] = inner.sum(axis=1)
    return counts


if __name__ == "__main__":
    main()
