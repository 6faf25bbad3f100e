"""One scene's episode: clutter removal (paper Table IV) or ordered grasping (Table V).

Loop: render the frame → predict → choose the first of the predictor's grasps (best first) that the
observed cloud does not collide with (``ModelFreeCollisionDetector``, what a robot knows; the best one
when none is free) → execute it in pybullet → take lifted objects out → repeat.

- **clutter removal** (``targets`` None): until the table is clear, ``len(objects) + extra_attempts``
  attempts, or ``max_consecutive_failures`` failures in a row; any lifted object is a success.
- **ordered grasping** (``targets`` given): the targets in order, each with up to ``target_attempts``
  tries; the predictor gets the target's mask; only lifting the target is a success (lifting another
  object is ``missed``, and that object leaves the scene).

Metrics (the paper's, after [17], [20]): SR = successful attempts / attempts, CR = successful attempts /
objects (clutter) or targets (ordered). A predictor that returns no grasp costs an attempt (``no_grasp``).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from edgegrasp.errors import InputError
from edgegrasp.grasp.centring import centred_first
from edgegrasp.grasp.collision import COLLISION_THRESH, COLLISION_VOXEL_SIZE, CollisionResult
from edgegrasp.grasp.contacts import ContactMeasure, ObservedContacts, squared_to_contacts
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.grasp.selection import (  # noqa: F401  (re-exported: the episode's rules, by their old names)
    DOWN_WORLD,
    OPEN_WIDE_STEP,
    RECOMMENDED_RULES,
    approach_from_down_deg,
    camera_down,
    cloud_collisions,
    hidden_behind,
    load_stability_model,
    stability_order,
    turned_to_vertical,
)
from edgegrasp.grasp.selection import opened_wider as wider_opening
from edgegrasp.grasp.table_lift import LIFT_MIN_DEPTH, with_cleared_depths
from edgegrasp.sim.gripper import GraspOutcome, SimGripperConfig, depths_clear_of_table
from edgegrasp.sim.predictors import Predictor
from edgegrasp.sim.world import Observation, SimWorld

COLLISION_FALLBACKS = ("first", "least_occupied")
"""What ``EpisodeConfig.collision_fallback`` may name."""
MAX_CLEARANCE = 0.05
"""Largest collision clearance and voxel the episode accepts, m (more is a unit mistake: mm for m)."""


@dataclass(frozen=True)
class EpisodeConfig:
    """Attempt limits and grasp choice.

    Attributes:
        extra_attempts: clutter removal may take this many attempts more than there are objects.
        max_consecutive_failures: clutter removal stops after this many failures in a row.
        target_attempts: tries per target in ordered grasping.
        max_candidates: the predictor's best grasps examined by the collision check.
        exact_candidates: the best grasps of a privileged predictor (the oracle) examined by the
            simulator's exact sweep instead (in a bin the best label grasps are mostly against a wall).
        collision_thresh: occupied share of the gripper's voxels that still counts as collision-free
            (``grasp.collision``; GSNet's 0.01).
        stop_on_no_grasp: after a predictor returned no grasp (one failed attempt), end the clutter-removal
            episode, or the current target's tries in ordered grasping (a
            re-render of the same scene would mostly give the same answer).
        repeat_translation, repeat_rotation_deg: a candidate this close (m, and degrees) to a grasp that
            failed earlier in the episode is not tried again (for every predictor alike).
        max_approach_deg: grasp selection by what the robot knows, gravity (the calibrated camera pose):
            candidates whose approach lies more than this from straight down are passed over while any
            candidate within it remains (failure taxonomy, docs/simgrasp.md: 47 % of the grasps within
            15° of straight down lifted, 0 of 9 beyond 45°). None: the predictor's score order alone
            (the paper's and GSNet's selection).
        check_executed_opening: the cloud check places the fingers where the simulated gripper opens them
            (the grasp's width plus its ``open_margin``, capped at the largest opening) instead of at the
            predicted width (GSNet's check, the default).
        collision_clearance: safety margin of the cloud check, m (``ModelFreeCollisionDetector.detect``'s
            ``clearance``: points this close outside the fingers, bottom and approach box count; 0: the
            gripper's boxes as they are).
        collision_voxel_size: the cloud check's down-sampling voxel, m (GSNet's 0.01).
        occlusion_depth: the cloud check also counts the space up to this far behind every observed point
            above the table (along its camera ray) as occupied, m (``geometry.occlusion``; 0: the observed
            points alone, GSNet's check).
        max_contact_angle_deg: grasp selection by the observed contacts (``grasp.contacts``): candidates
            whose squarer observed side (the smaller angle between the outward surface normal where a
            finger lands and the closing axis) lies beyond this, or with more than one table-top cluster
            between the fingers, are examined after the others (a collision-free one of them is taken
            only when no square candidate is free); None: off.
            (The other side is mostly hidden from one view: its outermost visible points lie on the
            object's top, and its angle did not separate slips from successes on the tuning scenes,
            docs/simgrasp.md.)
        vertical_within_deg: candidates whose approach lies within this of straight down are turned to
            approach straight down about their centre, the closing axis keeping its horizontal direction
            (a top-down grasp with horizontal fingers, what the oracle's best labels mostly are), before
            the cloud check; None: off.
        square_within_deg: each candidate is turned about its approach axis, by up to this in steps of
            ``grasp.contacts.SQUARE_STEP_DEG``, to where its squarer observed contact is most square
            (``grasp.contacts``; kept as it is where no contact is observed), before the cloud check;
            None: off.
        centre_max_shift: each candidate moved along its closing axis until the observed points between its
            fingers are centred (``grasp.centring``), by at most this, m, is examined just before its
            original (which stays a candidate), before the cloud check; None: off.
        centre_across_view_deg: with ``centre_max_shift``, only candidates whose closing axis lies within
            this of square to the camera ray are centred (``grasp.centring.across_view``: from an oblique
            view an axis pointing into it sees the object cut on its far side); None: every candidate.
        collision_fallback: the grasp executed when every candidate collides in the cloud check:
            ``first`` (the best-scoring one) or ``least_occupied`` (the one whose gripper boxes hold the
            fewest scene voxels, ``global_iou``; ties in score order).
        stability_model: a :class:`~edgegrasp.grasp.stability.StabilityModel` file: of the candidates
            the cloud check passes, the one it gives the highest P(lifted) is executed (not the first in
            score order); None: off.
        table_margin: grasp selection by the table plane (what a calibrated robot knows): candidates whose
            fingers or palm would come closer than this to the table, m, are lifted along their approach
            (a shallower depth, down to ``grasp.table_lift.LIFT_MIN_DEPTH``;
            ``sim.gripper.depths_clear_of_table``, the oracle's own rule) until they clear it, before the
            cloud check; None: off (the model's depths as they are).
        lift_turn_within_deg: with ``table_margin``, a candidate that no depth lifts clear and whose
            approach lies within this of straight down is turned to approach straight down (about its
            centre) and lifted so, where that clears it (:func:`lifted_clear_of_table`); None: off.
        open_extra: the chosen collision-free grasp is executed opened up to this much wider, m: the widest
            of ``w + k · OPEN_WIDE_STEP`` (capped where the gripper's opening stops growing) that the cloud
            check passes, else as predicted (a parallel gripper closes until the fingers touch, so the
            opening only has to clear the object: the fingers of an off-centre grasp otherwise land on it;
            docs/simgrasp.md); None: off.
        label_candidates: execution labels (``sim.execution_labels``): at every attempt, up to this many
            of the candidates the cloud check passes are each executed from the attempt's state (the scene
            put back after each) and recorded with their features, before the attempt goes on as without;
            0: off.
    """

    extra_attempts: int = 2
    max_consecutive_failures: int = 3
    target_attempts: int = 2
    max_candidates: int = 50
    exact_candidates: int = 50
    collision_thresh: float = COLLISION_THRESH
    stop_on_no_grasp: bool = True
    repeat_translation: float = 0.01
    repeat_rotation_deg: float = 15.0
    max_approach_deg: float | None = None
    check_executed_opening: bool = False
    collision_clearance: float = 0.0
    collision_voxel_size: float = COLLISION_VOXEL_SIZE
    occlusion_depth: float = 0.0
    collision_fallback: str = "first"
    max_contact_angle_deg: float | None = None
    vertical_within_deg: float | None = None
    square_within_deg: float | None = None
    centre_max_shift: float | None = None
    centre_across_view_deg: float | None = None
    stability_model: str | None = None
    table_margin: float | None = None
    lift_turn_within_deg: float | None = None
    open_extra: float | None = None
    label_candidates: int = 0

    @property
    def uses_observed_contacts(self) -> bool:
        """Whether a rule reads the observation's contacts (``grasp.contacts``) to choose a grasp."""
        return (self.max_contact_angle_deg is not None or self.square_within_deg is not None
                or self.stability_model is not None or self.centre_max_shift is not None)

    def __post_init__(self) -> None:
        if self.max_contact_angle_deg is not None and not 0 < self.max_contact_angle_deg <= 180:
            raise InputError(f"EpisodeConfig.max_contact_angle_deg must be in (0, 180] degrees or None, "
                             f"got {self.max_contact_angle_deg!r}")
        if self.collision_fallback not in COLLISION_FALLBACKS:
            raise InputError(f"EpisodeConfig.collision_fallback must be one of {COLLISION_FALLBACKS}, got "
                             f"{self.collision_fallback!r}")
        optional = ("table_margin", "centre_max_shift", "open_extra")  # None: the rule is off
        for name in ("collision_clearance", "occlusion_depth", "collision_voxel_size", *optional):
            open_zero = name in ("collision_voxel_size", "centre_max_shift", "open_extra")  # > 0
            _check_metres(name, getattr(self, name), open_zero=open_zero, optional=name in optional)
        for name in ("max_approach_deg", "vertical_within_deg", "square_within_deg", "lift_turn_within_deg",
                     "centre_across_view_deg"):
            value = getattr(self, name)
            if value is not None and not 0 < value <= 180:
                raise InputError(f"EpisodeConfig.{name} must be in (0, 180] degrees or None, got {value!r}")
        for name in ("extra_attempts", "max_consecutive_failures", "target_attempts", "max_candidates",
                     "exact_candidates",
                     "label_candidates"):
            value, least = getattr(self, name), 0 if name in ("extra_attempts", "label_candidates") else 1
            if not isinstance(value, int) or value < least:
                raise InputError(f"EpisodeConfig.{name} must be an integer ≥ {least}, got {value!r}")
        if self.stability_model is not None and not Path(self.stability_model).is_file():
            raise InputError(f"EpisodeConfig.stability_model: {self.stability_model}: no such file")


def _check_metres(name: str, value: float | None, open_zero: bool, optional: bool) -> None:
    """Refuse an ``EpisodeConfig`` length outside [0, MAX_CLEARANCE] m ((0, …] with ``open_zero``: a voxel
    is > 0); None passes where ``optional`` (the rule is off)."""
    if value is None and optional:
        return
    above_low = value is not None and (0 < value if open_zero else 0 <= value)
    if not (above_low and np.isfinite(value) and value <= MAX_CLEARANCE):
        raise InputError(f"EpisodeConfig.{name} must be in {'(' if open_zero else '['}0, {MAX_CLEARANCE}] m"
                         f"{' or None' if optional else ''}, got {value!r}")


@dataclass(frozen=True)
class Choice:
    """The grasp chosen from a prediction.

    Attributes:
        grasp: one grasp (camera frame) or None (the predictor returned none).
        candidates: grasps the predictor returned.
        collision_free: whether the chosen grasp passed the point-cloud check.
    """

    grasp: GraspSet | None
    candidates: int
    collision_free: bool


@dataclass(frozen=True)
class Attempt:
    """One executed (or failed-before-execution) attempt.

    Attributes:
        index: attempt number in the scene, from 0.
        target: the target object (ordered grasping) or None.
        reason: ``success`` or the failure reason.
        held_ids: objects lifted out.
        left_table: objects that left the table during the attempt (removed, not counted).
        grasp: the executed grasp as graspnetAPI's 17 numbers (camera frame) or None.
        candidates: grasps the predictor returned.
        collision_free: the grasp passed the point-cloud check.
        detail: a line about what happened.
        predict_s, sim_s: wall time of the prediction and of the simulation, s.
        image: the attempt's picture, relative to the output folder ('' when none).
        geometry: the executed grasp against the scene before it ran (``sim.failures.grasp_geometry``:
            nearest object, centre–COM offsets, width against the object's extent, approach, depth,
            score rank); {} without a grasp (and in reports written before it was measured).
    """

    index: int
    target: int | None
    reason: str
    held_ids: tuple[int, ...]
    left_table: tuple[int, ...]
    grasp: list[float] | None
    candidates: int
    collision_free: bool
    detail: str
    predict_s: float
    sim_s: float
    image: str = ""
    geometry: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.reason == "success"


@dataclass(frozen=True)
class EpisodeResult:
    """One scene's episode.

    Attributes:
        scene_id: dataset scene id.
        mode: ``clutter`` or ``ordered``.
        predictor: the predictor's name.
        object_ids: objects on the table after loading.
        targets: ordered grasping's targets (empty for clutter removal).
        attempts: every attempt.
        removed: objects lifted out (the targets only count for CR in ordered grasping).
        left_table: objects that left the table (at loading or during attempts).
        wall_s: wall time of the episode, s.
    """

    scene_id: int
    mode: str
    predictor: str
    object_ids: tuple[int, ...]
    targets: tuple[int, ...]
    attempts: tuple[Attempt, ...]
    removed: tuple[int, ...]
    left_table: tuple[int, ...]
    wall_s: float

    @property
    def num_objects(self) -> int:
        """N_no: the objects (clutter) or targets (ordered) to remove."""
        return len(self.targets) if self.mode == "ordered" else len(self.object_ids)

    @property
    def successes(self) -> int:
        return sum(a.success for a in self.attempts)

    @property
    def success_rate(self) -> float:
        """SR = N_sa / N_ta (0 without attempts)."""
        return self.successes / len(self.attempts) if self.attempts else 0.0

    @property
    def completion_rate(self) -> float:
        """CR = N_sa / N_no (0 without objects)."""
        return min(1.0, self.successes / self.num_objects) if self.num_objects else 0.0

    def to_dict(self) -> dict:
        out = asdict(self)
        out.update(
            successes=self.successes,
            success_rate=self.success_rate,
            completion_rate=self.completion_rate,
            num_objects=self.num_objects,
        )
        return out

    @classmethod
    def from_dict(cls, data: dict) -> EpisodeResult:
        attempts = tuple(
            Attempt(**{**a, "held_ids": tuple(a["held_ids"]), "left_table": tuple(a["left_table"])})
            for a in data["attempts"]
        )
        return cls(
            scene_id=int(data["scene_id"]),
            mode=data["mode"],
            predictor=data["predictor"],
            object_ids=tuple(data["object_ids"]),
            targets=tuple(data["targets"]),
            attempts=attempts,
            removed=tuple(data["removed"]),
            left_table=tuple(data["left_table"]),
            wall_s=float(data["wall_s"]),
        )


def near_failed(grasps: GraspSet, failed: GraspSet, config: EpisodeConfig) -> np.ndarray:
    """(N,) bool: the grasp lies within the repeat thresholds of one of the ``failed`` ones (same frame)."""
    if len(failed) == 0 or len(grasps) == 0:
        return np.zeros(len(grasps), bool)
    dist = np.linalg.norm(grasps.translations[:, None] - failed.translations[None], axis=2)  # (N, F)
    cos = (np.einsum("nij,fij->nf", grasps.rotations, failed.rotations) - 1) / 2
    angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return ((dist < config.repeat_translation) & (angle < config.repeat_rotation_deg)).any(axis=1)


def checked_widths(grasps: GraspSet, config: EpisodeConfig, gripper: GripperSpec,
                   open_margin: float = 0.0) -> GraspSet:
    """The grasps as the episode's cloud check tests them: with ``check_executed_opening``, opened as the
    simulated gripper opens them (``min(max_width, w + open_margin)``); otherwise as predicted."""
    if not config.check_executed_opening:
        return grasps
    return replace(grasps, widths=np.minimum(gripper.max_width, grasps.widths + open_margin))


def prefer(grasps: GraspSet, keep: np.ndarray) -> GraspSet:
    """``grasps[keep]`` where any is kept, else all of them (a selection rule never leaves nothing)."""
    return grasps[keep] if keep.any() else grasps


def candidates(
    grasps: GraspSet, observation: Observation, config: EpisodeConfig, *,
    failed: GraspSet | None = None, gripper: GripperSpec = GRASPNET_GRIPPER,
    contacts: ObservedContacts | None = None, open_margin: float = 0.0, limit: int | None = None,
) -> GraspSet:
    """The grasps the cloud check examines, best first: not near an earlier ``failed`` one, within
    ``max_approach_deg`` of straight down where any is, the best ``max_candidates`` (turned to straight
    down with ``vertical_within_deg``; each moved one centred just before it with ``centre_max_shift``;
    lifted clear of the table with ``table_margin``); with
    ``max_contact_angle_deg``, those with an observed contact within it of square come first (a grasp
    whose contacts the cloud does not show counts as square), so that the cloud check takes a free square
    grasp where there is one, else a free one. ``contacts``: the observation's, when the caller has
    them already (:func:`observed_contacts`; built here otherwise). ``open_margin``: how much wider than
    each grasp the gripper opens (the fingers that the table lift keeps clear). ``limit``: how many to
    keep instead of ``max_candidates``."""
    if failed is not None and len(grasps):
        grasps = grasps[~near_failed(grasps, failed, config)]
    if config.max_approach_deg is not None and len(grasps):
        down = approach_from_down_deg(grasps, observation.camera_pose)
        grasps = prefer(grasps, down <= config.max_approach_deg)
    top = grasps[: config.max_candidates if limit is None else limit]
    if config.vertical_within_deg is not None and len(top):
        top = turned_to_vertical(top, observation.camera_pose, config.vertical_within_deg)
    if config.square_within_deg is not None and len(top):
        contacts = contacts or observed_contacts(observation, gripper)
        top = squared_to_contacts(top, contacts, config.square_within_deg)
    if config.centre_max_shift is not None and len(top):
        contacts = contacts or observed_contacts(observation, gripper)
        top = centred_first(top, contacts, config.centre_max_shift, config.centre_across_view_deg)
    if config.max_contact_angle_deg is not None and len(top):
        measure = (contacts or observed_contacts(observation, gripper)).measure(top)
        best = np.fmin(measure.angles[:, 0], measure.angles[:, 1])  # the squarer side; NaN: nothing seen
        square = ~(best > config.max_contact_angle_deg) & (measure.clusters <= 1)
        top = top[np.argsort(~square, kind="stable")]  # square ones first, each group in score order
    if config.table_margin is not None and len(top):
        top = lifted_clear_of_table(top, observation.camera_pose, config.table_margin, gripper, open_margin,
                                    config.lift_turn_within_deg)
    return top


def lifted_clear_of_table(grasps: GraspSet, camera_pose: np.ndarray, margin: float,
                          gripper: GripperSpec = GRASPNET_GRIPPER, open_margin: float = 0.0,
                          turn_within_deg: float | None = None) -> GraspSet:
    """The grasps, each whose opened gripper (``gripper``'s boxes, ``open_margin`` wider than the grasp)
    would come closer than ``margin`` (m) to the table given the shallower depth that keeps it ``margin``
    above (``sim.gripper.depths_clear_of_table``), where that depth is at least
    ``grasp.table_lift.LIFT_MIN_DEPTH``. With ``turn_within_deg``, one that no such depth lifts and whose
    approach lies within that angle of straight down is turned to approach straight down about its centre
    first (:func:`turned_to_vertical`: a tilted gripper's lower finger corner reaches below its tips,
    which a flat object's grasp cannot spare) and lifted so, where that lifts it. The others as they
    are (the cloud check still sees their collision)."""
    sim_gripper = SimGripperConfig(spec=gripper, open_margin=open_margin)
    depths = depths_clear_of_table(grasps, camera_pose, sim_gripper, margin)
    out = with_cleared_depths(grasps, depths)
    stuck = (depths < LIFT_MIN_DEPTH) if turn_within_deg is not None else np.zeros(len(grasps), bool)
    if not stuck.any():
        return out
    turned = turned_to_vertical(grasps[stuck], camera_pose, turn_within_deg)
    turned_depths = depths_clear_of_table(turned, camera_pose, sim_gripper, margin)
    ok = turned_depths >= LIFT_MIN_DEPTH
    if not ok.any():
        return out
    rows = np.flatnonzero(stuck)[ok]
    rotations, new_depths = out.rotations.copy(), out.depths.copy()
    rotations[rows], new_depths[rows] = turned.rotations[ok], turned_depths[ok]
    return replace(out, rotations=rotations, depths=new_depths)


def choose_grasp(
    grasps: GraspSet,
    observation: Observation,
    config: EpisodeConfig,
    failed: GraspSet | None = None,
    exact_check=None,
    gripper: GripperSpec = GRASPNET_GRIPPER,
    open_margin: float = 0.0,
    contacts: ObservedContacts | None = None,
) -> Choice:
    """The first of the predictor's best ``max_candidates`` grasps (:func:`candidates`: not near an earlier
    ``failed`` one; within ``max_approach_deg`` of straight down where any is; square observed contacts
    first with ``max_contact_angle_deg``) that the observed cloud does not collide
    with (under ``gripper``'s boxes: the simulated gripper's spec, opened ``open_margin`` wider than the
    grasp when the config checks the executed opening) — with a ``stability_model``, the free one it
    gives the highest P(lifted); when all collide, the config's ``collision_fallback`` (the first one, or
    the least occupied); None when none.

    ``exact_check`` (``grasp -> bool``, the ground-truth oracle's privilege): the first of the best
    ``exact_candidates`` it passes instead, before the cloud test. ``contacts``: passed on to
    :func:`candidates`.
    """
    n = len(grasps)
    limit = config.exact_candidates if exact_check is not None else config.max_candidates
    top = candidates(grasps, observation, config, failed=failed, gripper=gripper, contacts=contacts,
                     open_margin=open_margin, limit=limit)
    if len(top) == 0:
        return Choice(None, n, False)
    if exact_check is not None:
        for k in range(len(top)):
            if exact_check(top[k : k + 1]):
                return Choice(top[k : k + 1], n, True)
    result = cloud_check(top, observation, config, gripper, open_margin)
    if result is None:
        return Choice(top[:1], n, False)
    free = np.flatnonzero(~result.collision)
    if len(free) == 0:
        k = int(np.argmin(result.global_iou)) if config.collision_fallback == "least_occupied" else 0
        return Choice(top[k : k + 1], n, False)
    if config.stability_model is not None:  # the free candidate most likely to hold
        contacts = contacts or observed_contacts(observation, gripper)
        free, _ = stability_order(top, free, contacts, observation.camera_pose, result.global_iou,
                                  config.stability_model)
    chosen = top[int(free[0]) : int(free[0]) + 1]
    if config.open_extra is not None:
        chosen = opened_wider(chosen, observation, config, gripper, open_margin)
    return Choice(chosen, n, True)


def opened_wider(grasp: GraspSet, observation: Observation, config: EpisodeConfig,
                 gripper: GripperSpec = GRASPNET_GRIPPER, open_margin: float = 0.0) -> GraspSet:
    """``grasp`` at the widest width ``w + k · OPEN_WIDE_STEP`` ≤ ``w + open_extra`` (at most
    ``gripper.max_width − open_margin``: wider, the opening no longer grows) that the episode's cloud check
    passes (``grasp.selection.opened_wider``); as it is where none does."""
    def collides(copies: GraspSet) -> np.ndarray:
        result = cloud_check(copies, observation, config, gripper, open_margin)
        return np.zeros(len(copies), bool) if result is None else result.collision

    return wider_opening(grasp, config.open_extra, gripper.max_width - open_margin, collides)


def cloud_check(top: GraspSet, observation: Observation, config: EpisodeConfig,
                gripper: GripperSpec = GRASPNET_GRIPPER, open_margin: float = 0.0) -> CollisionResult | None:
    """The episode's collision check of the candidates ``top`` against the observed cloud (with the
    config's voxel, threshold, clearance and occlusion depth; ``grasp.selection.cloud_collisions``); None
    when the cloud is empty."""
    pose = observation.camera_pose if config.occlusion_depth > 0 else None  # only the hidden space needs it
    return cloud_collisions(checked_widths(top, config, gripper, open_margin), observation.scene_points(),
                            pose, voxel_size=config.collision_voxel_size,
                            thresh=config.collision_thresh, clearance=config.collision_clearance,
                            occlusion_depth=config.occlusion_depth, gripper=gripper)


def observed_contact_fields(measure: ContactMeasure) -> dict:
    """One grasp's observed contacts as the attempt's geometry fields: the smaller and the larger angle of
    its observed sides, degrees (None where neither / only one side was observed), and the table-top
    clusters between its fingers."""
    seen = np.sort(measure.angles[0][np.isfinite(measure.angles[0])])
    return {
        "contact_angle_min_deg": float(seen[0]) if len(seen) else None,
        "contact_angle_max_deg": float(seen[-1]) if len(seen) == 2 else None,
        "clusters_between_fingers": int(measure.clusters[0]),
    }


def observed_contacts(observation: Observation, gripper: GripperSpec) -> ObservedContacts:
    """The observation's cloud, normals and table-top clusters (``grasp.contacts``; the table plane from
    the calibrated camera pose)."""
    return ObservedContacts(observation.scene_points(), gripper=gripper, camera_pose=observation.camera_pose)


def choice_config(predictor: Predictor, config: EpisodeConfig) -> EpisodeConfig:
    """The rules ``predictor``'s grasps are chosen by: ``config``, less the table lift for a predictor that
    fits its grasps to the table itself (``fits_table``: the oracle's exact label poses)."""
    if getattr(predictor, "fits_table", False) and config.table_margin is not None:
        return replace(config, table_margin=None, lift_turn_within_deg=None)
    return config


@dataclass
class _State:
    """Mutable bookkeeping of a running episode."""

    attempts: list[Attempt] = field(default_factory=list)
    removed: list[int] = field(default_factory=list)
    left_table: list[int] = field(default_factory=list)
    failures_in_row: int = 0
    failed: list[np.ndarray] = field(default_factory=list)
    """Failed grasps as graspnetAPI 17-column rows, camera frame (the camera does not move)."""


class Episode:
    """Runs one scene.

    Args:
        world: the loaded scene.
        predictor: the grasp source.
        config: limits.
        seed: the episode's seed (each attempt renders with ``[seed, attempt]``).
        on_attempt: called with ``(attempt index, observation, choice, outcome)`` after each attempt; it
            returns the picture's relative path (or '').
    """

    def __init__(
        self, world: SimWorld, predictor: Predictor, config: EpisodeConfig, seed: int, on_attempt=None
    ) -> None:
        self.world = world
        self.predictor = predictor
        self.config = config
        self.choice_config = choice_config(predictor, config)
        self.seed = seed
        self.on_attempt = on_attempt
        self.state = _State(left_table=list(world.left_table))

    def _attempt(self, target: int | None) -> Attempt:
        index = len(self.state.attempts)
        rng = np.random.default_rng([self.seed, index])
        observation = self.world.observe(rng, target)
        t0 = time.perf_counter()
        grasps = self.predictor.predict(observation, rng)
        failed = GraspSet.from_array(np.array(self.state.failed).reshape(-1, 17))
        exact = self.world.sweep_is_free if getattr(self.predictor, "privileged", False) else None
        sim_gripper = self.world.config.gripper
        # the observed contacts are built once: for the selection rule (when on) and the attempt's record
        contacts = (observed_contacts(observation, sim_gripper.spec) if self.config.uses_observed_contacts
                    else None)
        choice = choose_grasp(grasps, observation, self.choice_config, failed, exact, sim_gripper.spec,
                              sim_gripper.open_margin, contacts=contacts)
        t1 = time.perf_counter()
        geometry: dict = {}
        if choice.grasp is None:
            outcome, gone = GraspOutcome("no_grasp", detail="the predictor returned no grasp"), []
        else:
            rank = int(np.sum(grasps.scores > float(choice.grasp.scores[0]))) if len(grasps) else 0
            geometry = self.world.grasp_geometry(choice.grasp, rank)  # before the grasp moves anything
            if geometry:  # {} when no object is left to measure against
                contacts = contacts or observed_contacts(observation, sim_gripper.spec)
                geometry.update(observed_contact_fields(contacts.measure(choice.grasp)))
            outcome, gone = self.world.execute(choice.grasp, target)
        t2 = time.perf_counter()
        image = self.on_attempt(index, observation, choice, outcome) if self.on_attempt else ""
        attempt = Attempt(
            index=index,
            target=target,
            reason=outcome.reason,
            held_ids=tuple(outcome.held_ids),
            left_table=tuple(gone),
            grasp=None if choice.grasp is None else [float(v) for v in choice.grasp.to_array(np.float64)[0]],
            candidates=choice.candidates,
            collision_free=choice.collision_free,
            detail=outcome.detail,
            predict_s=t1 - t0,
            sim_s=t2 - t1,
            image=image or "",
            geometry=geometry,
        )
        self.state.attempts.append(attempt)
        self.state.removed.extend(outcome.held_ids)
        self.state.left_table.extend(gone)
        self.state.failures_in_row = 0 if attempt.success else self.state.failures_in_row + 1
        if not attempt.success and attempt.grasp is not None:
            self.state.failed.append(np.array(attempt.grasp))
        return attempt

    def run_clutter(self) -> None:
        cfg = self.config
        limit = len(self.world.object_ids) + cfg.extra_attempts
        while (
            self.world.object_ids
            and len(self.state.attempts) < limit
            and self.state.failures_in_row < cfg.max_consecutive_failures
        ):
            if self._attempt(None).reason == "no_grasp" and cfg.stop_on_no_grasp:
                break

    def run_ordered(self, targets: tuple[int, ...]) -> None:
        for target in targets:
            for _ in range(self.config.target_attempts):
                if target not in self.world.object_ids:
                    break
                attempt = self._attempt(target)
                if attempt.success or (attempt.reason == "no_grasp" and self.config.stop_on_no_grasp):
                    break

    def result(
        self, mode: str, targets: tuple[int, ...], object_ids: tuple[int, ...], wall_s: float
    ) -> EpisodeResult:
        s = self.state
        return EpisodeResult(
            scene_id=self.world.spec.scene_id,
            mode=mode,
            predictor=self.predictor.name,
            object_ids=object_ids,
            targets=targets,
            attempts=tuple(s.attempts),
            removed=tuple(s.removed),
            left_table=tuple(s.left_table),
            wall_s=wall_s,
        )


def run_episode(
    world: SimWorld,
    predictor: Predictor,
    config: EpisodeConfig,
    seed: int,
    targets: tuple[int, ...] | None = None,
    on_attempt=None,
) -> EpisodeResult:
    """Clutter removal (``targets`` None) or ordered grasping of ``targets`` on a loaded world."""
    return play(Episode(world, predictor, config, seed, on_attempt), targets)


def play(episode: Episode, targets: tuple[int, ...] | None = None) -> EpisodeResult:
    """Run an :class:`Episode` (or a subclass's) to its end: clutter removal (``targets`` None) or
    ordered grasping of ``targets``."""
    t0 = time.perf_counter()
    objects = episode.world.object_ids
    if targets is None:
        episode.run_clutter()
        return episode.result("clutter", (), objects, time.perf_counter() - t0)
    targets = tuple(t for t in targets if t in objects)
    episode.run_ordered(targets)
    return episode.result("ordered", targets, objects, time.perf_counter() - t0)


def image_path(scene_id: int, index: int) -> Path:
    """An attempt's picture, relative to the output folder."""
    return Path("scenes") / f"scene_{scene_id:04d}" / f"attempt_{index:02d}.png"
