"""Per-object grasp labels on GraspNet's grid, by ray casting (reference A.6, B.2, B.3, E.3).

For every label point ``p`` on the surface and every (view, in-plane angle, depth) of the grid, the
grasp is the one graspnetAPI's ``loadGrasp`` rebuilds from the label: centre = ``p``, rotation =
``views_to_rotation(-view, angle)``, fingers symmetric at ``±width/2`` along the closing axis y,
fingertips at ``x = depth``. The gripper is the evaluator's (``GripperSpec``: height, finger width,
base depth). For each grasp:

* **width** = 2 · (largest |y| of the object inside the finger slab ``-base_depth < x < depth``,
  ``|z| < height/2``) + ``width_margin``; the slab is probed by rays cast along ∓y from outside the
  widest opening on a grid of lines (x every ``line_spacing``, a few z levels);
* **object collision**: the width exceeds ``max_width``, a ray starts inside the object (the object
  is wider than the gripper can open), the palm box ``-base_depth - finger_width < x < -base_depth``
  overlaps the object, or fewer than ``empty_min_points`` evaluator model points (``eval_points``)
  lie between the fingers (graspnetAPI's "empty" grasp); views pointing away from the surface
  (``view · n ≤ view_cone_cos``) are not cast and count as collisions;
* **μ**: the jaws close along the line ``x = depth, z = 0`` (where dex-net closes them) from
  ``±width/2`` towards the centre; the first hits are the contacts, and the smallest friction
  coefficient of an antipodal grasp is ``tan`` of the larger angle between a contact's inward normal
  and the closing line. It is rounded up to ``mu_step`` and stored as the score, or −1 when there are
  no two contacts, the grasp collides, or μ > ``mu_max``.

Lines are cast in stages (:func:`_label_batch`): a depth whose slab is already wider than the gripper
is final, so the lines that only deeper slabs contain are not cast for it, and the palm only where
some depth is still a candidate. The labels are bit-identical to casting every line of every
orientation (``benchmarks/bench_labels.py`` compares both on one machine;
``tests/labels/test_labels_reference.py`` compares with recorded labels by cross-CPU criteria).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import trimesh

from edgegrasp.errors import InputError
from edgegrasp.geometry.views import views_to_rotation
from edgegrasp.grasp.grid import GRASPNET_GRID, GraspGrid, GridMismatchError
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.labels.raycast import MeshRayCaster

log = logging.getLogger(__name__)

NO_GRASP_SCORE = -1.0
"""Score of a label entry that is not a force-closure grasp (GraspNet convention)."""
SAMPLES_PER_M2 = 1.0e6
"""Surface samples per m² from which label points are voxel-thinned (one per mm²)."""
GEOM_TOL = 1e-6
"""Tolerance for comparing line positions with depths, m."""
SURFACE_LINE_NUDGE = 5e-4
"""The probing line through the label point itself (x = 0) runs in the tangent plane of a flat face,
where rays graze the surface; it is moved this far (m) along the approach, into the object."""


@dataclass(frozen=True)
class AntipodalConfig:
    """Label grid and labelling parameters.

    Attributes:
        point_spacing: label points are one surface point per voxel of this edge, m (GraspNet ≈ 5 mm).
        max_points: if set, at most this many label points, picked by farthest-point sampling.
        grid: the (view, angle, depth) grid labelled; it must be the grid of the label files
            (:data:`GRASPNET_GRID`: 300 views, 12 angles, depths 0.01–0.04 m, widths ≤ 0.10 m).
        view_cone_cos: views with ``view · normal`` at or below this are skipped (0 = the outer hemisphere).
        line_spacing: x spacing of the probing lines in the finger slab, m.
        height_levels: z levels of the probing lines as fractions of ``height/2`` (must contain 0).
        palm_levels: x levels of the palm probing lines as fractions of ``finger_width`` behind the
            palm's front face.
        width_margin: added to twice the object's half-extent to get the stored width, m.
        mu_step: μ quantisation step (labels are multiples of it).
        mu_max: largest stored μ; a grasp that needs more scores −1 (GraspNet labels stop at 1.0).
        empty_min_points: fewest evaluator model points between the fingers (graspnetAPI: 10).
        batch_orientations: (point, view, angle) triples cast per batch (memory ≈ 10 kB each).
    """

    point_spacing: float = 0.005
    max_points: int | None = None
    grid: GraspGrid = GRASPNET_GRID
    view_cone_cos: float = 0.0
    line_spacing: float = 0.005
    height_levels: tuple[float, ...] = (-0.9, 0.0, 0.9)
    palm_levels: tuple[float, ...] = (0.5, 0.95)
    width_margin: float = 0.01
    mu_step: float = 0.1
    mu_max: float = 1.0
    empty_min_points: int = 10
    batch_orientations: int = 4096

    def __post_init__(self) -> None:
        if self.point_spacing <= 0 or self.line_spacing <= 0:
            raise InputError("AntipodalConfig: point_spacing and line_spacing must be > 0 m")
        if 0.0 not in self.height_levels:
            raise InputError("AntipodalConfig.height_levels must contain 0 (the closing line)")
        if self.max_points is not None and self.max_points <= 0:
            raise InputError(f"AntipodalConfig.max_points must be positive, got {self.max_points}")
        self.grid.require(GRASPNET_GRID, "AntipodalConfig.grid", "the grid of the label files")


@dataclass(frozen=True)
class GraspLabels:
    """Grasp labels of one object, model frame (``grasp_label/NNN_labels.npz`` content).

    Attributes:
        points: (Np, 3) float32 grasp centres on the surface, m.
        normals: (Np, 3) float32 outward surface normals at ``points`` (not stored by GraspNet).
        offsets: (Np, V, A, D, 3) float16 ``[angle rad, depth m, width m]``.
        scores: (Np, V, A, D) float16 minimal μ (multiples of ``mu_step``), −1 = no grasp.
        collision: (Np, V, A, D) bool object-level collision (including empty grasps).
    """

    points: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    scores: np.ndarray
    collision: np.ndarray

    @property
    def good(self) -> np.ndarray:
        """(Np, V, A, D) bool: force closure and free of object-level collision."""
        return (self.scores > 0) & ~self.collision


def sample_label_points(
    mesh: trimesh.Trimesh, spacing: float, max_points: int | None, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Surface points about ``spacing`` apart with their face normals.

    The surface is sampled at ``SAMPLES_PER_M2``; one sample per ``spacing`` voxel is kept (a real
    surface point, not a voxel centroid), then farthest-point sampling caps the count at ``max_points``.

    Returns:
        points (Np, 3) float32 m, normals (Np, 3) float32 unit, model frame.
    """
    n_samples = max(int(mesh.area * SAMPLES_PER_M2), 1000)
    pts, face = trimesh.sample.sample_surface(mesh, n_samples, seed=seed)
    keys = np.floor(pts / spacing).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    first = np.sort(first)
    pts, normals = pts[first], mesh.face_normals[face[first]]
    if max_points is not None and len(pts) > max_points:
        keep = farthest_point_indices(pts, max_points, seed)
        pts, normals = pts[keep], normals[keep]
    return pts.astype(np.float32), normals.astype(np.float32)


def farthest_point_indices(points: np.ndarray, k: int, seed: int) -> np.ndarray:
    """Indices of ``k`` of the (N, 3) points chosen by greedy farthest-point sampling from a seeded start."""
    n = len(points)
    if k >= n:
        return np.arange(n)
    chosen = np.empty(k, np.int64)
    chosen[0] = np.random.default_rng(seed).integers(n)
    dist = np.linalg.norm(points - points[chosen[0]], axis=1)
    for i in range(1, k):  # k iterations of a vectorised update; k is a few hundred
        chosen[i] = int(np.argmax(dist))
        dist = np.minimum(dist, np.linalg.norm(points - points[chosen[i]], axis=1))
    return np.sort(chosen)


@dataclass(frozen=True)
class _ProbeLines:
    """Probing lines in the gripper frame: finger-slab lines then palm lines, each at every z level.

    Attributes:
        x: (Lx,) x of every line column, m: finger columns (ascending) then palm columns.
        z: (Lz,) z levels, m.
        n_finger: the first ``n_finger`` columns are in the finger slab.
        depth_cols: (D,) finger column of each depth (the closing line's x).
        z_centre: index of z = 0.
        reach: rays start at y = ±reach, m.
        cast_order: the finger columns in the order :func:`_label_batch` casts them: each depth's
            closing-line column, then the other columns of its slab not yet cast, deepest first (the
            deepest column of a slab is the likeliest to make it wider than the gripper).
        first_depth: (n_finger,) the shallowest depth whose slab (``x <= depth``) contains each column.
    """

    x: np.ndarray
    z: np.ndarray
    n_finger: int
    depth_cols: np.ndarray
    z_centre: int
    reach: float
    cast_order: tuple[int, ...]
    first_depth: np.ndarray


def _probe_lines(config: AntipodalConfig, gripper: GripperSpec) -> _ProbeLines:
    depths = config.grid.depths
    d_max = max(depths)
    finger_x = np.arange(-gripper.base_depth, d_max + GEOM_TOL, config.line_spacing)
    finger_x[np.abs(finger_x) < GEOM_TOL] = SURFACE_LINE_NUDGE
    finger_x = np.unique(np.round(np.concatenate([finger_x, depths]), 9))
    finger_x = finger_x[finger_x <= d_max + GEOM_TOL]
    depth_cols = np.array([int(np.argmin(np.abs(finger_x - d))) for d in depths])
    palm_x = -gripper.base_depth - np.asarray(config.palm_levels) * gripper.finger_width
    z = np.asarray(config.height_levels, np.float64) * gripper.height / 2
    first_depth = np.searchsorted(depth_cols, np.arange(len(finger_x)))  # depth_cols ascend with depths
    order: list[int] = []
    previous = -1
    for col in depth_cols:  # the last depth is the last finger column: every column is listed once
        order += [int(col), *range(int(col) - 1, previous, -1)]
        previous = int(col)
    return _ProbeLines(
        x=np.concatenate([finger_x, palm_x]),
        z=z,
        n_finger=len(finger_x),
        depth_cols=depth_cols,
        z_centre=int(np.argmin(np.abs(z))),
        reach=gripper.max_width / 2 + gripper.finger_width,
        cast_order=tuple(order),
        first_depth=first_depth,
    )


def label_object(
    mesh: trimesh.Trimesh,
    eval_points: np.ndarray,
    config: AntipodalConfig = AntipodalConfig(),
    gripper: GripperSpec = GRASPNET_GRIPPER,
    seed: int = 0,
    points: tuple[np.ndarray, np.ndarray] | None = None,
    progress: bool = False,
) -> GraspLabels:
    """Label one object on the grasp grid.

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
    _check_opening(gripper, grid)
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

    pi, vi, ai = _kept_orientations(normals, views, n_a, config.view_cone_cos)
    caster = MeshRayCaster(mesh)
    lines = _probe_lines(config, gripper)
    eval_pts = np.asarray(eval_points, np.float32)
    batches = range(0, len(pi), config.batch_orientations)
    if progress:
        from tqdm import tqdm

        batches = tqdm(batches, desc="labels", unit="batch", leave=False)
    for start in batches:
        sl = slice(start, start + config.batch_orientations)
        w, s, c = _label_batch(pts[pi[sl]], rot[vi[sl], ai[sl]], caster, eval_pts, lines, config, gripper)
        widths[pi[sl], vi[sl], ai[sl]] = w
        scores[pi[sl], vi[sl], ai[sl]] = s
        collision[pi[sl], vi[sl], ai[sl]] = c

    offsets = np.empty((n_pts, n_v, n_a, n_d, 3), np.float16)
    offsets[..., 0] = angles[None, None, :, None]
    offsets[..., 1] = grid.depth_bins()[None, None, None, :]
    offsets[..., 2] = widths
    return GraspLabels(pts, normals, offsets, scores.astype(np.float16), collision)


def _check_opening(gripper: GripperSpec, grid: GraspGrid) -> None:
    """Raise :class:`GridMismatchError` unless the gripper opens as wide as the grid's ``max_width``."""
    if abs(gripper.max_width - grid.max_width) > GEOM_TOL:
        raise GridMismatchError(
            f"label_object: the gripper opens {gripper.max_width:g} m but the grid's max width is "
            f"{grid.max_width:g} m; they must agree"
        )


def _kept_orientations(normals: np.ndarray, views: np.ndarray, n_a: int, view_cone_cos: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(point, view, angle) indices of the orientations labelled: every angle of each (point, view) pair
    whose view lies in the point's cone ``view · normal > view_cone_cos``."""
    pi, vi = np.nonzero(normals @ views.T.astype(np.float32) > view_cone_cos)  # (P·V) kept pairs
    pi = np.repeat(pi, n_a)
    vi = np.repeat(vi, n_a)
    ai = np.tile(np.arange(n_a), len(pi) // n_a if n_a else 0)
    return pi, vi, ai


def _saturated(slab: np.ndarray, config: AntipodalConfig, gripper: GripperSpec) -> np.ndarray:
    """Where a (partial) slab half-extent already makes the grasp wider than the gripper opens.

    The stored width ``2 · slab + width_margin`` only grows as more probing lines are added to the
    slab (``max`` and rounding are monotone), so a saturated entry stays saturated: its label is final
    (width ``max_width``, collision, score −1) whatever the remaining lines hit. Includes ``slab = inf``
    (a ray started inside the object); an empty slab (``-inf``) is not saturated.
    """
    return ~(2 * slab + config.width_margin <= gripper.max_width)


@dataclass(frozen=True)
class _Frames:
    """Per-batch gripper frames of B orientations, laid out for casting (every array C-contiguous).

    Attributes:
        centre: (B, 3) float32 grasp centres, m.
        ax, ay: (B, 3) float32 approach and closing axes.
        z_offset: (Lz, B, 3) float32 ``z · az`` of each z level, m.
        step: (B, 3) float32 ``reach · ay``, m: from a line point at y = 0 to the +y ray origin.
    """

    centre: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    z_offset: np.ndarray
    step: np.ndarray

    @classmethod
    def of(cls, centre: np.ndarray, rot: np.ndarray, lines: _ProbeLines) -> _Frames:
        ay = np.ascontiguousarray(rot[:, :, 1])
        z = lines.z.astype(np.float32)
        return cls(
            centre=np.ascontiguousarray(centre),
            ax=np.ascontiguousarray(rot[:, :, 0]),
            ay=ay,
            z_offset=z[:, None, None] * rot[None, :, :, 2],
            step=lines.reach * ay,
        )


@dataclass(frozen=True)
class _LineProbe:
    """Both rays of Lx line columns × Lz z levels of R grasp orientations (line-major layout).

    Attributes:
        y_right: (Lx, Lz, R) float32 outermost object surface on the +y side, m (-inf: none).
        y_left: (Lx, Lz, R) float32 outermost object surface on the -y side, m (+inf: none).
        inside: (Lx, Lz, R) bool, a ray started inside the object.
        normal_pos, normal_neg: (Lx, Lz, R, 3) float32 outward normals at the first hits of the rays
            cast along -y (from +reach) and along +y (from -reach); zeros for a miss.
    """

    y_right: np.ndarray
    y_left: np.ndarray
    inside: np.ndarray
    normal_pos: np.ndarray
    normal_neg: np.ndarray

    @property
    def extent(self) -> np.ndarray:
        """(Lx, Lz, R) float32 largest |y| of the object on each line, m (inf where a ray starts inside)."""
        return np.where(self.inside, np.inf, np.maximum(self.y_right, -self.y_left))


def _probe(
    frames: _Frames, rows: np.ndarray, x: np.ndarray, lines: _ProbeLines, caster: MeshRayCaster
) -> _LineProbe:
    """Cast the probing lines at columns ``x`` ((Lx,) m) of the orientations ``rows`` ((R,) of B).

    A line point is ``(centre + x·ax) + z·az`` and the rays start at ``± reach·ay`` from it, in float32
    in this order, as when every line of every orientation is cast at once: a ray's result does not
    depend on which other rays are cast with it. Rays are laid out (side, Lx, Lz, R, 3) so that every
    array operation runs over contiguous (R, 3) blocks.
    """
    r, lx, lz = len(rows), len(x), len(lines.z)
    if r == len(frames.centre):  # every orientation (a batch's first column): no gathers
        centre, ax, ay, step, z_offset = frames.centre, frames.ax, frames.ay, frames.step, frames.z_offset
    else:
        centre, ax, ay, step = frames.centre[rows], frames.ax[rows], frames.ay[rows], frames.step[rows]
        z_offset = frames.z_offset[:, rows]  # (Lz, R, 3)
    origins = np.empty((2, lx, lz, r, 3), np.float32)
    directions = np.empty((2, lx, lz, r, 3), np.float32)
    for i, xi in enumerate(x.astype(np.float32)):
        base = (centre + xi * ax)[None] + z_offset  # (Lz, R, 3) line points at y = 0
        np.add(base, step, out=origins[0, i])
        np.subtract(base, step, out=origins[1, i])
    np.negative(ay, out=directions[0])  # broadcast over (Lx, Lz)
    directions[1] = ay
    hits = caster.first_hits(origins.reshape(-1, 3), directions.reshape(-1, 3), max_dist=2 * lines.reach)
    t = hits.t.reshape(2, lx, lz, r)
    backface = hits.backface.reshape(2, lx, lz, r)
    normal = hits.normal.reshape(2, lx, lz, r, 3)
    return _LineProbe(
        y_right=lines.reach - t[0],
        y_left=t[1] - lines.reach,
        inside=backface[0] | backface[1],
        normal_pos=normal[0],
        normal_neg=normal[1],
    )


def _label_batch(
    centre: np.ndarray,
    rot: np.ndarray,
    caster: MeshRayCaster,
    eval_pts: np.ndarray,
    lines: _ProbeLines,
    config: AntipodalConfig,
    gripper: GripperSpec,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Widths, scores and object collision of B grasp orientations at all depths.

    The finger-slab columns are cast one at a time in ``lines.cast_order``, each only for the
    orientations whose slab it can still change: once a depth's slab is wider than the gripper
    (:func:`_saturated`) that depth and every deeper one are final, and the columns that only they
    contain are not cast. The palm lines are cast only where some depth is still a grasp candidate.
    Every value that reaches the labels is computed from the same rays, with the same float32
    operations, as when every line of every orientation is cast (the labels are bit-identical).

    Args:
        centre: (B, 3) float32 grasp centres (label points), model frame.
        rot: (B, 3, 3) float32 gripper axes (columns x approach, y closing, z height).
    Returns:
        widths (B, D) float32 m, scores (B, D) float32 μ or −1, collision (B, D) bool.
    """
    ay = rot[:, :, 1]
    frames = _Frames.of(centre, rot, lines)
    slab, closing = _finger_slabs(frames, lines, caster, config, gripper)
    widths = 2 * slab + config.width_margin
    ok = np.isfinite(slab) & (widths <= gripper.max_width)
    rows = np.nonzero(ok.any(axis=1))[0]
    if len(rows):
        ok[rows] &= ~_palm_blocked(frames, rows, widths[rows], lines, caster, gripper)
    fc, mu_label = _closing_contacts(closing, ay, config)

    cand = ok & fc
    rows = np.nonzero(cand.any(axis=1))[0]
    if len(rows) and len(eval_pts):
        ok[rows] &= _inner_counts(centre[rows], rot[rows], eval_pts, widths[rows], config, gripper) >= (
            config.empty_min_points
        )
    scores = np.where(ok & fc, mu_label, NO_GRASP_SCORE).astype(np.float32)
    # an empty slab (no object between the fingers) has width -inf: store the full opening instead, so
    # every stored width is finite (it is no grasp either way: ok is False there)
    widths = np.where(np.isfinite(widths), np.minimum(widths, gripper.max_width), gripper.max_width)
    return widths.astype(np.float32), scores, ~ok


def _finger_slabs(
    frames: _Frames, lines: _ProbeLines, caster: MeshRayCaster, config: AntipodalConfig, gripper: GripperSpec
) -> tuple[np.ndarray, _LineProbe]:
    """The finger-slab columns cast in ``lines.cast_order``, each for the orientations it can still change.

    Returns:
        slab: (B, D) float32 largest |y| of the object in the slab x <= depth, m (-inf: empty).
        closing: the closing line x = depth, z = 0 of each depth, as (B, D) arrays (``normal_*``:
            (B, D, 3)); orientations not cast there keep a miss.
    """
    b, n_d, zc = len(frames.centre), len(lines.depth_cols), lines.z_centre
    slab = np.full((b, n_d), -np.inf, np.float32)
    closing = _LineProbe(
        y_right=np.full((b, n_d), -np.inf, np.float32),
        y_left=np.full((b, n_d), np.inf, np.float32),
        inside=np.zeros((b, n_d), bool),
        normal_pos=np.zeros((b, n_d, 3), np.float32),
        normal_neg=np.zeros((b, n_d, 3), np.float32),
    )
    for col in lines.cast_order:
        k0 = int(lines.first_depth[col])
        rows = np.nonzero(~_saturated(slab[:, k0], config, gripper))[0]
        if not len(rows):
            continue
        probe = _probe(frames, rows, lines.x[col : col + 1], lines, caster)
        slab[rows, k0:] = np.maximum(slab[rows, k0:], probe.extent[0].max(axis=0)[:, None])
        for k in np.nonzero(lines.depth_cols == col)[0]:
            closing.y_right[rows, k] = probe.y_right[0, zc]
            closing.y_left[rows, k] = probe.y_left[0, zc]
            closing.inside[rows, k] = probe.inside[0, zc]
            closing.normal_pos[rows, k] = probe.normal_pos[0, zc]
            closing.normal_neg[rows, k] = probe.normal_neg[0, zc]
    return slab, closing


def _palm_blocked(frames: _Frames, rows: np.ndarray, widths: np.ndarray, lines: _ProbeLines,
                  caster: MeshRayCaster, gripper: GripperSpec) -> np.ndarray:
    """(R, D) bool: the palm lines of the orientations ``rows`` meet the object within the span of the
    fingers opened to ``widths`` ((R, D) m), or start inside it."""
    palm = _probe(frames, rows, lines.x[lines.n_finger :], lines, caster)
    n_lines = palm.inside.shape[0] * palm.inside.shape[1]
    half_span = (widths / 2 + gripper.finger_width)[None]  # (1, R, D)
    palm_in = palm.inside.reshape(n_lines, -1, 1) | (
        (palm.y_right.reshape(n_lines, -1, 1) >= -half_span)
        & (palm.y_left.reshape(n_lines, -1, 1) <= half_span)
    )
    return palm_in.any(axis=0)


def _closing_contacts(closing: _LineProbe, ay: np.ndarray, config: AntipodalConfig
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Force closure on the closing line x = depth, z = 0: (B, D) bool where both contacts hold with a
    μ of at most ``mu_max``, and the (B, D) μ label (``mu_step`` multiples)."""
    cos_r = np.einsum("bdk,bk->bd", closing.normal_pos, ay)  # right contact: inward normal · (-y)
    cos_l = -np.einsum("bdk,bk->bd", closing.normal_neg, ay)  # left contact: inward normal · (+y)
    cos = np.minimum(cos_r, cos_l)
    contact = (closing.y_right >= 0) & (closing.y_left <= 0) & (cos > 0) & ~closing.inside
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = np.sqrt(np.clip(1 - cos**2, 0, None)) / cos
    mu_label = np.maximum(np.ceil(mu / config.mu_step - 1e-4), 1) * config.mu_step
    return contact & (mu_label <= config.mu_max + GEOM_TOL), mu_label

INNER_CHUNK_ELEMENTS = 2_000_000
"""(orientation, model point) pairs transformed per chunk by :func:`_inner_counts` (≈ 12 B each)."""


def _inner_counts(
    centre: np.ndarray,
    rot: np.ndarray,
    eval_pts: np.ndarray,
    widths: np.ndarray,
    config: AntipodalConfig,
    gripper: GripperSpec,
) -> np.ndarray:
    """(C, D) number of eval points between the fingers.

    Between the fingers: ``-base_depth < x < depth``, ``|y| < w/2``, ``|z| < h/2`` (graspnetAPI's inner mask).
    A point's gripper-frame coordinate ``j`` is ``(d0·R0j + d1·R1j) + d2·R2j`` in float32 with
    ``d = point − centre``, the rounding of ``einsum("cmk,ckj->cmj")``, computed on contiguous (C, M)
    planes (one per axis) instead of (C, M, 3) triples.

    Args:
        centre: (C, 3) float32 grasp centres, m.
        rot: (C, 3, 3) float32 gripper axes (columns x, y, z).
        eval_pts: (M, 3) float32 model points, m.
        widths: (C, D) float32 openings, m.
    """
    counts = np.zeros(widths.shape, np.int64)
    chunk = max(1, INNER_CHUNK_ELEMENTS // max(len(eval_pts), 1))
    ex, ey, ez = (np.ascontiguousarray(eval_pts[:, j]) for j in range(3))
    for s in range(0, len(centre), chunk):
        r, c, w = rot[s : s + chunk], centre[s : s + chunk], widths[s : s + chunk]
        dx, dy, dz = ex[None] - c[:, 0, None], ey[None] - c[:, 1, None], ez[None] - c[:, 2, None]
        x = (dx * r[:, 0, 0, None] + dy * r[:, 1, 0, None]) + dz * r[:, 2, 0, None]
        ay = np.abs((dx * r[:, 0, 1, None] + dy * r[:, 1, 1, None]) + dz * r[:, 2, 1, None])
        az = np.abs((dx * r[:, 0, 2, None] + dy * r[:, 1, 2, None]) + dz * r[:, 2, 2, None])
        base = (x > -gripper.base_depth) & (az < gripper.height / 2)
        for k, depth in enumerate(config.grid.depths):
            inner = base & (x < depth) & (ay < w[:, k, None] / 2)
            counts[s : s + chunk, k] = np.count_nonzero(inner, axis=1)
    return counts
