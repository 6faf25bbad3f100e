"""``predict --rules recommended``: the simulator's grasp-selection rules (``grasp.selection``) on a real
frame, so that a robot executing ``grasps.npy[0]`` executes what ``simgrasp --rules recommended`` would.

The simulator knows its camera pose; a real frame does not, so the table is the workspace cloud's dominant
plane (RANSAC, ``geometry.support_plane``) and gravity its normal (a camera looking down at a table or a
bin floor; not for a wall-mounted shelf). Then, as the episode does (docs/simgrasp.md):

1. the predictor's grasps whose approach lies within ``max_approach_deg`` of straight down are examined
   (all of them when none does);
2. of the best ``max_candidates``, each is preceded by its copy centred between the fingers
   (``grasp.centring``) where the closing axis lies across the view;
3. the cloud check with a safety margin and the space hidden behind the observed points
   (``grasp.selection.cloud_collisions``);
4. the collision-free ones, most likely to hold first (the stability model, ``grasp.stability``);
5. with ``open_extra``, each free one opened as much wider as the cloud check passes.

Output order: the free candidates (by P(lifted) with a model, else by score), then the candidates that the
stricter check stopped, then the rest in the predictor's order (the cone's first) — nothing is dropped,
and the network's scores are kept as they are (so ``grasps.npy`` is *not* sorted by score: its order is
the choice).
The table lift (``PredictorConfig.lift_above_plane``) is the predictor's own, before its filter; the
episode's turn to vertical for flat objects is not applied here.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass

import numpy as np

from edgegrasp.errors import InputError
from edgegrasp.geometry.support_plane import MIN_PLANE_POINTS, Plane, fit_dominant_plane
from edgegrasp.grasp.centring import centred_first
from edgegrasp.grasp.collision import COLLISION_THRESH, COLLISION_VOXEL_SIZE
from edgegrasp.grasp.contacts import ObservedContacts
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.grasp.selection import (
    RECOMMENDED_RULES,
    approach_from_down_deg,
    camera_pose_from_plane,
    cloud_collisions,
    opened_wider,
    stability_order,
)

log = logging.getLogger(__name__)

MAX_CANDIDATES = 50
"""The predictor's best grasps examined by the rules (the episode's ``max_candidates``)."""
PLANE_VIEW_WARN_DEG = 60.0
"""A fitted table whose normal lies more than this from the camera's view axis (reversed) is warned about:
a camera looking at a wall or a shelf, where the dominant plane is not the table and "down" is wrong."""


@dataclass(frozen=True)
class RobotRules:
    """The selection rules (``sim.episode.EpisodeConfig``'s fields of the same meaning; None / 0: off).

    Attributes:
        max_approach_deg: grasps within this of straight down first, degrees.
        collision_clearance: the cloud check's safety margin, m.
        occlusion_depth: the space this far behind each observed point above the table counts as occupied, m.
        centre_max_shift: the centred copy's largest move along the closing axis, m.
        centre_across_view_deg: centre only closing axes within this of square to the camera ray, degrees.
        stability_model: a ``StabilityModel`` file (fitted for one checkpoint's scores and ranks).
        open_extra: each free grasp opened up to this much wider, m, as wide as the cloud check passes
            (``grasp.selection.opened_wider``).
        max_candidates: the best grasps examined.
        collision_thresh, collision_voxel_size: the cloud check's GSNet settings.
    """

    max_approach_deg: float | None = None
    collision_clearance: float = 0.0
    occlusion_depth: float = 0.0
    centre_max_shift: float | None = None
    centre_across_view_deg: float | None = None
    stability_model: str | None = None
    open_extra: float | None = None
    max_candidates: int = MAX_CANDIDATES
    collision_thresh: float = COLLISION_THRESH
    collision_voxel_size: float = COLLISION_VOXEL_SIZE

    def __post_init__(self) -> None:
        for name in ("collision_clearance", "occlusion_depth", "centre_max_shift", "collision_voxel_size",
                     "open_extra"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and 0 <= value <= 0.05):
                raise InputError(f"RobotRules.{name} must be in [0, 0.05] m, got {value!r}")
        for name in ("max_approach_deg", "centre_across_view_deg"):
            value = getattr(self, name)
            if value is not None and not 0 < value <= 180:
                raise InputError(f"RobotRules.{name} must be in (0, 180] degrees or None, got {value!r}")
        if not (isinstance(self.max_candidates, int) and self.max_candidates >= 1):
            raise InputError(f"RobotRules.max_candidates must be an integer ≥ 1, got {self.max_candidates!r}")

    @classmethod
    def recommended(cls) -> RobotRules:
        """The rules of ``RECOMMENDED_RULES`` that a real frame can apply (the table lift is the
        predictor's ``lift_above_plane``)."""
        names = {f for f in cls.__dataclass_fields__ if f in RECOMMENDED_RULES}
        return cls(**{name: RECOMMENDED_RULES[name] for name in names})


@dataclass(frozen=True)
class RankedGrasps:
    """The grasps in the rules' order and what the rules saw.

    Attributes:
        grasps: N (+ centred copies) grasps, camera frame, m; the rules' choice first.
        p_lifted: (N,) the stability model's P(lifted) of the free candidates, NaN for the others (and for
            all without a model).
        clear: (N,) bool: passed the rules' cloud check (False: stopped by it, or beyond
            ``max_candidates`` and not examined).
        table: the fitted table plane (camera frame), None when the frame had too few points.
    """

    grasps: GraspSet
    p_lifted: np.ndarray
    clear: np.ndarray
    table: Plane | None

    def summary(self, rules: RobotRules) -> dict:
        """JSON-ready record for ``grasps.json``: the rules, the plane, per-grasp P(lifted) and check."""
        return {
            "settings": asdict(rules),
            "table_plane": None if self.table is None else {"normal": self.table.normal.tolist(),
                                                             "offset": float(self.table.offset)},
            "p_lifted": [None if np.isnan(p) else round(float(p), 4) for p in self.p_lifted],
            "clear": [bool(c) for c in self.clear],
        }


def rank_for_robot(grasps: GraspSet, points: np.ndarray, rules: RobotRules,
                   gripper: GripperSpec = GRASPNET_GRIPPER, seed: int = 0) -> RankedGrasps:
    """The predictor's ``grasps`` (best score first) in the order the rules choose them (module docstring).

    Args:
        grasps: N grasps, camera frame, m, sorted by descending score.
        points: (M, 3) the workspace cloud, camera frame, m (the table in it).
        rules: the rules.
        gripper: the gripper's boxes for the cloud check and the centring.
        seed: the plane fit's RANSAC seed.
    """
    n = len(grasps)
    nothing = RankedGrasps(grasps, np.full(n, np.nan), np.zeros(n, bool), None)
    points = np.asarray(points, np.float64).reshape(-1, 3)
    if n == 0 or len(points) < MIN_PLANE_POINTS:
        return nothing
    table = fit_dominant_plane(points, seed=seed)  # its normal faces the camera: up
    facing = float(np.degrees(np.arccos(np.clip(-table.normal[2], -1.0, 1.0))))
    if facing > PLANE_VIEW_WARN_DEG:
        log.warning("robot rules: the workspace's dominant plane faces the camera at %.0f° from its view "
                    "axis (more than %.0f°): if it is not the table, 'down' and the table lift are wrong for "
                    "this frame (pass a workspace mask or box that holds the table)", facing,
                    PLANE_VIEW_WARN_DEG)
    pose = camera_pose_from_plane(table.normal, table.offset)
    pool, aside = grasps, grasps[:0]
    if rules.max_approach_deg is not None:  # as the episode: within the cone only, while any is
        steep = approach_from_down_deg(grasps, pose) > rules.max_approach_deg
        if not steep.all():
            pool, aside = grasps[~steep], grasps[steep]
    top = pool[: rules.max_candidates]
    rest = GraspSet.concatenate([pool[rules.max_candidates:], aside])
    contacts = ObservedContacts(points, gripper=gripper, camera_pose=pose)
    if rules.centre_max_shift is not None:
        top = centred_first(top, contacts, rules.centre_max_shift, rules.centre_across_view_deg)
    def check(candidates: GraspSet):
        return cloud_collisions(candidates, points, pose, voxel_size=rules.collision_voxel_size,
                                thresh=rules.collision_thresh, clearance=rules.collision_clearance,
                                occlusion_depth=rules.occlusion_depth, gripper=gripper)

    result = check(top)
    free = np.flatnonzero(~result.collision)
    p_free = np.full(len(free), np.nan)
    if rules.stability_model is not None and len(free):
        free, p_free = stability_order(top, free, contacts, pose, result.global_iou, rules.stability_model)
    blocked = np.flatnonzero(result.collision)
    chosen = top[free]
    if rules.open_extra is not None and len(chosen):
        chosen = opened_wider(chosen, rules.open_extra, gripper.max_width, lambda g: check(g).collision)
    ranked = GraspSet.concatenate([chosen, top[blocked], rest])
    p_lifted = np.concatenate([p_free, np.full(len(blocked) + len(rest), np.nan)])
    clear = np.concatenate([np.ones(len(free), bool), np.zeros(len(blocked) + len(rest), bool)])
    return RankedGrasps(ranked, p_lifted, clear, table)


def predictor_changes(rules: RobotRules | None, config) -> dict:
    """The ``PredictorConfig`` changes that go with ``rules``: the episode's table lift
    (``RECOMMENDED_RULES["table_margin"]`` as ``lift_above_plane``) where ``config`` has none; {} without
    rules."""
    if rules is None or config.lift_above_plane is not None:
        return {}
    return {"lift_above_plane": RECOMMENDED_RULES["table_margin"]}


def rules_applied(grasps: GraspSet, frame, rules: RobotRules, config) -> tuple[GraspSet, dict]:
    """A predicted frame's ``grasps`` in ``rules``' order and what the rules saw (``RankedGrasps.summary``):
    the frame's workspace cloud, the predictor ``config``'s gripper and sampling seed (the plane fit's)."""
    ranked = rank_for_robot(grasps, frame.point_cloud(), rules, config.gripper, seed=config.sampling_seed)
    return ranked.grasps, ranked.summary(rules)
