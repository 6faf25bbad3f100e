"""Where training keeps the point-graspness maps: in the dataset (``ROOT/graspness/``) or elsewhere.

A GraspNet-layout dataset is often read-only (a shared copy, a mounted archive); its graspness maps are
then kept in another folder, ``data.cache_dir`` (``edgegrasp train --cache-dir DIR``), laid out as
``DIR/scene_XXXX/<camera>/NNNN.npy`` and marked with ``DIR/dataset.json`` (which dataset it belongs to:
one folder holds one dataset's maps, another dataset's is refused). Maps already in the dataset (written
by ``edgegrasp graspness``) are read from there when the cache folder lacks them.

Without ``cache_dir`` the maps live in ``ROOT/graspness/``; when that cannot be written, training starts
only if every training frame is cached there already, and otherwise stops at once with an
:class:`~edgegrasp.errors.OutputError` that suggests ``--cache-dir``. A corrupt or truncated cached map
is recomputed and replaced (with a warning), never used.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import DatasetError, OutputError
from edgegrasp.labels.graspness import (
    GRASPNESS_DIR,
    compute_point_graspness_map,
    graspness_path,
    is_complete_map,
    read_graspness_map,
    write_graspness_map,
)
from edgegrasp.utils.atomic import write_text_atomic

log = logging.getLogger(__name__)

CACHE_MARKER = "dataset.json"
"""File in a ``cache_dir`` naming the dataset whose maps it holds."""


def writable_dir(path: Path) -> bool:
    """Whether files can be created in ``path``, or in its nearest existing ancestor when it is absent
    (checked by creating and removing a temporary file: permissions, read-only mounts, root alike)."""
    probe = Path(path)
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        return False
    try:
        fd, name = tempfile.mkstemp(dir=probe, prefix=".edgegrasp-write-test.", suffix=".tmp")
    except OSError:
        return False
    os.close(fd)
    Path(name).unlink(missing_ok=True)
    return True


class GraspnessCache:
    """Point-graspness maps of one dataset, read from and written to the cache (see the module docstring).

    Args:
        dataset: the dataset.
        cache_dir: the cache folder, or None for ``ROOT/graspness/``.
    Raises:
        OutputError: ``cache_dir`` cannot be written or holds another dataset's maps.
    """

    def __init__(self, dataset: GraspNetDataset, cache_dir: str | Path | None = None) -> None:
        self.dataset = dataset
        self.cache_dir = Path(cache_dir).expanduser() if cache_dir else None
        if self.cache_dir is not None:
            _check_not_a_file(self.cache_dir)
            self._claim_cache_dir()

    @property
    def write_dir(self) -> Path:
        """The folder computed maps go to."""
        return self.cache_dir if self.cache_dir is not None else Path(self.dataset.root) / GRASPNESS_DIR

    def path(self, scene_id: int, ann_id: int) -> Path:
        """Where the map of a frame is written."""
        in_dataset = graspness_path(self.dataset.root, scene_id, self.dataset.camera, ann_id)
        if self.cache_dir is None:
            return in_dataset
        return self.cache_dir / in_dataset.relative_to(Path(self.dataset.root) / GRASPNESS_DIR)

    def read_paths(self, scene_id: int, ann_id: int) -> list[Path]:
        """Where a frame's map is looked for, in order."""
        paths = [self.path(scene_id, ann_id)]
        if self.cache_dir is not None:
            paths.append(graspness_path(self.dataset.root, scene_id, self.dataset.camera, ann_id))
        return paths

    def is_cached(self, scene_id: int, ann_id: int) -> bool:
        return any(is_complete_map(p) for p in self.read_paths(scene_id, ann_id) if p.is_file())

    def report_missing(self, frames: Iterable[tuple[int, int]], split: str) -> int:
        """Log how many of ``frames`` (of ``split``) have no map yet — the loader computes each on first
        use, about 1 s at 1280×720, which can make a first epoch loader-bound — and return that number."""
        frames = list(frames)
        missing = sum(not self.is_cached(s, a) for s, a in frames)
        if missing:
            ahead = (
                f"; `edgegrasp graspness --dataset {self.dataset.root} --split {split} --workers N` makes "
                "them ahead of training"
                if self.cache_dir is None
                else ""
            )
            log.info(
                "%s: %d of %d training frames have no graspness map yet; the loader computes each on first "
                "use (about 1 s at 1280x720)%s",
                self.dataset.root,
                missing,
                len(frames),
                ahead,
            )
        return missing

    def require_writable(self, frames: Iterable[tuple[int, int]]) -> None:
        """Refuse a cache that cannot be written unless every one of ``frames`` is cached already.

        Raises:
            OutputError: naming the folder, the number of frames not cached and ``--cache-dir``.
        """
        if writable_dir(self.write_dir):
            return
        frames = list(frames)
        missing = sum(not self.is_cached(s, a) for s, a in frames)
        if missing == 0:
            log.info(
                "%s is read-only; all %d training frames' graspness maps are cached",
                self.write_dir,
                len(frames),
            )
            return
        where = "--cache-dir" if self.cache_dir is not None else "the dataset's graspness cache"
        raise OutputError(
            f"{where} {self.write_dir} cannot be written (a read-only dataset or folder?) and {missing} of "
            f"{len(frames)} training frames have no graspness map there yet; pass --cache-dir DIR "
            "(config data.cache_dir) to keep the graspness cache in a writable folder"
        )

    def load(self, scene_id: int, ann_id: int, shape: tuple[int, int] | None = None) -> np.ndarray:
        """The (H, W) float32 map of a frame: a usable cached one, else computed and written."""
        for path in self.read_paths(scene_id, ann_id):
            cached = _read_usable(path, shape)
            if cached is not None:
                return cached
        graspness = compute_point_graspness_map(self.dataset, scene_id, ann_id)
        write_graspness_map(self.path(scene_id, ann_id), graspness)
        return graspness

    def _claim_cache_dir(self) -> None:
        marker = self.cache_dir / CACHE_MARKER
        me = {"dataset": str(Path(self.dataset.root).resolve())}
        if marker.is_file():
            try:
                owner = json.loads(marker.read_text())
            except (OSError, ValueError) as exc:
                raise OutputError(f"{marker}: unreadable cache marker ({exc}); remove it") from exc
            if not isinstance(owner, dict) or owner.get("dataset") != me["dataset"]:
                theirs = owner.get("dataset") if isinstance(owner, dict) else owner
                raise OutputError(
                    f"--cache-dir {self.cache_dir} holds the graspness maps of dataset {theirs}, not of "
                    f"{me['dataset']}; use one cache folder per dataset"
                )
            return
        if writable_dir(self.cache_dir):
            write_text_atomic(marker, json.dumps(me) + "\n")


def _check_not_a_file(cache_dir: Path) -> None:
    """Refuse a ``--cache-dir`` that is a file or lies under one. (A read-only folder is allowed: training
    then only reads it, when every frame is cached there or in the dataset.)

    Raises:
        OutputError: naming the path and the file in the way.
    """
    for candidate in (cache_dir, *cache_dir.parents):
        if candidate.exists():
            if candidate.is_dir():
                return
            where = "is a file" if candidate == cache_dir else f"cannot be created: {candidate} is a file"
            raise OutputError(
                f"--cache-dir {cache_dir} {where}, not a folder; give a folder for the graspness maps"
            )


def _read_usable(path: Path, shape: tuple[int, int] | None) -> np.ndarray | None:
    """A cached map, or None when absent; a corrupt or truncated one is reported and skipped."""
    if not path.is_file():
        return None
    if not is_complete_map(path):
        log.warning("%s: corrupt or truncated graspness map; recomputing it", path)
        return None
    try:
        return read_graspness_map(path, shape)
    except DatasetError as exc:
        log.warning("%s; recomputing it", exc)
        return None
