"""GraspSet → JSON for robot code (one record per grasp, camera frame, metres)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from edgegrasp.grasp.grasp_set import GraspSet

JSON_FORMAT_VERSION = 1


def grasps_to_records(grasps: GraspSet) -> list[dict]:
    """One dict per grasp: score, width/height/depth (m), translation (m), rotation (3×3, columns =
    approach, closing, height axes), quaternion ``[x, y, z, w]`` (scipy order), approach and closing axes,
    object_id."""
    quats = Rotation.from_matrix(grasps.rotations).as_quat() if len(grasps) else np.zeros((0, 4))
    return [
        {
            "score": float(grasps.scores[i]),
            "width": float(grasps.widths[i]),
            "height": float(grasps.heights[i]),
            "depth": float(grasps.depths[i]),
            "translation": grasps.translations[i].tolist(),
            "rotation": grasps.rotations[i].tolist(),
            "quaternion_xyzw": quats[i].tolist(),
            "approach": grasps.rotations[i][:, 0].tolist(),
            "closing": grasps.rotations[i][:, 1].tolist(),
            "object_id": int(grasps.object_ids[i]),
        }
        for i in range(len(grasps))
    ]


def save_json(grasps: GraspSet, path: str | Path, frame: str = "camera", extra: dict | None = None) -> Path:
    """Write ``{"format_version", "frame", "units", "grasps": [...]}`` atomically."""
    path = Path(path)
    payload = {
        "format_version": JSON_FORMAT_VERSION,
        "frame": frame,
        "units": "metres",
        "gripper_axes": "rotation columns: x = approach, y = closing, z = height (graspnetAPI)",
        **(extra or {}),
        "grasps": grasps_to_records(grasps),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(payload, f, indent=1)
    os.replace(tmp, path)
    return path


def load_json(path: str | Path) -> GraspSet:
    """Read a file written by :func:`save_json` back into a GraspSet."""
    records = json.loads(Path(path).read_text())["grasps"]
    if not records:
        return GraspSet.empty()
    return GraspSet(
        scores=np.array([r["score"] for r in records]),
        widths=np.array([r["width"] for r in records]),
        heights=np.array([r["height"] for r in records]),
        depths=np.array([r["depth"] for r in records]),
        rotations=np.array([r["rotation"] for r in records]),
        translations=np.array([r["translation"] for r in records]),
        object_ids=np.array([r["object_id"] for r in records]),
    )
