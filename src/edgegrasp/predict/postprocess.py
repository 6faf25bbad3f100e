"""Decoded grasps → the predictor's output, for one frame: fitted to the user's gripper, collision
filter against the masked scene cloud (``ModelFreeCollisionDetector``, GSNet's test-time setting: voxel
1 cm, threshold 0.01), grasp NMS (3 cm, 30°), top-k, sorted by score. Camera frame, metres throughout.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

from edgegrasp.data.frame import RGBDFrame
from edgegrasp.grasp.collision import ModelFreeCollisionDetector
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GripperSpec
from edgegrasp.grasp.nms import grasp_nms
from edgegrasp.predict.config import PredictorConfig

log = logging.getLogger(__name__)


def collision_detector(scene_points: np.ndarray, cfg: PredictorConfig) -> ModelFreeCollisionDetector | None:
    """The collision filter of :func:`postprocess_grasps` for one scene cloud (None where it is off or the
    cloud is empty); it needs no grasps, so the predictor builds it while the network runs.

    Args:
        scene_points: (M, 3) the masked scene cloud, metres, camera frame.
    """
    if cfg.collision_thresh is None or len(scene_points) == 0:
        return None
    return ModelFreeCollisionDetector(scene_points, cfg.collision_voxel_size, cfg.gripper)


GRIPPER_WIDTH_TOL = 1e-9
"""Grasps up to this much wider than the gripper's opening, m, still fit (float rounding)."""


def fit_to_gripper(grasps: GraspSet, gripper: GripperSpec,
                   detector: ModelFreeCollisionDetector | None = None, clearance: float | None = None,
                   workers: int = 1) -> GraspSet:
    """The grasps the gripper can make, all given its finger ``height`` (graspnetAPI's height column, and
    the height of the collision filter's boxes). A grasp wider than its ``max_width`` is narrowed to
    ``max_width`` where ``detector``'s cloud allows it — every point between the grasp's fingers at least
    ``clearance`` inside the narrowed ones (:meth:`ModelFreeCollisionDetector.between_fingers_extent`), so
    the narrower fingers close on the same object — and dropped otherwise (always, without a detector or
    a clearance).

    Args:
        grasps: N grasps, metres (widths (N,) as decoded: at most the grasp grid's 0.10 m).
        gripper: the user's gripper.
        detector: the scene's collision detector (its cloud), or None.
        clearance: metres each side (``PredictorConfig.narrow_clearance``), or None: drop.
    Returns:
        GraspSet of the M ≤ N grasps that fit, in their order.
    """
    wide = grasps.widths > gripper.max_width + GRIPPER_WIDTH_TOL
    if wide.any():
        widths = grasps.widths.copy()
        narrowable = np.zeros(len(grasps), bool)
        if detector is not None and clearance is not None:
            extent = detector.between_fingers_extent(grasps[wide], workers)
            narrowable[wide] = extent + clearance <= gripper.max_width / 2
            widths[narrowable] = gripper.max_width
        keep = ~wide | narrowable
        log.debug("gripper: %d of %d grasps wider than its %.3f m opening: %d narrowed, %d dropped",
                  int(wide.sum()), len(grasps), gripper.max_width, int(narrowable.sum()),
                  int((~keep).sum()))
        grasps = replace(grasps, widths=widths)[keep]
    if len(grasps) and not np.all(grasps.heights == gripper.height):
        grasps = replace(grasps, heights=np.full(len(grasps), gripper.height))
    return grasps


def postprocess_grasps(grasps: GraspSet, scene: np.ndarray | ModelFreeCollisionDetector | None,
                       cfg: PredictorConfig, workers: int = 1) -> GraspSet:
    """Decoded grasps → the predictor's output: collision filter, NMS, top-k, sorted by score.

    The grasps are first fitted to ``cfg.gripper`` (:func:`fit_to_gripper`: narrowed where the cloud
    allows, else dropped); the collision filter's boxes are that gripper's, grown by
    ``cfg.collision_clearance``.

    Args:
        grasps: decoded grasps, camera frame, metres.
        scene: (M, 3) the masked scene cloud, metres, camera frame, or its :func:`collision_detector`
            (None: no collision filter).
        cfg: predictor settings.
        workers: threads of the collision filter's KD-tree queries (the predictor: torch's CPU threads).
    Returns:
        GraspSet sorted by descending score.
    """
    detector = collision_detector(scene, cfg) if isinstance(scene, np.ndarray) else scene
    grasps = fit_to_gripper(grasps, cfg.gripper, detector, cfg.narrow_clearance, workers)
    if len(grasps) and cfg.collision_thresh is not None and detector is not None:
        result = detector.detect(grasps, cfg.collision_approach_dist, cfg.collision_thresh, workers=workers,
                                 clearance=cfg.collision_clearance)
        keep = result.valid if cfg.drop_empty else ~result.collision
        log.debug("collision filter: %d of %d grasps kept", int(keep.sum()), len(grasps))
        grasps = grasps[keep]
    if cfg.nms:
        grasps = grasp_nms(grasps, cfg.nms_translation_thresh, cfg.nms_rotation_thresh)
    grasps = grasps.sort_by_score()
    return grasps if cfg.top_k is None else grasps[: cfg.top_k]


def frame_collision_detector(frame: RGBDFrame, cfg: PredictorConfig) -> ModelFreeCollisionDetector | None:
    """:func:`collision_detector` of a frame's masked cloud."""
    return collision_detector(frame.point_cloud(), cfg)


__all__ = [
    "GRIPPER_WIDTH_TOL",
    "collision_detector",
    "fit_to_gripper",
    "frame_collision_detector",
    "postprocess_grasps",
]
