"""Parallel-jaw gripper geometry as data (reference B.2, D.7, E.3d).

A gripper is a YAML file of the six :class:`GripperSpec` fields; the shipped ones live in
``edgegrasp/configs/gripper/<name>.yaml`` (:func:`load_gripper`), GraspNet's is :data:`GRASPNET_GRIPPER`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from edgegrasp.errors import ConfigError
from edgegrasp.utils.config import check_bounds

SHIPPED_GRIPPERS = ("graspnet",)
"""Gripper files shipped in ``edgegrasp/configs/gripper``."""


@dataclass(frozen=True)
class GripperSpec:
    """Box model of a parallel-jaw gripper, in metres, in the gripper frame (x approach, y closing, z height).

    With a grasp of width ``w`` and depth ``d`` centred at the origin:
      * fingers: ``x ∈ (-base_depth, d)`` (evaluator) / ``(d - finger_length, d)`` (collision detector),
        ``|y| ∈ (w/2, w/2 + finger_width)``, ``|z| < height/2``;
      * palm (bottom): ``x ∈ (-base_depth - finger_width, -base_depth)``;
      * approach box: ``approach_dist`` behind the palm, swept by the arm.

    Attributes:
        max_width: largest opening, m (GraspNet: 0.10).
        finger_width: finger thickness along y, m (0.01).
        finger_length: finger length along x used by the model-free collision detector, m (0.06).
        height: finger extent along z, m (0.02; graspnetAPI's ``GRASP_HEIGHT``).
        base_depth: distance from the grasp centre back to the palm, m (graspnetAPI's ``depth_base`` 0.02).
        approach_dist: length of the approach box behind the palm, m (collision detector's 0.05).
    """

    max_width: float
    finger_width: float
    finger_length: float
    height: float
    base_depth: float
    approach_dist: float

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            check_bounds(f"GripperSpec.{name} (metres)", value, gt=0)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GripperSpec:
        fields = set(cls.__dataclass_fields__)
        unknown, missing = set(data) - fields, fields - set(data)
        if unknown or missing:
            raise ConfigError(f"GripperSpec: unknown field(s) {sorted(unknown)}, missing {sorted(missing)}")
        return cls(**{k: float(v) for k, v in data.items()})

    @classmethod
    def from_yaml(cls, path: str | Path) -> GripperSpec:
        import yaml

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"gripper spec file not found: {path}")
        return cls.from_dict(yaml.safe_load(path.read_text()) or {})

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def load_gripper(name: str) -> GripperSpec:
    """A shipped gripper by name (``graspnet``), read from ``edgegrasp/configs/gripper/<name>.yaml``."""
    if name not in SHIPPED_GRIPPERS:
        raise ValueError(f"unknown gripper {name!r}; shipped grippers: {list(SHIPPED_GRIPPERS)}")
    ref = resources.files("edgegrasp").joinpath("configs", "gripper", f"{name}.yaml")
    with resources.as_file(ref) as path:
        return GripperSpec.from_yaml(path)


GRASPNET_GRIPPER = load_gripper("graspnet")
"""The gripper of GraspNet-1Billion's labels and evaluator (``configs/gripper/graspnet.yaml``)."""
