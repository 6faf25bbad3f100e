"""Grasp containers and grasp-level operations (NMS, collision)."""

from edgegrasp.grasp.grasp_set import GRASP_ARRAY_LEN, GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec

__all__ = ["GRASP_ARRAY_LEN", "GRASPNET_GRIPPER", "GraspSet", "GripperSpec"]
