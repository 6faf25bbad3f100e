"""Pictures of grasps: 2D overlays on the RGB image and 3D scene files."""

from edgegrasp.viz.gripper_geometry import gripper_boxes, gripper_skeleton
from edgegrasp.viz.overlay import draw_grasps
from edgegrasp.viz.scene3d import export_scene

__all__ = ["draw_grasps", "export_scene", "gripper_boxes", "gripper_skeleton"]
