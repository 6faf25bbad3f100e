"""PNG images of the GraspNet layout (Pillow): RGB uint8, depth uint16 (units of ``factor_depth``),
label (object id + 1, 0 = background), boolean workspace masks. Writers are atomic.
"""

from __future__ import annotations

import io
import struct
import zlib
from pathlib import Path

import numpy as np
from PIL import Image

from edgegrasp.errors import DatasetError, InputError
from edgegrasp.utils.atomic import write_bytes_atomic

UINT16_MAX = np.iinfo(np.uint16).max
"""Largest value a 16-bit PNG holds (65535 mm = 65.5 m of depth)."""
UINT8_MAX = np.iinfo(np.uint8).max
"""Largest label value stored as an 8-bit PNG; larger ones are written as 16-bit."""
_INT_MODES = ("I", "I;16", "I;16B", "I;16L", "I;16N")
"""Pillow modes of single-channel 16/32-bit integer images (16-bit PNGs open as I;16 or I)."""
PILLOW_READ_ERRORS = (
    OSError,
    SyntaxError,
    ValueError,
    EOFError,
    struct.error,
    zlib.error,
    Image.DecompressionBombError,
)
"""What Pillow raises on a corrupt, truncated or oversized file: a broken PNG chunk is a ``SyntaxError``."""


def _open(path: str | Path, what: str) -> Image.Image:
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{what} file not found: {path}")
    try:
        img = Image.open(path)
        img.load()
    except PILLOW_READ_ERRORS as exc:
        raise DatasetError(f"{path}: cannot be read as an image ({exc})") from exc
    return img


def open_image_bytes(data: bytes, name: str, max_pixels: int | None = None) -> Image.Image:
    """An image decoded from memory (an upload), with Pillow's decompression-bomb guard and, when given,
    a stricter ``max_pixels`` checked from the header before any pixel is decoded.

    Raises:
        InputError: not an image, corrupt or truncated, or more pixels than allowed (``name`` is named).
    """
    try:
        img = Image.open(io.BytesIO(data))
        if max_pixels is not None and img.size[0] * img.size[1] > max_pixels:
            raise InputError(f"{name}: a {img.size[0]}x{img.size[1]} image has more than the "
                             f"{max_pixels} pixels this server accepts")
        img.load()
    except PILLOW_READ_ERRORS as exc:
        reason = "not a PNG, JPEG or other image Pillow reads" if "cannot identify" in str(exc) else exc
        raise InputError(f"{name}: cannot be read as an image ({reason})") from exc
    return img


def rgb_from_image(img: Image.Image, name: str | Path) -> np.ndarray:
    """(H, W, 3) uint8 RGB of an opened image (see :func:`read_rgb`)."""
    if img.mode in _INT_MODES or img.mode == "F":
        raise InputError(f"{name}: a {img.mode} (16/32-bit single-channel) image is not 8-bit RGB colour")
    if img.mode != "RGB":
        img = img.convert("RGB")
    return np.asarray(img, dtype=np.uint8).copy()


def depth_from_image(img: Image.Image, name: str | Path) -> np.ndarray:
    """(H, W) uint16 raw depth of an opened 16-bit image (see :func:`read_depth`)."""
    if img.mode not in _INT_MODES:
        raise InputError(
            f"{name}: depth must be a 16-bit single-channel PNG (uint16 millimetres), "
            f"got Pillow mode {img.mode!r}"
        )
    raw = np.asarray(img)
    if raw.dtype != np.uint16:
        if raw.min() < 0 or raw.max() > UINT16_MAX:
            raise InputError(f"{name}: depth values outside the uint16 range [0, {UINT16_MAX}]")
        raw = raw.astype(np.uint16)
    return raw.copy()


def mask_from_image(img: Image.Image) -> np.ndarray:
    """(H, W) bool of an opened mask image (see :func:`read_mask`)."""
    a = np.asarray(img)
    if a.ndim == 3:
        a = a[..., :3].max(axis=-1)
    return a != 0


def image_size(path: str | Path) -> tuple[int, int]:
    """``(width, height)`` of an image file, reading only its header."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"image file not found: {path}")
    try:
        with Image.open(path) as img:
            return img.size
    except PILLOW_READ_ERRORS as exc:
        raise DatasetError(f"{path}: cannot be read as an image ({exc})") from exc


def read_rgb(path: str | Path) -> np.ndarray:
    """(H, W, 3) uint8 RGB. RGBA drops alpha; grey and palette images are expanded to RGB."""
    return rgb_from_image(_open(path, "RGB"), path)


def read_depth(path: str | Path) -> np.ndarray:
    """(H, W) uint16 raw depth from a 16-bit PNG (GraspNet: millimetres).

    8-bit images are rejected: they cannot carry millimetre depth.
    """
    return depth_from_image(_open(path, "depth"), path)


def read_label(path: str | Path) -> np.ndarray:
    """(H, W) int32 segmentation: 0 background, k = object id k − 1."""
    img = _open(path, "label")
    if img.mode not in ("L", "P", *_INT_MODES):
        raise InputError(f"{path}: label must be a single-channel integer PNG, got Pillow mode {img.mode!r}")
    return np.asarray(img).astype(np.int32)


def read_mask(path: str | Path) -> np.ndarray:
    """(H, W) bool mask: nonzero pixels are True (1-bit, 8-bit or 16-bit PNG; RGB uses any channel)."""
    return mask_from_image(_open(path, "mask"))


PNG_COMPRESS_LEVEL = 6
"""zlib level of depth, label and mask PNGs (Pillow's default)."""
RGB_PNG_COMPRESS_LEVEL = 1
"""zlib level of colour PNGs: camera-like (noisy, textured) images barely compress, and level 6 takes
3x as long as level 1 for files < 2 % smaller (measured on synthetic 1280x720 frames: 0.44 vs 0.14 s)."""


def _png_bytes(img: Image.Image, level: int = PNG_COMPRESS_LEVEL) -> bytes:
    buf = io.BytesIO()
    img.save(buf, format="PNG", compress_level=level)
    return buf.getvalue()


def write_rgb(path: str | Path, rgb: np.ndarray) -> Path:
    """Write (H, W, 3) uint8 RGB as an 8-bit RGB PNG, atomically."""
    a = np.asarray(rgb)
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
        raise InputError(f"rgb for {path}: expected (H, W, 3) uint8, got {a.shape} {a.dtype}")
    img = Image.fromarray(np.ascontiguousarray(a), mode="RGB")
    return write_bytes_atomic(path, _png_bytes(img, RGB_PNG_COMPRESS_LEVEL))


def write_depth(path: str | Path, depth: np.ndarray) -> Path:
    """Write (H, W) uint16 raw depth (e.g. millimetres) as a 16-bit greyscale PNG, atomically."""
    a = np.asarray(depth)
    if a.ndim != 2 or a.dtype != np.uint16:
        raise InputError(f"depth for {path}: expected (H, W) uint16 (millimetres), got {a.shape} {a.dtype}")
    img = Image.frombytes("I;16", (a.shape[1], a.shape[0]), np.ascontiguousarray(a, dtype="<u2").tobytes())
    return write_bytes_atomic(path, _png_bytes(img))


def write_label(path: str | Path, label: np.ndarray) -> Path:
    """Write a (H, W) integer label image (0 bg, id + 1), 8-bit when it fits, else 16-bit; atomically."""
    a = np.asarray(label)
    if a.ndim != 2 or not np.issubdtype(a.dtype, np.integer):
        raise InputError(f"label for {path}: expected a (H, W) integer image, got {a.shape} {a.dtype}")
    if a.size and (a.min() < 0 or a.max() > UINT16_MAX):
        raise InputError(f"label for {path}: values must lie in [0, {UINT16_MAX}], got {a.min()}..{a.max()}")
    if not a.size or a.max() <= UINT8_MAX:
        img = Image.fromarray(a.astype(np.uint8), mode="L")
        return write_bytes_atomic(path, _png_bytes(img))
    return write_depth(path, a.astype(np.uint16))


def write_mask(path: str | Path, mask: np.ndarray) -> Path:
    """Write a (H, W) bool mask as a 1-bit PNG (like GraspNet's ``workspace_mask.png``), atomically."""
    a = np.asarray(mask)
    if a.ndim != 2:
        raise InputError(f"mask for {path}: expected (H, W), got {a.shape}")
    return write_bytes_atomic(path, _png_bytes(Image.fromarray(a != 0)))
