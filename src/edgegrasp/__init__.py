"""edgegrasp: 7-DoF parallel-jaw grasp detection from one RGB-D frame (EdgeGrasp).

Public API (stable names):
    GraspSet, GripperSpec, CameraIntrinsics, grasp_views, views_to_rotation, grasp_nms
"""

from edgegrasp.errors import DatasetError, EdgeGraspError, InputError, SplitError
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.geometry.views import grasp_views, views_to_rotation
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.grasp.nms import grasp_nms

__version__ = "0.1.0"

__all__ = [
    "CameraIntrinsics",
    "DatasetError",
    "EdgeGraspError",
    "GRASPNET_GRIPPER",
    "GraspSet",
    "GripperSpec",
    "InputError",
    "SplitError",
    "grasp_nms",
    "grasp_views",
    "views_to_rotation",
]
