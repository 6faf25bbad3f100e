"""The GraspNet-1Billion AP protocol as data (reference E; graspnetAPI ``eval_scene`` / ``eval_grasp``).

Every threshold of the metric is a field of :class:`EvalProtocol`, whose defaults are graspnetAPI's
values, so that a variant (another gripper, a stricter top-k) is a config, not an edit. The thresholds
shared with the rest of the project are defined once where they belong and read from there: the width
clip is the gripper's opening (``gripper.max_width``, GraspNet's 0.10 m, the grasp grid's max width), the
NMS thresholds come from :mod:`edgegrasp.grasp.nms`, the gripper from ``configs/gripper/graspnet.yaml``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from edgegrasp.errors import ConfigError
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.grasp.nms import NMS_ROTATION_THRESH, NMS_TRANSLATION_THRESH
from edgegrasp.utils.config import check_bounds

FRICTION_COEFFICIENTS = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2)
"""Friction coefficients μ of the force-closure test, ascending (graspnetAPI ``list_coe_of_friction``)."""
TOP_K = 50
"""Grasps evaluated per frame; precision@k runs over k = 1..TOP_K."""
TOP_K_PER_OBJECT = 10
"""Best-scored grasps kept per object before the frame-level top-k."""
MODEL_VOXEL_SIZE = 0.008
"""Voxel size (metres) at which the model-ply vertices are down-sampled for assignment and collision."""
EMPTY_POINTS_THRESH = 10
"""A grasp with fewer than this many scene points between the fingers is empty (counts as a failure)."""
SCENE_CROP_MARGIN = 0.05
"""Scene points are cropped to the assigned object's posed bounding box ± this margin (metres)."""
AP04_COLUMN = FRICTION_COEFFICIENTS.index(0.4)
"""Column of the (k, μ) precision array that AP0.4 averages (graspnetAPI: ``res[..., 1]``)."""
AP08_COLUMN = FRICTION_COEFFICIENTS.index(0.8)
"""Column that AP0.8 averages (``res[..., 3]``)."""


@dataclass(frozen=True)
class EvalProtocol:
    """Parameters of the per-frame metric; the defaults are GraspNet-1Billion's.

    Attributes:
        friction_coefficients: ascending μ values of the force-closure test.
        top_k: grasps evaluated per frame (precision@k for k = 1..top_k).
        top_k_per_object: grasps kept per object before the frame-level cut.
        nms_translation_thresh: NMS translation threshold, metres (a grasp closer than this to a better
            one ...).
        nms_rotation_thresh: NMS rotation threshold, radians (... and rotated less than this from it is
            suppressed).
        model_voxel_size: voxel size of the model points, metres.
        empty_points_thresh: fewer scene points than this between the fingers = empty grasp.
        scene_crop_margin: crop margin around the assigned object's box, metres.
        gripper: the evaluator's gripper boxes (``height``, ``base_depth``, ``finger_width`` are used);
            widths are clipped to its ``max_width`` (:attr:`max_width`).
    """

    friction_coefficients: tuple[float, ...] = FRICTION_COEFFICIENTS
    top_k: int = TOP_K
    top_k_per_object: int = TOP_K_PER_OBJECT
    nms_translation_thresh: float = NMS_TRANSLATION_THRESH
    nms_rotation_thresh: float = NMS_ROTATION_THRESH
    model_voxel_size: float = MODEL_VOXEL_SIZE
    empty_points_thresh: int = EMPTY_POINTS_THRESH
    scene_crop_margin: float = SCENE_CROP_MARGIN
    gripper: GripperSpec = field(default=GRASPNET_GRIPPER)

    def __post_init__(self) -> None:
        mus = tuple(float(m) for m in self.friction_coefficients)
        if not mus or any(b <= a for a, b in zip(mus, mus[1:])) or mus[0] <= 0:
            raise ConfigError(f"EvalProtocol.friction_coefficients must be positive and ascending, got {mus}")
        object.__setattr__(self, "friction_coefficients", mus)
        for name in ("top_k", "top_k_per_object", "empty_points_thresh"):
            check_bounds(f"EvalProtocol.{name}", getattr(self, name), ge=1)

    @property
    def max_width(self) -> float:
        """The width clip, metres: what the gripper opens (graspnetAPI clips to its gripper's 0.10 m)."""
        return self.gripper.max_width

    def to_dict(self) -> dict:
        """The fields, and ``max_width`` as the reports have always stated it."""
        out = asdict(self)
        out["max_width"] = self.max_width
        out["gripper"] = self.gripper.to_dict()
        return out


GRASPNET_PROTOCOL = EvalProtocol()
"""graspnetAPI's protocol (reference E)."""
