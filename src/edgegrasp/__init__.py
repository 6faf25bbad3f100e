"""edgegrasp: 7-DoF parallel-jaw grasp detection from one RGB-D frame (EdgeGrasp).

Public API (stable names):
    GraspSet, GripperSpec, CameraIntrinsics, grasp_views, views_to_rotation, grasp_nms,
    GraspPredictor, PredictorConfig, WorkspaceBox (imported on first use; the predictor pulls in torch)
"""

from edgegrasp._version import __version__
from edgegrasp.errors import DatasetError, EdgeGraspError, InputError, SplitError
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.geometry.views import grasp_views, views_to_rotation
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.grasp.nms import grasp_nms

_LAZY = {"GraspPredictor": "edgegrasp.predict.predictor", "PredictorConfig": "edgegrasp.predict.config",
         "WorkspaceBox": "edgegrasp.predict.config"}
"""Public names loaded on first access (the predictor imports torch), so ``import edgegrasp`` stays light."""


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'edgegrasp' has no attribute {name!r}")


__all__ = [
    "__version__",
    "CameraIntrinsics",
    "DatasetError",
    "EdgeGraspError",
    "GRASPNET_GRIPPER",
    "GraspPredictor",
    "GraspSet",
    "GripperSpec",
    "InputError",
    "PredictorConfig",
    "SplitError",
    "WorkspaceBox",
    "grasp_nms",
    "grasp_views",
    "views_to_rotation",
]
