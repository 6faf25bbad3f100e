"""One self-contained HTML page of a frame's grasps: the coloured scene cloud and the grasps as grippers,
coloured by score, a slider for how many, a click for a grasp's 17 numbers.

The page needs no network and no server: three.js (the pinned npm release below, shipped in
``edgegrasp/assets/three/`` with its MIT licence, ``scripts/vendor_three.py``), the viewer's script and
the data (points as base64 float32 / uint8, grasps as graspnetAPI's 17 columns, gripper edges as float32)
are all inside the one file. Everything is in the camera frame (x right, y down, z forward), metres; the
page opens looking along the camera's z with its y down, as the colour image was taken.
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
import re
from importlib import resources
from pathlib import Path

import numpy as np

from edgegrasp.errors import InputError
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.grasp.grasp_set import GRASP_ARRAY_LEN, GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.utils.atomic import write_text_atomic
from edgegrasp.viz.gripper_geometry import gripper_boxes
from edgegrasp.viz.overlay import score_colors

THREE_VERSION = "0.159.0"
"""The pinned npm release of three.js: the last with a single-file browser build (``build/three.min.js``);
later ones are ES modules split over files, which one offline page would have to rewrite."""
THREE_INTEGRITY = ("sha512-eCmhlLGbBgucuo4VEA9IO3Qpc7dh8Bd4VKzr7WfW4+8hMcIfoAVi1ev0pJYN9PTTsCslbcKgBwr2"
                   "wNZ1EvLInA==")
"""The npm registry's integrity of ``three-0.159.0.tgz`` (checked by ``scripts/vendor_three.py``)."""
THREE_MIN_JS_SHA256 = "7b1c5d75b28d9de15042e2b374f83566d8c7146697af8fdeb4558b0fb528a585"
"""SHA-256 of the shipped ``build/three.min.js`` of that tarball; the page is refused if it differs."""
VIEWER_MAX_POINTS = 60_000
"""Scene points put in the page (a random subset, seeded, where there are more): ~1 MB of data."""
GRASP_COLUMNS = ("score", "width", "height", "depth", "r00", "r01", "r02", "r10", "r11", "r12", "r20", "r21",
                 "r22", "tx", "ty", "tz", "object_id")
"""graspnetAPI's 17 columns, as the page labels them."""
DEFAULT_FOV_DEG = 60.0
"""The page's vertical field of view without the camera's intrinsics, degrees."""
DEFAULT_SHOWN = 20
"""Grasps shown when the page opens (the slider goes from 1 to all)."""
_BOX_EDGES = np.array([(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6),
                       (3, 7)])
"""The 12 edges of a box whose 8 corners are in the unit cube's lexicographic (x, y, z) order."""


def _asset(*parts: str) -> str:
    return resources.files("edgegrasp").joinpath("assets", *parts).read_text(encoding="utf-8")


def three_js() -> str:
    """The vendored three.js (``three.min.js`` of three@:data:`THREE_VERSION`), checked against its hash.

    Raises:
        InputError: the shipped file is not the pinned one (a damaged install).
    """
    source = _asset("three", "three.min.js")
    digest = hashlib.sha256(source.encode("utf-8")).hexdigest()
    if digest != THREE_MIN_JS_SHA256:
        raise InputError(f"edgegrasp/assets/three/three.min.js is not three@{THREE_VERSION}'s (sha256 "
                         f"{digest[:12]}…, expected {THREE_MIN_JS_SHA256[:12]}…): reinstall edgegrasp")
    return source


def gripper_edges(grasps: GraspSet, gripper: GripperSpec = GRASPNET_GRIPPER) -> np.ndarray:
    """The drawn gripper of each grasp as line segments (its four boxes' edges).

    Returns:
        (N, 48, 2, 3) float64 segment end points, the grasps' frame and units.
    """
    corners = gripper_boxes(grasps, gripper)  # (N, 4, 8, 3)
    edges = corners[:, :, _BOX_EDGES, :]  # (N, 4, 12, 2, 3)
    return edges.reshape(len(grasps), 4 * len(_BOX_EDGES), 2, 3)


def _b64(array: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(array, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()
                            ).decode("ascii")


def viewer_data(points: np.ndarray, colors: np.ndarray | None, grasps: GraspSet,
                gripper: GripperSpec = GRASPNET_GRIPPER, title: str = "edgegrasp",
                intrinsics: CameraIntrinsics | None = None, max_points: int = VIEWER_MAX_POINTS,
                seed: int = 0) -> dict:
    """The page's data (JSON-ready).

    Args:
        points: (M, 3) scene points, metres, camera frame.
        colors: (M, 3) uint8 colours, or None (grey).
        grasps: N grasps, same frame; shown in descending score order.
        gripper: the gripper drawn.
        title: the page's title.
        intrinsics: the camera's, for the page's field of view (None: 60° vertical).
        max_points: at most this many points go in (a seeded random subset).
        seed: seed of that subset.
    Raises:
        InputError: points not (M, 3) finite, colours of another length.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or not np.isfinite(p).all():
        raise InputError(f"viewer: expected (M, 3) finite scene points, got shape {p.shape}")
    c = np.full((len(p), 3), 160, np.uint8) if colors is None else np.asarray(colors)
    if c.shape != p.shape:
        raise InputError(f"viewer: colours {c.shape} do not match points {p.shape}")
    if len(p) > max_points:
        keep = np.sort(np.random.default_rng(seed).choice(len(p), max_points, replace=False))
        p, c = p[keep], c[keep]
    grasps = grasps.sort_by_score()
    rows = grasps.to_array(np.float64)
    centre = p.mean(axis=0) if len(p) else (grasps.translations.mean(axis=0) if len(grasps) else np.zeros(3))
    return {
        "title": title,
        "columns": list(GRASP_COLUMNS),
        "grasps": rows.tolist(),
        "num_points": len(p),
        "points": _b64(p, "float32"),
        "colors": _b64(c.astype(np.uint8), "uint8"),
        "gripper_edges": _b64(gripper_edges(grasps, gripper), "float32"),
        "edges_per_grasp": 4 * len(_BOX_EDGES),
        "grasp_colors": _b64(score_colors(grasps.scores) if len(grasps) else np.zeros((0, 3)), "uint8"),
        "target": [float(v) for v in centre],
        "fov_deg": DEFAULT_FOV_DEG if intrinsics is None else
        float(np.degrees(2 * np.arctan2(intrinsics.height / 2, intrinsics.fy))),
        "shown": min(DEFAULT_SHOWN, len(grasps)),
        "gripper": gripper.to_dict(),
        "three_version": THREE_VERSION,
    }


def viewer_html(data: dict) -> str:
    """The page for :func:`viewer_data`'s ``data``: three.js, the viewer's script and the data inline."""
    # "<" only occurs inside JSON strings: \u003c there, so that no "</script>" or "<!--" ends the block
    payload = json.dumps(data, separators=(",", ":")).replace("<", "\\u003c")
    three = three_js()
    if "</script" in three.lower() or "<!--" in three:
        raise InputError(f"three@{THREE_VERSION}'s build cannot be inlined in a <script> element")
    licence = _asset("three", "LICENSE").replace("*/", "* /")
    values = {"TITLE": html.escape(str(data["title"])), "THREE_VERSION": THREE_VERSION, "THREE_JS": three,
              "THREE_LICENSE": licence,
              "VIEWER_JS": _asset("viewer", "viewer.js"), "DATA": payload}
    # one pass: what is put in is not searched for markers again
    return re.sub(r"\{\{([A-Z_]+)\}\}", lambda m: values[m.group(1)], _asset("viewer", "viewer.html"))


def write_viewer(path: str | Path, points: np.ndarray, colors: np.ndarray | None, grasps: GraspSet,
                 gripper: GripperSpec = GRASPNET_GRIPPER, title: str = "edgegrasp",
                 intrinsics: CameraIntrinsics | None = None) -> Path:
    """Write the self-contained viewer page of a frame's grasps, atomically (see :func:`viewer_data`)."""
    data = viewer_data(points, colors, grasps, gripper, title, intrinsics)
    return write_text_atomic(path, viewer_html(data))


def read_viewer_data(text: str) -> dict:
    """The data embedded in a viewer page (for tests and tools): :func:`viewer_data`'s dict."""
    start = text.index('<script type="application/json" id="edgegrasp-data">') + len(
        '<script type="application/json" id="edgegrasp-data">')
    end = text.index("</script>", start)
    data = json.loads(text[start:end])
    data["grasps"] = np.asarray(data["grasps"], dtype=np.float64).reshape(-1, GRASP_ARRAY_LEN)
    return data


__all__ = ["THREE_VERSION", "gripper_edges", "read_viewer_data", "three_js", "viewer_data", "viewer_html",
           "write_viewer"]
