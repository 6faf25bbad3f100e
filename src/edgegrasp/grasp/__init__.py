"""Grasp containers and grasp-level operations (NMS, collision)."""

from edgegrasp.grasp.collision import CollisionResult, ModelFreeCollisionDetector
from edgegrasp.grasp.grasp_set import GRASP_ARRAY_LEN, GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.grasp.nms import NMS_ROTATION_THRESH, NMS_TRANSLATION_THRESH, grasp_nms, nms_indices

__all__ = [
    "GRASP_ARRAY_LEN",
    "GRASPNET_GRIPPER",
    "NMS_ROTATION_THRESH",
    "NMS_TRANSLATION_THRESH",
    "CollisionResult",
    "GraspSet",
    "GripperSpec",
    "ModelFreeCollisionDetector",
    "grasp_nms",
    "nms_indices",
]
