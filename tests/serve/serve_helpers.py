"""Helpers of the server tests: a tiny config-built model saved as a checkpoint, a small hand-made frame
(table at 0.60 m, a box top at 0.54 m, uint16 mm) and its multipart encoding."""

from __future__ import annotations

import io
import json
from dataclasses import dataclass

import numpy as np
from PIL import Image

from edgegrasp.geometry.camera import CameraIntrinsics

SMALL_W, SMALL_H = 160, 120
TABLE_MM, BOX_TOP_MM = 600, 540
BOX_ROWS, BOX_COLS = slice(40, 80), slice(60, 110)
SMALL_K = CameraIntrinsics(fx=150.0, fy=150.0, cx=79.5, cy=59.5, width=SMALL_W, height=SMALL_H)
FLOAT_TOL = 1e-6
"""Absolute tolerance on grasp numbers compared between two paths (float64 JSON is exact; .npy is
float32)."""


@dataclass(frozen=True)
class SmallFrame:
    rgb: np.ndarray
    depth_mm: np.ndarray
    intrinsics: CameraIntrinsics


def small_frame() -> SmallFrame:
    rng = np.random.default_rng(0)
    rgb = np.full((SMALL_H, SMALL_W, 3), 120, np.uint8)
    depth = np.full((SMALL_H, SMALL_W), TABLE_MM, np.uint16)
    depth[BOX_ROWS, BOX_COLS] = BOX_TOP_MM
    rgb[BOX_ROWS, BOX_COLS] = (200, 40, 30)
    rgb = np.clip(rgb.astype(int) + rng.integers(-10, 10, rgb.shape), 0, 255).astype(np.uint8)
    return SmallFrame(rgb, depth, SMALL_K)


def png_bytes(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    if array.dtype == np.uint16:
        img = Image.frombytes("I;16", (array.shape[1], array.shape[0]), array.astype("<u2").tobytes())
    else:
        img = Image.fromarray(array)
    img.save(buf, format="PNG")
    return buf.getvalue()


def npy_bytes(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def intrinsics_json(k: CameraIntrinsics) -> str:
    return json.dumps({"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy})


def frame_files(frame: SmallFrame) -> dict:
    """``files=`` of a TestClient / httpx multipart request for ``frame``."""
    return {"color": ("color.png", png_bytes(frame.rgb), "image/png"),
            "depth": ("depth.png", png_bytes(frame.depth_mm), "image/png")}


def frame_data(frame: SmallFrame, **fields) -> dict:
    return {"intrinsics": intrinsics_json(frame.intrinsics), **{k: str(v) for k, v in fields.items()}}
