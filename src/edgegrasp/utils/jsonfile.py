"""Reading one JSON file with a named error for every way it can be bad.

``json.loads(path.read_text())`` raises ``FileNotFoundError``, ``IsADirectoryError``,
``PermissionError``, ``UnicodeDecodeError`` (not UTF-8), ``json.JSONDecodeError`` (not JSON) or
``RecursionError`` (deeply nested brackets), and gives back whatever the top level holds;
:func:`read_json` turns each into a named error with the file named, and checks the top-level type.
The grasp JSON (``grasp.export.load_json``), intrinsics JSON (``CameraIntrinsics.from_json``), a dump's
``dump_info.json`` and a dataset's ``splits.json`` are all read through it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from edgegrasp.errors import DatasetError, EdgeGraspError, InputError

JSON_TYPE_NAMES = {
    dict: "object",
    list: "array",
    str: "string",
    int: "number",
    float: "number",
    bool: "boolean",
    type(None): "null",
}
"""JSON's names of the types ``json.loads`` gives back (for messages)."""


def read_json(
    path: str | Path,
    what: str,
    error: type[EdgeGraspError] = InputError,
    expected: type = dict,
    hint: str = "",
) -> Any:
    """The value in the JSON file ``path``, whose top level must be an ``expected`` (a JSON object).

    Args:
        path: the file.
        what: what the file should hold, for messages (``"a JSON object with a 'grasps' list"``).
        error: the error class of a file that is there but bad (``InputError``, ``DatasetError``, ...).
        expected: the Python type of the top level (``dict`` for an object, ``list`` for an array).
        hint: a sentence appended to every message (what to do about it).
    Raises:
        DatasetError: no file at ``path`` (a ``FileNotFoundError`` too).
        ``error``: unreadable (a folder, no permission), not UTF-8, not JSON, nested too deep, or a top
            level that is not ``expected``.
    """
    path = Path(path)
    tail = f"; {hint}" if hint else ""
    if not path.exists():
        raise DatasetError(f"file not found: {path} (expected {what}){tail}")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise error(
            f"{path}: cannot be read as {what}: not UTF-8 text ({exc.reason} at byte {exc.start}){tail}"
        ) from exc
    except OSError as exc:
        raise error(
            f"{path}: cannot be read as {what} ({type(exc).__name__}: {exc.strerror or exc}){tail}"
        ) from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{path}: cannot be read as {what}: not valid JSON ({exc}){tail}") from exc
    except RecursionError as exc:
        raise error(f"{path}: cannot be read as {what}: its brackets nest too deep{tail}") from exc
    if not isinstance(data, expected):
        got = JSON_TYPE_NAMES.get(type(data), type(data).__name__)
        raise error(f"{path}: expected {what}, got a {type(data).__name__} (JSON {got}){tail}")
    return data
