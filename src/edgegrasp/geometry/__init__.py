"""Pure geometry: views, rotations, camera projection, voxels."""

from edgegrasp.geometry.camera import (
    CameraIntrinsics,
    depth_to_points,
    points_to_pixels,
)
from edgegrasp.geometry.views import grasp_views, views_to_rotation

__all__ = ["CameraIntrinsics", "depth_to_points", "grasp_views", "points_to_pixels", "views_to_rotation"]
