"""Per-frame GraspNet AP: grasp selection, ground-truth checks and precision@k (reference E.3–E.4).

For one frame (graspnetAPI ``eval_scene`` + ``eval_grasp``):

1. clip widths to [0, max_width]; grasp NMS (3 cm and 30°);
2. assign every grasp to the object owning the nearest posed model point (no distance threshold);
3. keep the best ``top_k_per_object`` grasps of each object, then those of them whose score reaches
   the frame's ``top_k``-th best score (graspnetAPI's ``min_score`` rule: ties at the cut stay);
4. collision / empty tests against all posed model points + the table, cropped to the assigned
   object's box ± 5 cm; force closure on the object's mesh for the grasps that pass;
5. sort by predicted score; precision@k(μ) = #{top-k grasps with 0 < μ_min ≤ μ} / k for
   k = 1..top_k; missing grasps count as failures. The result is a (top_k, n_μ) array.

AP = mean over k, μ and frames (×100); AP0.4 and AP0.8 average one μ column (:class:`APSummary`).

Ties in predicted score are broken by a stable sort (input order after NMS); graspnetAPI uses an
unstable ``argsort``, so dumps with many equal scores can differ from it by which tied grasps are kept.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from edgegrasp.eval.force_closure import NO_FRICTION, ContactFinder, grasp_friction
from edgegrasp.eval.gripper_checks import crop_box, gripper_box_checks, points_in_box
from edgegrasp.eval.model_points import TableGrid, transform_points
from edgegrasp.eval.protocol import AP04_COLUMN, AP08_COLUMN, GRASPNET_PROTOCOL, EvalProtocol
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.nms import grasp_nms

PERCENT = 100.0
"""AP values are reported in percent, as in the GraspNet-1Billion tables."""


@dataclass(frozen=True, eq=False)
class EvalObject:
    """One object as the evaluator sees it, in its model frame.

    Attributes:
        obj_id: GraspNet object id.
        points: (M, 3) float64 voxel-sampled ply vertices, metres, model frame.
        contacts: ray caster over the object's mesh (model frame) for force closure.
    """

    obj_id: int
    points: np.ndarray
    contacts: ContactFinder


@dataclass(frozen=True, eq=False)
class FrameScene:
    """Ground truth of one frame.

    Attributes:
        objects: the objects of the frame.
        poses: (n, 4, 4) float64 model → current camera, in ``objects`` order.
        table: the table points posed in the camera (None = no table).
    """

    objects: tuple[EvalObject, ...]
    poses: np.ndarray
    table: TableGrid | None = None

    def __post_init__(self) -> None:
        poses = np.asarray(self.poses, dtype=np.float64).reshape(-1, 4, 4)
        if len(poses) != len(self.objects):
            raise ValueError(f"FrameScene: {len(self.objects)} objects but {len(poses)} poses")
        object.__setattr__(self, "poses", poses)

    def posed_points(self) -> list[np.ndarray]:
        """Per object, (M_i, 3) model points in the camera frame."""
        return [transform_points(o.points, p) for o, p in zip(self.objects, self.poses)]

    def points_in_box(self, posed: list[np.ndarray], lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """(M, 3) scene points (all posed model points + table) strictly inside ``lo < p < hi``."""
        parts = [points_in_box(np.concatenate(posed), lo, hi)] if posed else []
        if self.table is not None:
            parts.append(self.table.points_in_box(lo, hi))
        return np.concatenate(parts) if parts else np.zeros((0, 3))


@dataclass(frozen=True, eq=False)
class FrameEvaluation:
    """Outcome of one frame.

    Attributes:
        precision: (top_k, n_μ) float64 precision@k per friction coefficient, fractions.
        grasps: the evaluated grasps (≤ ~top_k), sorted by predicted score, descending;
            ``object_ids`` holds the object each was assigned to.
        friction: (n,) float64 minimum force-closure μ, or −1 (collided, empty or no closure).
        collision: (n,) bool, a finger or the palm hits the scene.
        empty: (n,) bool, fewer than the threshold of points between the fingers.
        num_input: grasps in the dump.
        num_after_nms: grasps left after NMS.
    """

    precision: np.ndarray
    grasps: GraspSet
    friction: np.ndarray
    collision: np.ndarray
    empty: np.ndarray
    num_input: int
    num_after_nms: int

    @property
    def ap(self) -> float:
        """This frame's AP, percent."""
        return float(PERCENT * self.precision.mean())


@dataclass(frozen=True)
class APSummary:
    """AP numbers over a set of frames, percent.

    Attributes:
        ap: mean over frames, k and μ.
        ap04: mean of the μ = 0.4 column.
        ap08: mean of the μ = 0.8 column.
        ap_per_mu: mean of each μ column, in ``friction_coefficients`` order.
        num_frames: frames averaged.
    """

    ap: float
    ap04: float
    ap08: float
    ap_per_mu: tuple[float, ...]
    num_frames: int

    @classmethod
    def from_precision(cls, precision: np.ndarray) -> APSummary:
        """From per-frame precision arrays (F, top_k, n_μ) (F = 0 gives zeros)."""
        acc = np.asarray(precision, dtype=np.float64)
        if acc.ndim != 3:
            raise ValueError(f"APSummary: expected (frames, k, mu) precision, got shape {acc.shape}")
        if acc.shape[0] == 0:
            return cls(0.0, 0.0, 0.0, tuple(0.0 for _ in range(acc.shape[2])), 0)
        per_mu = PERCENT * acc.mean(axis=(0, 1))
        return cls(
            ap=float(per_mu.mean()),
            ap04=float(per_mu[AP04_COLUMN]),
            ap08=float(per_mu[AP08_COLUMN]),
            ap_per_mu=tuple(float(v) for v in per_mu),
            num_frames=int(acc.shape[0]),
        )

    def to_dict(self, protocol: EvalProtocol = GRASPNET_PROTOCOL) -> dict:
        return {
            "AP": self.ap,
            "AP0.8": self.ap08,
            "AP0.4": self.ap04,
            "AP_mu": {f"{mu:.1f}": v for mu, v in zip(protocol.friction_coefficients, self.ap_per_mu)},
            "frames": self.num_frames,
        }


# ---------------------------------------------------------------------------------------------- steps
def clip_widths(grasps: GraspSet, max_width: float) -> GraspSet:
    """Widths clipped to [0, max_width] (graspnetAPI clips before evaluating)."""
    if len(grasps) == 0 or grasps.widths.max() <= max_width:
        return grasps
    return dataclasses.replace(grasps, widths=np.clip(grasps.widths, 0.0, max_width))


def assign_to_objects(translations: np.ndarray, posed_points: list[np.ndarray]) -> np.ndarray:
    """Index of the object owning the nearest posed model point of each grasp centre (no threshold).

    Args:
        translations: (N, 3) grasp centres, metres, camera frame.
        posed_points: per object (M_i, 3) model points, camera frame.
    Returns:
        (N,) int64 object indices into ``posed_points`` (−1 when there are no model points).
    """
    owner = np.concatenate([np.full(len(p), i, dtype=np.int64) for i, p in enumerate(posed_points)] or [[]])
    if len(owner) == 0 or len(translations) == 0:
        return np.full(len(translations), -1, dtype=np.int64)
    _, nearest = cKDTree(np.concatenate(posed_points)).query(translations, k=1)
    return owner[nearest]


def select_top_grasps(
    scores: np.ndarray, assignment: np.ndarray, num_objects: int, per_object: int, top_k: int
) -> np.ndarray:
    """Indices of the grasps to evaluate: best ``per_object`` per object, then graspnetAPI's top-k cut.

    The cut keeps every per-object grasp whose score is ≥ the ``top_k``-th best pooled score (or the
    lowest pooled score when fewer are pooled), so ties at the cut may keep more than ``top_k``.

    Args:
        scores: (N,) predicted scores.
        assignment: (N,) object index per grasp (−1 = unassigned, never selected).
        num_objects: number of objects.
        per_object: grasps kept per object.
        top_k: grasps kept per frame.
    Returns:
        (n,) int64 indices, grouped by object (in object order), each group by descending score.
    """
    groups = []
    for obj in range(num_objects):  # a loop over the frame's few objects; each step is vectorised
        members = np.nonzero(assignment == obj)[0]
        order = np.argsort(-scores[members], kind="stable")
        groups.append(members[order[:per_object]])
    pooled = np.concatenate(groups) if groups else np.zeros(0, dtype=np.int64)
    if len(pooled) == 0:
        return pooled.astype(np.int64)
    ranked = np.sort(scores[pooled])[::-1]
    min_score = ranked[min(top_k, len(ranked)) - 1]
    return pooled[scores[pooled] >= min_score].astype(np.int64)


def precision_at_k(friction: np.ndarray, coefficients: tuple[float, ...], top_k: int) -> np.ndarray:
    """Precision@k for k = 1..top_k of grasps already sorted by predicted score.

    Args:
        friction: (n,) minimum force-closure μ per grasp (−1 = failure), best-scored first.
        coefficients: μ values (columns).
        top_k: largest k.
    Returns:
        (top_k, n_μ) float64; row k−1 = #{first k grasps with 0 < μ_min ≤ μ} / k, grasps beyond
        ``n`` counting as failures.
    """
    mu = np.asarray(coefficients, dtype=np.float64)
    success = (friction[:top_k, None] > 0) & (friction[:top_k, None] <= mu[None, :])  # (min(n,K), n_mu)
    hits = np.zeros((top_k, len(mu)))
    if len(success):
        cum = np.cumsum(success, axis=0)
        hits[: len(cum)] = cum
        hits[len(cum) :] = cum[-1]
    return hits / np.arange(1, top_k + 1)[:, None]


# ---------------------------------------------------------------------------------------------- frame
def evaluate_frame(
    grasps: GraspSet, scene: FrameScene, protocol: EvalProtocol = GRASPNET_PROTOCOL
) -> FrameEvaluation:
    """GraspNet precision@k of one frame's predicted grasps.

    Args:
        grasps: predictions, camera frame (scores higher = better; widths ≥ 0, metres).
        scene: the frame's ground truth (objects, poses, table).
        protocol: metric parameters.
    Returns:
        :class:`FrameEvaluation` whose ``precision`` is (top_k, n_μ).
    """
    num_input = len(grasps)
    grasps = clip_widths(grasps, protocol.max_width)
    if len(grasps):
        grasps = grasp_nms(grasps, protocol.nms_translation_thresh, protocol.nms_rotation_thresh)
    num_after_nms = len(grasps)
    posed = scene.posed_points()
    assignment = assign_to_objects(grasps.translations, posed)
    chosen = select_top_grasps(
        grasps.scores, assignment, len(scene.objects), protocol.top_k_per_object, protocol.top_k
    )
    selected = grasps[chosen]
    owner = assignment[chosen]
    friction = np.full(len(selected), NO_FRICTION)
    collision = np.zeros(len(selected), dtype=bool)
    empty = np.zeros(len(selected), dtype=bool)
    if len(selected):
        for obj in np.unique(owner):  # per object of the frame; vectorised over its grasps
            rows = np.nonzero(owner == obj)[0]
            f, c, e = _check_object_grasps(selected[rows], posed, scene, obj, protocol)
            friction[rows], collision[rows], empty[rows] = f, c, e
    order = np.argsort(-selected.scores, kind="stable")
    ids = np.array([scene.objects[i].obj_id for i in owner], dtype=np.int64)
    selected = dataclasses.replace(selected, object_ids=ids)[order]
    friction, collision, empty = friction[order], collision[order], empty[order]
    return FrameEvaluation(
        precision=precision_at_k(friction, protocol.friction_coefficients, protocol.top_k),
        grasps=selected,
        friction=friction,
        collision=collision,
        empty=empty,
        num_input=num_input,
        num_after_nms=num_after_nms,
    )


def _check_object_grasps(
    grasps: GraspSet,
    posed: list[np.ndarray],
    scene: FrameScene,
    obj: int,
    protocol: EvalProtocol,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(friction, collision, empty) of the grasps assigned to object index ``obj``."""
    nearby = scene.points_in_box(posed, *crop_box(posed[obj], protocol.scene_crop_margin))
    check = gripper_box_checks(
        grasps.rotations,
        grasps.translations,
        grasps.widths,
        grasps.depths,
        nearby,
        protocol.gripper,
        protocol.empty_points_thresh,
    )
    friction = np.full(len(grasps), NO_FRICTION)
    ok = ~check.failed
    if ok.any():
        pose = scene.poses[obj]
        rot_t = pose[:3, :3].T  # camera → model rotation
        centres = grasps.translations[ok] + grasps.depths[ok, None] * grasps.approaches[ok]
        centres_model = (centres - pose[:3, 3]) @ rot_t.T
        axes_model = grasps.closing_axes[ok] @ rot_t.T
        friction[ok] = grasp_friction(
            scene.objects[obj].contacts,
            centres_model,
            axes_model,
            grasps.widths[ok],
            protocol.friction_coefficients,
        )
    return friction, check.collision, check.empty
