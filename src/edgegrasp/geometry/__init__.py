"""Pure geometry: views, rotations, camera projection, workspace masks, voxels."""

from edgegrasp.geometry.camera import (
    CameraIntrinsics,
    depth_to_metres,
    depth_to_points,
    points_to_pixels,
)
from edgegrasp.geometry.downsample import voxel_downsample
from edgegrasp.geometry.neighbours import radius_pairs, radius_pairs_unordered
from edgegrasp.geometry.rotations import (
    apply_transform,
    compose_transforms,
    invert_transform,
    make_transform,
    matrix_to_quaternion,
    quaternion_to_matrix,
    random_rotations,
    random_transforms,
    rotation_angle,
)
from edgegrasp.geometry.views import grasp_views, views_to_rotation
from edgegrasp.geometry.workspace import (
    WORKSPACE_OUTLIER,
    masked_point_cloud,
    valid_depth_mask,
    workspace_mask_from_box,
    workspace_mask_from_segmentation,
)

__all__ = [
    "WORKSPACE_OUTLIER",
    "CameraIntrinsics",
    "apply_transform",
    "compose_transforms",
    "depth_to_metres",
    "depth_to_points",
    "grasp_views",
    "invert_transform",
    "make_transform",
    "masked_point_cloud",
    "matrix_to_quaternion",
    "points_to_pixels",
    "quaternion_to_matrix",
    "radius_pairs",
    "radius_pairs_unordered",
    "random_rotations",
    "random_transforms",
    "rotation_angle",
    "valid_depth_mask",
    "views_to_rotation",
    "voxel_downsample",
    "workspace_mask_from_box",
    "workspace_mask_from_segmentation",
]
