"""Scene splits: GraspNet-1Billion's fixed ranges (reference A.8) or a dataset's own ``splits.json``.

``splits.json`` (an edgegrasp extension, written by ``GraspNetWriter.write_splits``) maps split names to
scene id lists, e.g. ``{"train": [0, 1], "test_seen": [2], "test_similar": [3], "test_novel": [4]}``.
When it has no ``test`` entry, ``test`` is derived as the concatenation of the ``test_*`` splits present;
when it has no ``all`` entry, ``all`` is the sorted union of every listed scene.
"""

from __future__ import annotations

from pathlib import Path

from edgegrasp.errors import DatasetError, InputError, SplitError
from edgegrasp.utils.jsonfile import read_json

GRASPNET_SPLITS: dict[str, range] = {
    "train": range(0, 100),
    "test_seen": range(100, 130),
    "test_similar": range(130, 160),
    "test_novel": range(160, 190),
    "test": range(100, 190),
    "all": range(0, 190),
}
"""GraspNet-1Billion's scene ranges (graspnetAPI ``GraspNet.__init__``)."""
TEST_SUBSPLITS = ("test_seen", "test_similar", "test_novel")
"""The test splits whose concatenation is ``test``."""


def default_splits() -> dict[str, list[int]]:
    """GraspNet-1Billion's splits as lists."""
    return {name: list(ids) for name, ids in GRASPNET_SPLITS.items()}


def complete_splits(splits: dict[str, list[int]]) -> dict[str, list[int]]:
    """Add derived ``test`` (concatenated ``test_*``) and ``all`` (sorted union) when they are absent."""
    out = {name: list(ids) for name, ids in splits.items()}
    if "test" not in out and any(name in out for name in TEST_SUBSPLITS):
        out["test"] = [i for name in TEST_SUBSPLITS for i in out.get(name, [])]
    if "all" not in out:
        out["all"] = sorted({i for ids in out.values() for i in ids})
    return out


def validate_splits(splits: object, source: str) -> dict[str, list[int]]:
    """Check ``{name: [non-negative int scene ids]}``; raises ``InputError`` naming ``source``."""
    if not isinstance(splits, dict) or not splits:
        raise InputError(f"{source}: splits must be a non-empty mapping of split name -> list of scene ids")
    out = {}
    for name, ids in splits.items():
        if not isinstance(name, str) or not name:
            raise InputError(f"{source}: split names must be non-empty strings, got {name!r}")
        if not isinstance(ids, (list, tuple, range)) or not all(
            isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in ids
        ):
            raise InputError(f"{source}: split {name!r} must be a list of non-negative integer scene ids")
        if len(set(ids)) != len(ids):
            raise InputError(f"{source}: split {name!r} lists a scene id twice")
        out[name] = [int(i) for i in ids]
    return out


def read_splits(path: str | Path) -> dict[str, list[int]]:
    """Read and complete ``splits.json``; raises ``DatasetError`` for an unreadable or malformed file."""
    path = Path(path)
    data = read_json(path, "a JSON object of split names and scene ids", DatasetError)
    try:
        return complete_splits(validate_splits(data, str(path)))
    except InputError as exc:
        raise DatasetError(str(exc)) from exc


def select_split(splits: dict[str, list[int]], name: str) -> list[int]:
    """The scene ids of split ``name``; ``SplitError`` listing the known names otherwise."""
    if name not in splits:
        raise SplitError(f"unknown split {name!r}; known splits: {sorted(splits)}")
    return list(splits[name])
