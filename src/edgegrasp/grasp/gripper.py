"""Parallel-jaw gripper geometry as data (reference B.2, D.7, E.3d).

A gripper is a YAML file of the six :class:`GripperSpec` fields; the shipped ones live in
``edgegrasp/configs/gripper/<name>.yaml`` (:func:`load_gripper`; each file says where its numbers come
from), GraspNet's is :data:`GRASPNET_GRIPPER`. :func:`resolve_gripper` takes what ``--gripper NAME|FILE``
names.
"""

from __future__ import annotations

import functools
import math
import numbers
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from edgegrasp.errors import ConfigError

SHIPPED_GRIPPERS = ("graspnet", "franka_hand", "robotiq_2f_85", "robotiq_2f_140")
"""Gripper files shipped in ``edgegrasp/configs/gripper``."""
MAX_SPEC_BYTES = 64 * 1024
"""Largest gripper spec file read (six numbers and their comments fit in a few kB)."""
MAX_SPEC_METRES = 1.0
"""Largest value of any field, m: a spec in millimetres (``max_width: 80``) is refused, not obeyed."""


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
            number = isinstance(value, numbers.Real) and not isinstance(value, bool)
            if not (number and math.isfinite(value) and value > 0):
                raise ConfigError(f"GripperSpec.{name} must be a number > 0 m, got {value!r}")
            if value > MAX_SPEC_METRES:
                raise ConfigError(f"GripperSpec.{name} = {value} m is over {MAX_SPEC_METRES:g} m: the spec "
                                 "is in metres (0.08, not 80 mm)")

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "GripperSpec") -> GripperSpec:
        """A spec from its six fields (numbers, metres); ``source`` names it in errors.

        Raises:
            InputError: not a mapping, unknown or missing fields, a value that is not a number > 0 m.
        """
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: expected a mapping of the six GripperSpec fields, got "
                             f"{type(data).__name__}")
        fields = set(cls.__dataclass_fields__)
        unknown, missing = set(data) - fields, fields - set(data)
        if unknown or missing:
            raise ConfigError(f"{source}: unknown field(s) {sorted(map(str, unknown))}, missing "
                             f"{sorted(missing)} (the fields: {sorted(fields)})")
        bad = {k: v for k, v in data.items() if isinstance(v, bool) or not isinstance(v, numbers.Real)}
        if bad:
            raise ConfigError(f"{source}: fields must be numbers in metres, got {bad}")
        return cls(**{k: float(v) for k, v in data.items()})

    @classmethod
    def from_yaml(cls, path: str | Path) -> GripperSpec:
        """A spec from a YAML file of the six fields.

        Raises:
            FileNotFoundError: no such file.
            InputError: not YAML, too large, or not a valid spec (:meth:`from_dict`).
        """
        import yaml

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"gripper spec file not found: {path}")
        if path.stat().st_size > MAX_SPEC_BYTES:
            raise ConfigError(f"{path}: {path.stat().st_size} bytes is too large for a gripper spec "
                             f"(at most {MAX_SPEC_BYTES})")
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (yaml.YAMLError, UnicodeDecodeError) as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ConfigError(f"{path}: not a YAML gripper spec ({first})") from exc
        return cls.from_dict(data or {}, source=str(path))

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


@functools.cache
def load_gripper(name: str) -> GripperSpec:
    """A shipped gripper by name (one of :data:`SHIPPED_GRIPPERS`), read from
    ``edgegrasp/configs/gripper/<name>.yaml``.

    Raises:
        InputError: not a shipped name.
    """
    if name not in SHIPPED_GRIPPERS:
        raise ConfigError(f"unknown gripper {name!r}; shipped grippers: {list(SHIPPED_GRIPPERS)}")
    ref = resources.files("edgegrasp").joinpath("configs", "gripper", f"{name}.yaml")
    with resources.as_file(ref) as path:
        return GripperSpec.from_yaml(path)


def resolve_gripper(gripper: GripperSpec | str | Path) -> GripperSpec:
    """What ``--gripper NAME|FILE`` names: a spec as it is, a shipped name, or a YAML file's path.

    Raises:
        InputError: neither a shipped name nor an existing file, or a file that is not a valid spec.
    """
    if isinstance(gripper, GripperSpec):
        return gripper
    if isinstance(gripper, str) and gripper in SHIPPED_GRIPPERS:
        return load_gripper(gripper)
    path = Path(gripper)
    if not path.is_file():
        raise ConfigError(f"gripper {str(gripper)!r}: neither a shipped gripper {list(SHIPPED_GRIPPERS)} nor "
                         "a spec file (YAML of the six GripperSpec fields)")
    return GripperSpec.from_yaml(path)


def shipped_gripper_name(spec: GripperSpec) -> str | None:
    """The name of the shipped gripper equal to ``spec``, else None."""
    return next((name for name in SHIPPED_GRIPPERS if load_gripper(name) == spec), None)


GRASPNET_GRIPPER = load_gripper("graspnet")
"""The gripper of GraspNet-1Billion's labels and evaluator (``configs/gripper/graspnet.yaml``)."""
