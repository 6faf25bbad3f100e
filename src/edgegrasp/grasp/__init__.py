"""Grasp containers and grasp-level operations (NMS, collision), the grasp grid and the gripper."""

from edgegrasp.grasp.collision import CollisionResult, ModelFreeCollisionDetector
from edgegrasp.grasp.grasp_set import GRASP_ARRAY_LEN, GraspSet
from edgegrasp.grasp.grid import GRASPNET_GRID, GraspGrid, GridMismatchError
from edgegrasp.grasp.gripper import (
    GRASPNET_GRIPPER,
    SHIPPED_GRIPPERS,
    GripperSpec,
    load_gripper,
    resolve_gripper,
)
from edgegrasp.grasp.nms import NMS_ROTATION_THRESH, NMS_TRANSLATION_THRESH, grasp_nms, nms_indices

__all__ = [
    "GRASP_ARRAY_LEN",
    "GRASPNET_GRID",
    "GRASPNET_GRIPPER",
    "NMS_ROTATION_THRESH",
    "NMS_TRANSLATION_THRESH",
    "SHIPPED_GRIPPERS",
    "CollisionResult",
    "GraspGrid",
    "GraspSet",
    "GridMismatchError",
    "GripperSpec",
    "ModelFreeCollisionDetector",
    "grasp_nms",
    "load_gripper",
    "nms_indices",
    "resolve_gripper",
]
