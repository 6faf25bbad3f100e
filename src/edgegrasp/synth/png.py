"""A fast PNG encoder for camera-like (noisy, textured) colour images of ``--appearance random``.

Pillow's PNG encoder picks a filter per row adaptively (five trial filters) and runs zlib's LZ77
matcher, which finds almost nothing to match in a noisy image: on a random-appearance 1280×720 frame
it takes 0.09 s at zlib level 1, four times what a plain frame takes. Here every row uses the ``Sub``
filter (a numpy subtraction; neighbouring pixels are what correlates in such images) and zlib runs
Huffman-only: 0.03 s for a file a few per cent *smaller* than Pillow's level-1 one. The output is an
ordinary 8-bit RGB PNG (any reader opens it), deterministic for a given image.

``plain`` datasets keep Pillow's writer (``edgegrasp.data.images.write_rgb``), so they stay byte-for-byte
as they were.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from edgegrasp.errors import InputError
from edgegrasp.utils.atomic import write_bytes_atomic

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
FILTER_SUB = 1
"""PNG row filter 1: each byte minus the byte one pixel to its left."""
ZLIB_LEVEL = 1
ZLIB_STRATEGY = zlib.Z_HUFFMAN_ONLY
"""No LZ77 matching: a noisy image has few repeats, and entropy coding of the Sub residuals is what
shrinks it."""


def _chunk(kind: bytes, data: bytes) -> bytes:
    crc = zlib.crc32(kind + data) & 0xFFFFFFFF
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def encode_rgb_png(rgb: np.ndarray) -> bytes:
    """(H, W, 3) uint8 RGB → PNG file bytes (8-bit truecolour, Sub filter, Huffman-only zlib)."""
    a = np.asarray(rgb)
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8 or not a.size:
        raise InputError(
            f"encode_rgb_png: expected a non-empty (H, W, 3) uint8 image, got {a.shape} {a.dtype}"
        )
    h, w, _ = a.shape
    rows = a.reshape(h, w * 3)
    filtered = np.empty((h, w * 3 + 1), np.uint8)
    filtered[:, 0] = FILTER_SUB
    filtered[:, 1:4] = rows[:, :3]
    np.subtract(rows[:, 3:], rows[:, :-3], out=filtered[:, 4:])  # uint8: modulo 256, as PNG wants
    packer = zlib.compressobj(ZLIB_LEVEL, zlib.DEFLATED, 15, 8, ZLIB_STRATEGY)
    data = packer.compress(filtered.data) + packer.flush()
    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)  # 8 bits, truecolour, deflate, no interlace
    return PNG_SIGNATURE + _chunk(b"IHDR", header) + _chunk(b"IDAT", data) + _chunk(b"IEND", b"")


def write_rgb_fast(path: str | Path, rgb: np.ndarray) -> Path:
    """Write (H, W, 3) uint8 RGB as a PNG (``encode_rgb_png``), atomically."""
    return write_bytes_atomic(path, encode_rgb_png(rgb))
