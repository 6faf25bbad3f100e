"""Pinhole camera: intrinsics, depth → organised point map (metres, camera frame), points → pixels.

Conventions (graspnetAPI, reference A.2): u is the column, v the row; ``z = d / factor_depth``,
``x = (u − cx) z / fx``, ``y = (v − cy) z / fy``. Camera frame: x right, y down, z forward.
"""

from __future__ import annotations

import json
import logging
import math
import numbers
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from edgegrasp.errors import DatasetError, InputError
from edgegrasp.utils.jsonfile import read_json
from edgegrasp.utils.npy import read_npy

log = logging.getLogger(__name__)

MAX_PLAUSIBLE_DEPTH_M = 20.0
"""A metric depth map with values above this is taken to be in millimetres (RGB-D cameras read < 10 m)."""
MIN_PLAUSIBLE_DEPTH_M = 0.05
"""A depth map whose valid median converts to less than this (5 cm) was given in metres, not in units."""
TYPICAL_MEDIAN_DEPTH_M = (0.2, 3.0)
"""Where a tabletop depth camera's median depth lies: a suggested ``depth_scale`` puts the median here."""
DEPTH_UNITS = {1.0: "metres", 10.0: "decimetres", 100.0: "centimetres", 1000.0: "millimetres",
               4000.0: "quarter millimetres", 10000.0: "tenths of a millimetre", 1e6: "micrometres"}
"""Depth units per metre that cameras and datasets use, most common first in :data:`SCALE_PREFERENCE`."""
SCALE_PREFERENCE = (1000.0, 1.0, 100.0, 10000.0, 4000.0, 1e6, 10.0)
"""The order in which a suggestion tries the units of :data:`DEPTH_UNITS`."""
PLAUSIBLE_FOV_DEG = (20.0, 120.0)
"""Horizontal / vertical field of view of RGB-D cameras (narrow to wide); outside it a warning is logged."""
POSSIBLE_FOV_DEG = (2.0, 160.0)
"""Outside this a pinhole field of view is taken to be a unit or resolution mistake (an error)."""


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

    def field_of_view_deg(self) -> tuple[float, float]:
        """(horizontal, vertical) field of view in degrees: ``2 atan(W / 2 fx)``, ``2 atan(H / 2 fy)``."""
        return (math.degrees(2.0 * math.atan(self.width / (2.0 * self.fx))),
                math.degrees(2.0 * math.atan(self.height / (2.0 * self.fy))))

    def check_field_of_view(self, what: str = "intrinsics", warn: bool = True) -> None:
        """Raise outside :data:`POSSIBLE_FOV_DEG` (a focal length in the wrong unit or for another
        resolution); log a warning (when ``warn``) outside :data:`PLAUSIBLE_FOV_DEG`.

        Raises:
            InputError: the field of view is below 2° or above 160° on an axis.
        """
        fov = self.field_of_view_deg()
        text = (f"{what}: fx = {self.fx:.4g} px, fy = {self.fy:.4g} px give a {fov[0]:.1f}° x {fov[1]:.1f}° "
                f"field of view for a {self.width}x{self.height} image")
        lo, hi = POSSIBLE_FOV_DEG
        if min(fov) < lo or max(fov) > hi:
            raise InputError(f"{text}, which no depth camera has (they see {PLAUSIBLE_FOV_DEG[0]:g}°–"
                             f"{PLAUSIBLE_FOV_DEG[1]:g}°); are the focal lengths in pixels, and for this "
                             "resolution?")
        lo, hi = PLAUSIBLE_FOV_DEG
        if warn and (min(fov) < lo or max(fov) > hi):
            log.warning("%s, outside the %g°–%g° of depth cameras; check the focal lengths", text, lo, hi)

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) float64 K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_matrix(cls, k: np.ndarray, width: int, height: int) -> CameraIntrinsics:
        k = np.asarray(k)
        if k.shape != (3, 3):
            raise InputError(f"intrinsic matrix: expected shape (3, 3), got {k.shape}")
        if not np.issubdtype(k.dtype, np.number) or np.iscomplexobj(k):
            raise InputError(f"intrinsic matrix: expected real numbers, got dtype {k.dtype}")
        with np.errstate(invalid="ignore"):  # a signalling NaN (random bytes) warns; it is refused below
            k = k.astype(np.float64)
        if not np.isfinite(k).all():
            raise InputError(f"intrinsic matrix: NaN or inf entries in {k.tolist()}")
        if abs(k[0, 1]) > 1e-9 or abs(k[1, 0]) > 1e-9 or not np.allclose(k[2], [0, 0, 1]):
            raise InputError(f"intrinsic matrix: expected [[fx,0,cx],[0,fy,cy],[0,0,1]], got {k.tolist()}")
        return cls(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), int(width), int(height))

    @classmethod
    def from_meta_mat(cls, path: str | Path, width: int = 1280, height: int = 720) -> CameraIntrinsics:
        """From a GraspNet ``meta/NNNN.mat`` (key ``intrinsic_matrix``); GraspNet images are 1280×720."""
        from edgegrasp.utils.matfile import load_mat

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"meta file not found: {path}")
        meta = load_mat(path, error=DatasetError)
        if "intrinsic_matrix" not in meta:
            keys = sorted(k for k in meta if k[0] != "_")
            raise InputError(f"{path}: no 'intrinsic_matrix' key (keys: {keys})")
        try:
            return cls.from_matrix(meta["intrinsic_matrix"], width, height)
        except InputError as exc:
            raise InputError(f"{path}: key 'intrinsic_matrix': {exc}") from exc

    @classmethod
    def from_json(cls, path: str | Path) -> CameraIntrinsics:
        """From JSON: ``{"fx","fy","cx","cy","width","height"}`` or ``{"K": 3x3, "width", "height"}``.

        Raises:
            DatasetError: no file at ``path``.
            InputError: not JSON (or not readable), not an object, a field missing or of the wrong type,
                or values that are not intrinsics (the message names the file).
        """
        path = Path(path)
        data = read_json(path, "a JSON object with intrinsics fields")
        expected = "expected fx, fy, cx, cy, width, height (or K, width, height)"
        try:
            size = [json_pixels(data[k], k) for k in ("width", "height")]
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
            k = read_npy(path, DatasetError, "a 3x3 intrinsic matrix")
            try:
                return cls.from_matrix(k, width or 1280, height or 720)
            except InputError as exc:
                raise InputError(f"{path}: {exc}") from exc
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


def json_pixels(value: object, name: str, where: str = "") -> int:
    """A JSON intrinsics field that counts pixels (``width``, ``height``) as an ``int``.

    Raises:
        InputError: not a whole number (``where`` opens the message: ``"intrinsics: "``).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
        raise InputError(f"{where}field {name!r} must be a whole number of pixels, got {value!r}")
    return int(value)


def check_depth_scale(depth_scale: object) -> float:
    """``depth_scale`` as a float, or a named error: a positive, finite real number (not a string).

    Raises:
        InputError: anything else (``"1000"``, ``True``, NaN, 0, -1, ...).
    """
    if isinstance(depth_scale, (bool, np.bool_)) or not isinstance(depth_scale, numbers.Real):
        raise InputError(
            "depth_scale must be a positive number of depth units per metre (1000 for millimetres), got "
            f"{depth_scale!r} (a {type(depth_scale).__name__})"
        )
    if not (np.isfinite(depth_scale) and depth_scale > 0):
        raise InputError(f"depth_scale must be a positive number of depth units per metre, got {depth_scale}")
    return float(depth_scale)


def depth_to_metres(
    depth: np.ndarray, depth_scale: float = 1000.0, name: str = "depth", warn: bool = False
) -> np.ndarray:
    """Raw depth image → float32 metres, with unit and value checks.

    Args:
        depth: (H, W) raw depth: integer units (``depth_scale`` units per metre, e.g. uint16 mm) or float.
        depth_scale: units per metre (GraspNet's ``factor_depth`` = 1000). Pass 1.0 for metric floats.
        name: what to call the array in error messages (e.g. the file name).
        warn: log a warning when the median depth is possible but outside the
            :data:`TYPICAL_MEDIAN_DEPTH_M` of a tabletop camera (a unit mistake such as millimetres given
            as centimetres puts a 45 cm scene at 4.5 m), as a focal length ×10 warns
            (``CameraIntrinsics.check_field_of_view``).
    Returns:
        (H, W) float32 depth in metres; 0 where there is no reading.
    Raises:
        InputError: wrong shape, NaN, negative values, or values that look like the wrong unit.
    """
    d = np.asarray(depth)
    if d.ndim != 2:
        raise InputError(f"{name}: expected a single-channel (H, W) depth image, got shape {d.shape}")
    if not np.issubdtype(d.dtype, np.number) or np.iscomplexobj(d) or d.dtype == bool:
        raise InputError(f"{name}: expected a real numeric depth image, got dtype {d.dtype}")
    floating = np.issubdtype(d.dtype, np.floating)  # integer images cannot hold NaN or inf
    if floating and np.isnan(d).any():
        n_nan = int(np.isnan(d).sum())
        raise InputError(f"{name}: contains NaN depth ({n_nan} pixels); use 0 for 'no reading'")
    if not np.issubdtype(d.dtype, np.unsignedinteger) and (d < 0).any():
        raise InputError(f"{name}: contains negative depth ({int((d < 0).sum())} pixels)")
    if floating and np.isinf(d).any():
        raise InputError(f"{name}: contains infinite depth ({int(np.isinf(d).sum())} pixels); use 0 for "
                         "'no reading'")
    depth_scale = check_depth_scale(depth_scale)
    metres = np.true_divide(d, float(depth_scale), dtype=np.float64)
    # integer images: the median of the raw readings (cheaper than of their float64 copy; numpy's mean
    # of the two middle values accumulates integers in float64); float images: of the float64 metres,
    # which cannot overflow where a float32 or float16 sum of two huge readings would
    integer = np.issubdtype(d.dtype, np.integer)
    valid = d[d > 0] if integer else metres[metres > 0]
    if valid.size:
        median = float(np.median(valid)) / (float(depth_scale) if integer else 1.0)
        if median > MAX_PLAUSIBLE_DEPTH_M or (depth_scale > 1.0 and median < MIN_PLAUSIBLE_DEPTH_M):
            raise InputError(
                f"{name}: median raw value {median * depth_scale:.4g} with depth_scale={depth_scale:g} gives "
                f"a median depth of {_show_metres(median)}, outside {MIN_PLAUSIBLE_DEPTH_M:g}–"
                f"{MAX_PLAUSIBLE_DEPTH_M:g} m; {_unit_hint(median * depth_scale, depth_scale)}"
            )
        lo, hi = TYPICAL_MEDIAN_DEPTH_M
        if warn and not lo <= median <= hi:
            hint = _unit_hint(median * depth_scale, depth_scale)
            if suggest_depth_scale(median * depth_scale) == depth_scale:
                hint = "check the depth_scale"
            log.warning(
                "%s: median depth %s with depth_scale=%g, outside the %g–%g m of a tabletop depth camera; %s",
                name, _show_metres(median), depth_scale, lo, hi, hint,
            )
    return metres.astype(np.float32)


def _show_metres(value: float) -> str:
    return f"{value:.1f} m" if value >= 1.0 else f"{value * 1000:.2f} mm"


def _unit_name(scale: float) -> str:
    return DEPTH_UNITS.get(float(scale), f"units of 1/{scale:g} m")


def suggest_depth_scale(raw_median: float) -> float:
    """The depth units per metre that put a raw median depth in :data:`TYPICAL_MEDIAN_DEPTH_M`: the first
    common unit of :data:`SCALE_PREFERENCE` that does, else the scale that makes the median 1 m."""
    lo, hi = TYPICAL_MEDIAN_DEPTH_M
    for scale in SCALE_PREFERENCE:
        if lo <= raw_median / scale <= hi:
            return scale
    return float(f"{raw_median:.2g}")


def _unit_hint(raw_median: float, depth_scale: float) -> str:
    suggested = suggest_depth_scale(raw_median)
    at = raw_median / suggested
    return (f"the values look like {_unit_name(suggested)} given as {_unit_name(depth_scale)} (use "
            f"depth_scale={suggested:g}, which puts the median at {at:.2f} m)")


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
    h, w = d.shape
    out = np.empty((h, w, 3), dtype=np.float32)  # the same float64 arithmetic per pixel, written in place
    out[..., 0] = (np.arange(w, dtype=np.float64) - intrinsics.cx)[None, :] * d / intrinsics.fx
    out[..., 1] = (np.arange(h, dtype=np.float64) - intrinsics.cy)[:, None] * d / intrinsics.fy
    out[..., 2] = d
    return out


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
