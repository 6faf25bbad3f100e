"""Settings of :class:`edgegrasp.predict.predictor.GraspPredictor`, and the workspace box (no torch here,
so the command line can show these defaults without loading the network stack)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from edgegrasp.errors import InputError
from edgegrasp.geometry.camera import CameraIntrinsics, depth_to_points
from edgegrasp.geometry.workspace import workspace_mask_from_box
from edgegrasp.grasp.collision import COLLISION_THRESH, COLLISION_VOXEL_SIZE
from edgegrasp.grasp.grid import PAPER_DEPTH_PREFERENCE as PAPER_DEPTH_PREFERENCE  # its home: the grid's bins
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec, resolve_gripper
from edgegrasp.grasp.nms import NMS_ROTATION_THRESH, NMS_TRANSLATION_THRESH

TARGET_NMS_TRANSLATION_THRESH = 0.015
"""NMS distance between grasp centres of a frame with a target, m: half GraspNet's 3 cm, whose cells leave
a handful of candidates on one object (simulated ordered grasping, docs/simgrasp.md: 72.7 → 78.7 % and,
on a fresh set by a rule written before, 70.0 → 76.3 %)."""
TARGET_NMS_ROTATION_THRESH = float(np.deg2rad(15.0))
"""NMS angle between rotations of a frame with a target, radians (half GraspNet's 30°)."""
DEFAULT_TOP_K = 50
"""Grasps returned per frame by default (GraspNet's AP looks at the best 50 per frame)."""
DEFAULT_DEPTH_SCALE = 1000.0
"""Raw depth units per metre: 1000 = uint16 millimetres (RealSense, GraspNet ``factor_depth``)."""
PRINCIPAL_POINT_TOLERANCE = 0.25
"""Largest distance of the principal point from the image centre, as a fraction of the image's width
(for cx) or height (for cy). Intrinsics of a camera resized or cropped to another resolution put it
far off-centre (e.g. 1280×720 intrinsics on a 640×480 image: cx = 638 vs 320)."""
DEFAULT_SAMPLING_SEED = 0
"""Seed of the random point sampling, so that one frame always gives the same grasps."""
NARROW_CLEARANCE = 0.005
"""A grasp wider than the gripper opens is narrowed to the gripper's ``max_width`` (not dropped) when every
scene point between its fingers lies at least this far inside the narrowed fingers, m (each side)."""
EMPTY_SCENE_HEIGHT = 0.008
"""A workspace pixel whose local median height off the workspace's dominant plane (the table) exceeds this
belongs to an object, m (``geometry.support_plane.off_plane_share_image``: the median over 5 × 5 kept
pixels). 8 mm: a domino lying flat (1 cm) stands out; a bare table with 4× a D435's axial noise does not
(docs/predict.md, "Empty table"). Until 2026-12-25 it was 2 cm on single points, which called a table
holding only flat objects empty (the novel simulated set: 11 of 11 "no grasp" attempts)."""
EMPTY_SCENE_FRACTION = 0.002
"""A frame whose workspace has fewer than this share of its pixels off the plane is an empty table: no
grasps. Calibrated on synthetic frames (docs/predict.md, ``tests/product/test_empty_scene.py``): a bare
table, level or tilted 30°, with axial noise up to 4× a D435's gives ≤ 0.04 %; a 1 cm domino alone on
the demo sample's table 2.7–3.0 %, one object of the demo sample alone 6.0–8.0 %, the cluttered demo
frame 21 %."""


class EmptyWorkspaceError(InputError):
    """The workspace mask / box leaves no pixel with a depth reading: there is nothing to grasp."""


@dataclass(frozen=True)
class WorkspaceBox:
    """An axis-aligned box that the grasped points must lie in (bounds included).

    Attributes:
        box_min: (3,) lower corner, metres, in the box frame.
        box_max: (3,) upper corner, metres, in the box frame.
        camera_to_box: optional (4, 4) transform from the camera frame to the box frame (e.g. to a robot
            base or table frame from a hand-eye calibration); None = the box is in the camera frame.
    """

    box_min: tuple[float, float, float]
    box_max: tuple[float, float, float]
    camera_to_box: np.ndarray | None = None

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.box_min, float), np.asarray(self.box_max, float)
        if lo.shape != (3,) or hi.shape != (3,) or not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise InputError(f"WorkspaceBox: corners must be 3 finite numbers (metres), got {self.box_min}, "
                             f"{self.box_max}")
        if np.any(lo >= hi):
            raise EmptyWorkspaceError(f"WorkspaceBox: box_min {lo.tolist()} must be below box_max "
                                      f"{hi.tolist()} on every axis (the box is empty)")
        if self.camera_to_box is not None:
            t = np.asarray(self.camera_to_box, float)
            if t.shape != (4, 4) or not np.isfinite(t).all():
                raise InputError(f"WorkspaceBox.camera_to_box: expected a finite (4, 4) transform, "
                                 f"got {t.shape}")

    def mask(self, depth_m: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
        """(H, W) bool: pixels with depth whose point (camera frame) falls inside the box."""
        points = depth_to_points(depth_m, intrinsics)
        return workspace_mask_from_box(points, np.asarray(self.box_min), np.asarray(self.box_max),
                                       self.camera_to_box)


MAX_LIFT_MARGIN = 0.05
"""Largest ``PredictorConfig.lift_above_plane``, m (more is a unit mistake: millimetres for metres)."""
DEFAULT_DEPTH_PREFERENCE = 0.5
"""The predictor's default: per seed, the deepest depth scoring at least 0.5 x its best bin.

0.8 was the first default, chosen from the shipped model's score ratios alone (for its top-10 % seeds the
2 cm bin scores a median 0.85 of the best, 3 cm 0.48) and checked by a rule written before the outcomes
(docs/training_log.md, "Decoding deeper grasps"). 0.5 replaced it by the same rule (docs/training_log.md,
"Decoding deeper still?"): on the 40-scene simulated clutter-removal set it lifts 51.7 % against 34.9 %,
GraspNet AP on the synth test splits rose (plain mean 28.29 against 27.72, random 25.08 against 24.05),
and the real frame's top-20 stayed 20 / 20 on objects, none on the plate.
"""


@dataclass(frozen=True)
class PredictorConfig:
    """Everything the predictor does around the network.

    Attributes:
        top_k: grasps kept per frame after NMS (None = all).
        nms: apply GraspNet's grasp NMS.
        nms_translation_thresh: NMS distance between grasp centres, metres (GraspNet: 0.03).
        nms_rotation_thresh: NMS angle between rotations, radians (GraspNet: 30°).
        collision_thresh: drop grasps whose gripper boxes hold more than this fraction of occupied voxels
            of the masked scene cloud (GSNet test time: 0.01); None turns the filter off.
        collision_voxel_size: scene down-sampling voxel of the collision filter, metres (GSNet: 0.01).
        collision_approach_dist: length of the approach box behind the gripper, metres (GSNet: 0.05;
            :meth:`with_gripper` sets it to the gripper's ``approach_dist``).
        drop_empty: also drop grasps with (almost) no scene points between the fingers.
        gripper: the user's gripper (:meth:`with_gripper`): grasps wider than its ``max_width`` are
            narrowed to it where the object allows (``narrow_clearance``) and dropped otherwise, all get
            its finger ``height``, and the collision filter's boxes are its. The model's own width bound
            stays the grasp grid's 0.10 m: a gripper that opens wider gets no wider grasps.
        narrow_clearance: see :data:`NARROW_CLEARANCE`, m; None: grasps wider than the gripper are
            dropped (narrowing needs the collision filter's cloud: with the filter off they are dropped).
        sampling_seed: seed of the model's random point sampling (fixed → repeatable predictions).
        principal_point_tolerance: see :data:`PRINCIPAL_POINT_TOLERANCE`; None skips the check.
        empty_scene_fraction: frames whose workspace has fewer than this share of points more than
            ``empty_scene_height`` from its dominant plane are an empty table and get no grasps (with a
            logged warning, without running the network); None turns the check off.
        empty_scene_height: see :data:`EMPTY_SCENE_HEIGHT`, m.
        depth_preference: 1 = each seed's grasp is its highest-scoring (angle, depth) bin (the paper);
            below 1 = the deepest depth scoring at least this share of that (``models.decode.pick_bins``);
            None = the checkpoint's own recommendation (its ``predictor_defaults``, set by
            ``scripts/ship_checkpoint.py --depth-preference``), else :data:`DEFAULT_DEPTH_PREFERENCE`; a
            :class:`~edgegrasp.predict.predictor.GraspPredictor` holds the resolved number.
        collision_clearance: the collision filter also counts scene points up to this far outside the
            gripper's boxes, m (``ModelFreeCollisionDetector.detect(clearance=)``; 0 = GSNet's boxes).
        lift_above_plane: grasps whose fingers or palm (the collision filter's boxes) would come closer
            than this, m, to the workspace's dominant plane (``geometry.support_plane``: the table, or a
            bin's floor) are given the shallower depth that keeps them this far above it, down to
            ``grasp.table_lift.LIFT_MIN_DEPTH``, before the collision filter (``grasp.table_lift``: flat
            objects, whose grasps the depth bins put into the table); None: off (the decoded depths).
        target_nms_translation_thresh, target_nms_rotation_thresh: the NMS thresholds (m, radians) of a
            frame with a ``target`` mask (:data:`TARGET_NMS_TRANSLATION_THRESH`,
            :data:`TARGET_NMS_ROTATION_THRESH`; None: ``nms_*``): GraspNet's 3 cm / 30° cells, made for
            grasps spread over a scene, leave a handful on one object.
        seeds_on_target: with a frame's ``target`` mask, the network's seeds are sampled on the target's
            points only (the whole workspace still feeds the features and the collision filter), so all
            ``num_seeds`` seeds give grasps of the target; False: seeds over the whole workspace, the
            grasps on the target kept afterwards (fewer: its share of the seeds).
        parallel_numpy: spread the numpy work of a frame over the CPU cores, each in one more thread:
            the colour image is decoded beside the depth image, the network image made beside the
            empty-table check and the point sampling, the collision filter's voxel grid built beside the
            network; and the filter's KD-tree queries use torch's CPU thread count. The grasps are the
            same; False keeps all of it in the calling thread, on one core.
    """

    top_k: int | None = DEFAULT_TOP_K
    nms: bool = True
    nms_translation_thresh: float = NMS_TRANSLATION_THRESH
    nms_rotation_thresh: float = NMS_ROTATION_THRESH
    collision_thresh: float | None = COLLISION_THRESH
    collision_voxel_size: float = COLLISION_VOXEL_SIZE
    collision_approach_dist: float = GRASPNET_GRIPPER.approach_dist
    drop_empty: bool = False
    gripper: GripperSpec = field(default=GRASPNET_GRIPPER)
    narrow_clearance: float | None = NARROW_CLEARANCE
    sampling_seed: int = DEFAULT_SAMPLING_SEED
    principal_point_tolerance: float | None = PRINCIPAL_POINT_TOLERANCE
    empty_scene_fraction: float | None = EMPTY_SCENE_FRACTION
    empty_scene_height: float = EMPTY_SCENE_HEIGHT
    depth_preference: float | None = None
    collision_clearance: float = 0.0
    lift_above_plane: float | None = None
    seeds_on_target: bool = True
    target_nms_translation_thresh: float | None = TARGET_NMS_TRANSLATION_THRESH
    target_nms_rotation_thresh: float | None = TARGET_NMS_ROTATION_THRESH
    parallel_numpy: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.gripper, GripperSpec):
            raise InputError(f"PredictorConfig.gripper must be a GripperSpec (resolve a name or file with "
                             f"with_gripper), got {type(self.gripper).__name__}")
        if self.depth_preference is not None and not (np.isfinite(self.depth_preference)
                                                      and 0 < self.depth_preference <= 1):
            raise InputError(
                f"PredictorConfig.depth_preference must be in (0, 1], got {self.depth_preference}"
            )
        if self.top_k is not None and self.top_k < 0:
            raise InputError(f"PredictorConfig.top_k must be ≥ 0 or None, got {self.top_k}")
        if self.collision_thresh is not None and not (np.isfinite(self.collision_thresh)
                                                      and self.collision_thresh >= 0):
            raise InputError("PredictorConfig.collision_thresh must be ≥ 0 or None (off), got "
                             f"{self.collision_thresh}")
        for name in ("nms_translation_thresh", "nms_rotation_thresh", "collision_voxel_size",
                     "target_nms_translation_thresh", "target_nms_rotation_thresh"):
            value = getattr(self, name)
            if name.startswith("target_") and value is None:
                continue
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"PredictorConfig.{name} must be > 0, got {value}")
        self._check_scene_settings()

    def _check_scene_settings(self) -> None:
        """The checks of the approach box, the principal point and the empty-table settings."""
        if not (np.isfinite(self.collision_approach_dist) and self.collision_approach_dist >= 0):
            raise InputError(f"PredictorConfig.collision_approach_dist must be ≥ 0 m, got "
                             f"{self.collision_approach_dist}")
        if self.principal_point_tolerance is not None and not self.principal_point_tolerance > 0:
            raise InputError("PredictorConfig.principal_point_tolerance must be > 0 or None, got "
                             f"{self.principal_point_tolerance}")
        if self.empty_scene_fraction is not None and not 0 <= self.empty_scene_fraction < 1:
            raise InputError("PredictorConfig.empty_scene_fraction must lie in [0, 1) or be None (off), got "
                             f"{self.empty_scene_fraction}")
        if self.narrow_clearance is not None and not (np.isfinite(self.narrow_clearance)
                                                      and self.narrow_clearance >= 0):
            raise InputError("PredictorConfig.narrow_clearance must be ≥ 0 m or None (drop wide grasps), got "
                             f"{self.narrow_clearance}")
        if not (np.isfinite(self.collision_clearance) and self.collision_clearance >= 0):
            raise InputError("PredictorConfig.collision_clearance must be ≥ 0 m, got "
                             f"{self.collision_clearance}")
        if self.lift_above_plane is not None and not (np.isfinite(self.lift_above_plane)
                                                      and 0 <= self.lift_above_plane <= MAX_LIFT_MARGIN):
            raise InputError(f"PredictorConfig.lift_above_plane must be in [0, {MAX_LIFT_MARGIN}] m or None "
                             f"(off), got {self.lift_above_plane}")
        if not (np.isfinite(self.empty_scene_height) and self.empty_scene_height > 0):
            raise InputError("PredictorConfig.empty_scene_height must be > 0 m, got "
                             f"{self.empty_scene_height}")

    def with_gripper(self, gripper: GripperSpec | str | Path) -> PredictorConfig:
        """These settings for another gripper: a :class:`GripperSpec`, a shipped name (``franka_hand``,
        ``robotiq_2f_85``, ...) or a spec file's path; the collision filter's approach box follows it.

        Raises:
            InputError: neither a shipped name nor a valid spec file.
        """
        spec = resolve_gripper(gripper)
        return replace(self, gripper=spec, collision_approach_dist=spec.approach_dist)


PREDICTOR_DEFAULTS_KEY = "predictor_defaults"
"""Checkpoint entry holding the settings its model is meant to be decoded with (``{"depth_preference":
0.8}``): what ``None`` in those :class:`PredictorConfig` fields means for that checkpoint."""
RECOMMENDABLE_SETTINGS = {"depth_preference": DEFAULT_DEPTH_PREFERENCE}
"""The settings a checkpoint may recommend, each with the value ``None`` means where it recommends none."""


def check_recommended(recommended: object, source: str) -> dict:
    """A checkpoint's ``predictor_defaults`` entry, checked: a mapping of :data:`RECOMMENDABLE_SETTINGS`
    to values :class:`PredictorConfig` accepts ({} for None); ``source`` names it in errors."""
    if recommended is None:
        return {}
    if not isinstance(recommended, dict) or set(recommended) - set(RECOMMENDABLE_SETTINGS):
        raise InputError(f"{source}: {PREDICTOR_DEFAULTS_KEY} must map some of "
                         f"{sorted(RECOMMENDABLE_SETTINGS)} to values, got {recommended!r}")
    try:
        PredictorConfig(**recommended)
    except (InputError, TypeError) as exc:
        raise InputError(f"{source}: {PREDICTOR_DEFAULTS_KEY}: {exc}") from exc
    return dict(recommended)


def resolve_recommended(config: PredictorConfig, recommended: dict) -> PredictorConfig:
    """``config`` with each recommendable setting left at None replaced by ``recommended``'s value, else by
    the package default (:data:`RECOMMENDABLE_SETTINGS`)."""
    changes = {name: recommended.get(name, default) for name, default in RECOMMENDABLE_SETTINGS.items()
               if getattr(config, name) is None}
    return replace(config, **changes) if changes else config


GRASP_NEUTRAL_SETTINGS = ("parallel_numpy",)
"""Settings of :class:`PredictorConfig` that change how a frame is computed, never its grasps."""
TARGET_SETTINGS = ("seeds_on_target", "target_nms_translation_thresh", "target_nms_rotation_thresh")
"""Settings that change only the grasps of a frame with a ``target`` mask: a comparison of runs without
targets (dumps, clutter removal) leaves them out (:func:`without_target_settings`)."""
SETTINGS_ADDED = {"collision_clearance": 0.0, "lift_above_plane": None, "seeds_on_target": False,
                  "target_nms_translation_thresh": None, "target_nms_rotation_thresh": None}
"""Settings added after dumps first recorded theirs, each with the value that gives the grasps of a record
made before it existed (a resume of such a dump compares them so)."""


def grasp_settings(config: PredictorConfig) -> dict:
    """The settings that decide a frame's grasps (``asdict`` less :data:`GRASP_NEUTRAL_SETTINGS`): what a
    dump records and compares on resume."""
    return {k: v for k, v in asdict(config).items() if k not in GRASP_NEUTRAL_SETTINGS}


def without_target_settings(settings: dict) -> dict:
    """``settings`` (a :func:`grasp_settings` record) less :data:`TARGET_SETTINGS`: what decides the grasps
    of frames without a target."""
    return {k: v for k, v in settings.items() if k not in TARGET_SETTINGS}


def for_frame(config: PredictorConfig, has_target: bool) -> PredictorConfig:
    """The post-processing settings of one frame: ``config``, with the target NMS thresholds as the NMS
    thresholds where the frame has a target and they are set."""
    if not has_target:
        return config
    changes = {name: value for name, value in (
        ("nms_translation_thresh", config.target_nms_translation_thresh),
        ("nms_rotation_thresh", config.target_nms_rotation_thresh)) if value is not None}
    return replace(config, **changes) if changes else config
