"""Pinhole camera: intrinsics, depth → organised point map (metres, camera frame), points → pixels.

Conventions (graspnetAPI, reference A.2): u is the column, v the row; ``z = d / factor_depth``,
``x = (u − cx) z / fx``, ``y = (v − cy) z / fy``. Camera frame: x right, y down, z forward.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from edgegrasp.errors import InputError

MAX_PLAUSIBLE_DEPTH_M = 20.0
"""A metric depth map with values above this is taken to be in millimetres (RGB-D cameras read < 10 m)."""
MIN_PLAUSIBLE_DEPTH_M = 0.05
"""A depth map whose valid median converts to less than this (5 cm) was given in metres, not in units."""


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics for an image of ``width × height`` pixels (focal lengths and centre in pixels)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for name in ("fx", "fy"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise InputError(f"CameraIntrinsics.{name} must be a positive focal length (pixels), got {v}")
        for name in ("cx", "cy"):
            if not np.isfinite(getattr(self, name)):
                raise InputError(f"CameraIntrinsics.{name} must be finite")
        if self.width <= 0 or self.height <= 0:
            raise InputError(f"CameraIntrinsics: image size must be positive, got {self.width}x{self.height}")

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) float64 K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_matrix(cls, k: np.ndarray, width: int, height: int) -> CameraIntrinsics:
        k = np.asarray(k, dtype=np.float64)
        if k.shape != (3, 3):
            raise InputError(f"intrinsic matrix: expected shape (3, 3), got {k.shape}")
        if abs(k[0, 1]) > 1e-9 or abs(k[1, 0]) > 1e-9 or not np.allclose(k[2], [0, 0, 1]):
            raise InputError(f"intrinsic matrix: expected [[fx,0,cx],[0,fy,cy],[0,0,1]], got {k.tolist()}")
        return cls(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), int(width), int(height))

    @classmethod
    def from_meta_mat(cls, path: str | Path, width: int = 1280, height: int = 720) -> CameraIntrinsics:
        """From a GraspNet ``meta/NNNN.mat`` (key ``intrinsic_matrix``); GraspNet images are 1280×720."""
        from scipy.io import loadmat

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"meta file not found: {path}")
        meta = loadmat(str(path))
        if "intrinsic_matrix" not in meta:
            keys = sorted(k for k in meta if k[0] != "_")
            raise InputError(f"{path}: no 'intrinsic_matrix' key (keys: {keys})")
        return cls.from_matrix(meta["intrinsic_matrix"], width, height)

    @classmethod
    def from_json(cls, path: str | Path) -> CameraIntrinsics:
        """From JSON: ``{"fx","fy","cx","cy","width","height"}`` or ``{"K": 3x3, "width", "height"}``."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"intrinsics file not found: {path}")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: not valid JSON ({exc})") from exc
        if not isinstance(data, dict):
            kind = type(data).__name__
            raise InputError(f"{path}: expected a JSON object with intrinsics fields, got a {kind}")
        expected = "expected fx, fy, cx, cy, width, height (or K, width, height)"
        try:
            size = [_json_int(data[k], k) for k in ("width", "height")]
            if "K" in data:
                return cls.from_matrix(np.asarray(data["K"], dtype=np.float64), *size)
            return cls(*(_json_float(data[k], k) for k in ("fx", "fy", "cx", "cy")), *size)
        except KeyError as exc:
            raise InputError(f"{path}: missing field {exc}; {expected}") from exc
        except (InputError, ValueError, TypeError) as exc:
            raise InputError(f"{path}: {exc}") from exc

    @classmethod
    def load(cls, path: str | Path, width: int | None = None, height: int | None = None) -> CameraIntrinsics:
        """From ``.json``, GraspNet ``.mat`` or a 3×3 ``.npy`` (``camK.npy``).

        For ``.mat`` and ``.npy`` the image size is not in the file: pass ``width``/``height``
        (default: GraspNet's 1280×720).
        """
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".json":
            return cls.from_json(path)
        if suffix == ".mat":
            return cls.from_meta_mat(path, width or 1280, height or 720)
        if suffix == ".npy":
            if not path.is_file():
                raise FileNotFoundError(f"intrinsics file not found: {path}")
            return cls.from_matrix(np.load(path), width or 1280, height or 720)
        raise InputError(f"{path}: unknown intrinsics format {suffix!r} (use .json, .mat or .npy)")

    def to_json(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=2))

    def scaled(self, width: int, height: int) -> CameraIntrinsics:
        """Intrinsics of the same camera after resizing the image to ``width × height``.

        Uses the pixel-centre convention: a pixel centre at ``u`` maps to ``(u + 0.5) s − 0.5``.
        """
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(
            self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5, width, height
        )

    def check_image(self, shape: tuple[int, ...], what: str = "image") -> None:
        """Raise if an image of ``shape`` (H, W, ...) does not match these intrinsics' size."""
        if tuple(shape[:2]) != (self.height, self.width):
            raise InputError(
                f"{what} is {shape[1]}x{shape[0]} (W x H) but the intrinsics are for "
                f"{self.width}x{self.height}"
            )


def _json_float(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"field {name!r} must be a number, got {value!r}")
    return float(value)


def _json_int(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
        raise InputError(f"field {name!r} must be a whole number of pixels, got {value!r}")
    return int(value)


def depth_to_metres(depth: np.ndarray, depth_scale: float = 1000.0, name: str = "depth") -> np.ndarray:
    """Raw depth image → float32 metres, with unit and value checks.

    Args:
        depth: (H, W) raw depth: integer units (``depth_scale`` units per metre, e.g. uint16 mm) or float.
        depth_scale: units per metre (GraspNet's ``factor_depth`` = 1000). Pass 1.0 for metric floats.
        name: what to call the array in error messages (e.g. the file name).
    Returns:
        (H, W) float32 depth in metres; 0 where there is no reading.
    Raises:
        InputError: wrong shape, NaN, negative values, or values that look like the wrong unit.
    """
    d = np.asarray(depth)
    if d.ndim != 2:
        raise InputError(f"{name}: expected a single-channel (H, W) depth image, got shape {d.shape}")
    if not np.issubdtype(d.dtype, np.number):
        raise InputError(f"{name}: expected a numeric depth image, got dtype {d.dtype}")
    if np.issubdtype(d.dtype, np.floating) and np.isnan(d).any():
        n_nan = int(np.isnan(d).sum())
        raise InputError(f"{name}: contains NaN depth ({n_nan} pixels); use 0 for 'no reading'")
    if (d < 0).any():
        raise InputError(f"{name}: contains negative depth ({int((d < 0).sum())} pixels)")
    if np.isinf(d).any():
        raise InputError(f"{name}: contains infinite depth")
    metres = d.astype(np.float64) / float(depth_scale)
    valid = metres[metres > 0]
    if valid.size:
        median = float(np.median(valid))
        if median > MAX_PLAUSIBLE_DEPTH_M:
            raise InputError(
                f"{name}: median depth {median:.1f} m after dividing by depth_scale={depth_scale}; "
                f"the values look like millimetres given as metres (use depth_scale=1000)"
            )
        if depth_scale > 1.0 and median < MIN_PLAUSIBLE_DEPTH_M:
            raise InputError(
                f"{name}: median raw value {median * depth_scale:.3f} with depth_scale={depth_scale} gives "
                f"{median * 1000:.2f} mm; the values look like metres given as millimetres "
                f"(use depth_scale=1)"
            )
    return metres.astype(np.float32)


def depth_to_points(depth_m: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Organised point map from metric depth.

    Args:
        depth_m: (H, W) float depth, metres, 0 = invalid.
        intrinsics: camera of that image (size must match).
    Returns:
        (H, W, 3) float32 points in the camera frame, metres; invalid pixels give (0, 0, 0).
    """
    d = np.asarray(depth_m, dtype=np.float64)
    intrinsics.check_image(d.shape, "depth")
    v, u = np.indices(d.shape, dtype=np.float64)
    x = (u - intrinsics.cx) * d / intrinsics.fx
    y = (v - intrinsics.cy) * d / intrinsics.fy
    return np.stack([x, y, d], axis=-1).astype(np.float32)


def points_to_pixels(points: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Project camera-frame points to pixel coordinates.

    Args:
        points: (N, 3) metres, camera frame, z > 0.
    Returns:
        (N, 2) float64 ``(u, v)`` = (column, row), sub-pixel. Points with z ≤ 0 give NaN.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"points_to_pixels: expected (N, 3) points, got {p.shape}")
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(z > 0, intrinsics.fx * p[:, 0] / z + intrinsics.cx, np.nan)
        v = np.where(z > 0, intrinsics.fy * p[:, 1] / z + intrinsics.cy, np.nan)
    return np.stack([u, v], axis=1)
