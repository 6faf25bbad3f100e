"""GraspSet → JSON for robot code (one record per grasp, camera frame, metres)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from edgegrasp.errors import InputError
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.utils.jsonfile import read_json
from edgegrasp.utils.outputs import open_output_file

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
    """Write ``{"format_version", "frame", "units", "grasps": [...]}`` atomically.

    Raises:
        OutputError: ``path`` is a folder or under a file, or cannot be written (it is left as it was).
    """
    path = Path(path)
    payload = {
        "format_version": JSON_FORMAT_VERSION,
        "frame": frame,
        "units": "metres",
        "gripper_axes": "rotation columns: x = approach, y = closing, z = height (graspnetAPI)",
        **(extra or {}),
        "grasps": grasps_to_records(grasps),
    }
    with open_output_file(path, "w", "save_json path") as f:
        json.dump(payload, f, indent=1)
    return path


GRASP_JSON_WHAT = "a JSON object with a 'grasps' list (as save_json writes)"
"""What a grasp JSON file holds, for messages."""
RECORD_KEYS = ("score", "width", "height", "depth", "rotation", "translation", "object_id")
"""Fields of a grasp record that :func:`load_json` reads."""


def load_json(path: str | Path) -> GraspSet:
    """Read a file written by :func:`save_json` back into a GraspSet.

    Raises:
        DatasetError: no file at ``path`` (a ``FileNotFoundError``).
        InputError: not JSON, no ``grasps`` list, a record without one of :data:`RECORD_KEYS`, or values
            that are not valid grasps (the message names the file and the record).
    """
    path = Path(path)
    data = read_json(path, GRASP_JSON_WHAT)
    records = data.get("grasps")
    if not isinstance(records, list):
        raise InputError(f"{path}: expected {GRASP_JSON_WHAT}")
    for i, r in enumerate(records):
        missing = [k for k in RECORD_KEYS if not isinstance(r, dict) or k not in r]
        if missing:
            raise InputError(f"{path}: grasp record {i} lacks {missing}")
    if not records:
        return GraspSet.empty()
    try:
        columns = {key: np.array([r[key] for r in records], dtype=np.float64) for key in RECORD_KEYS}
        return GraspSet(
            scores=columns["score"],
            widths=columns["width"],
            heights=columns["height"],
            depths=columns["depth"],
            rotations=columns["rotation"],
            translations=columns["translation"],
            object_ids=columns["object_id"],
        )
    except (InputError, ValueError, TypeError) as exc:
        raise InputError(f"{path}: {exc}") from exc
