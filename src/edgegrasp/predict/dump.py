"""Predictions for every frame of a dataset split, in graspnetAPI's dump layout.

``DUMP/scene_XXXX/<camera>/NNNN.npy`` holds one frame's grasps, (N, 17) float32, camera frame — what
``edgegrasp eval`` and graspnetAPI's ``GraspNetEval`` read. Each file is written atomically, so an
interrupted run resumes by skipping the frames already on disk. ``DUMP/dump_info.json`` records what
decides a frame's grasps — the model, a SHA-256 of its weights (so a retrained checkpoint at the same
path differs, and the same checkpoint given by another path does not), every predictor setting, the
workspace choice and the dataset — and a resume that differs in any of them is refused with a message
that lists the differences. ``--overwrite`` with other provenance deletes the whole folder's frames
(all scenes, splits and cameras) before it predicts, so a dump never holds two models' frames.

The workspace of a frame is GraspNet's (``GraspNetDataset.workspace_mask``: the objects' box in the
table frame + 2 cm), as GSNet and graspnet-baseline use at test time.
"""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from edgegrasp.data.frame import RGBDFrame
from edgegrasp.data.graspnet import GraspNetDataset, dump_path
from edgegrasp.errors import DatasetError, InputError
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.models.checkpoint import CODE_VERSION_KEY
from edgegrasp.predict.config import SETTINGS_ADDED, grasp_settings, without_target_settings
from edgegrasp.predict.predictor import GraspPredictor
from edgegrasp.runtime import Executor, Progress, run_items
from edgegrasp.utils.atomic import write_text_atomic
from edgegrasp.utils.jsonfile import read_json
from edgegrasp.utils.outputs import check_output_dir, output_errors
from edgegrasp.utils.provenance import code_version

log = logging.getLogger(__name__)

DUMP_INFO = "dump_info.json"
"""Provenance file at the dump root."""
DUMP_INFO_FORMAT = 2
"""Version of ``dump_info.json``: 2 records the weights' hash and every setting (1 had the path only)."""
COMPARED_KEYS = ("model", "weights_sha256", "predictor", "workspace", "dataset")
"""Entries of ``dump_info.json`` that decide a frame's grasps: a resume must match all of them."""
ACCUMULATED_KEYS = ("splits", "cameras")
"""Entries that list what the folder holds; a resume adds to them (they choose files, not grasps)."""
NOT_RECORDED = "(not recorded)"
"""How a message shows a setting that an older ``dump_info.json`` lacks."""
HASH_SHOWN = 12
"""Hex digits of a hash shown in messages."""


@dataclass(frozen=True)
class DumpSummary:
    """What one ``dump_split`` run did.

    Attributes:
        written: frames predicted and written now.
        skipped: frames already on disk (resumed).
        empty: of the written frames, those with no grasp (empty workspace or no graspable point).
        root: the dump folder.
    """

    written: int
    skipped: int
    empty: int
    root: Path


def dump_provenance(predictor: GraspPredictor, dataset: GraspNetDataset, use_workspace: bool) -> dict:
    """What decides the grasps of a dump's frames (the :data:`COMPARED_KEYS`), plus the checkpoint path
    and the code that ran (``code_version``: package version, git SHA and dirty flag, as in checkpoints;
    recorded, not compared: a resume after a commit is allowed and records its own).

    JSON-ready: the values are what ``json.loads`` gives back, so that a stored record compares equal.
    """
    cfg = predictor.model.cfg
    ckpt = predictor.checkpoint_path
    record = {
        "format": DUMP_INFO_FORMAT,
        "model": f"{cfg.variant}_{cfg.size}",
        "weights_sha256": predictor.weights_sha256(),
        "checkpoint": str(Path(ckpt).resolve()) if ckpt else None,
        "predictor": grasp_settings(predictor.config),
        "workspace": bool(use_workspace),
        "dataset": str(Path(dataset.root).resolve()),
        CODE_VERSION_KEY: code_version(),
    }
    return json.loads(json.dumps(record, default=_jsonable))


def _jsonable(value: object) -> object:
    """numpy scalars and arrays, paths and other values of a setting, as JSON can store them."""
    if isinstance(value, np.generic | np.ndarray):
        return value.tolist()
    return str(value)


def read_dump_info(path: Path) -> dict:
    """A dump folder's ``dump_info.json``.

    Raises:
        DatasetError: missing, not valid JSON, or not a JSON object (the message names the file).
    """
    return read_json(path, "a JSON object (the dump's provenance)", DatasetError,
                     hint="delete it, or use --overwrite to predict every frame again")


_ABSENT = object()
"""Marks an entry missing from a record (an older ``dump_info.json``), unlike a recorded ``null``."""


def _show(key: str, value: object) -> str:
    if value is _ABSENT:
        return NOT_RECORDED
    if key == "weights_sha256" and isinstance(value, str):
        return f"sha256 {value[:HASH_SHOWN]}…"
    return value if isinstance(value, str) else json.dumps(value)


def provenance_differences(old: dict, new: dict) -> list[str]:
    """``"key: old → new"`` for each compared entry that differs (predictor settings one by one)."""
    out = []
    for key in COMPARED_KEYS:
        before, after = old.get(key, _ABSENT), new.get(key, _ABSENT)
        if key == "predictor" and isinstance(before, dict) and isinstance(after, dict):
            before = {**SETTINGS_ADDED, **before}  # a record older than a setting: made with its old value
            before, after = without_target_settings(before), without_target_settings(after)  # no targets
            for name in sorted(set(before) | set(after)):
                b, a = before.get(name, _ABSENT), after.get(name, _ABSENT)
                if b != a:
                    out.append(f"{name}: {_show(name, b)} → {_show(name, a)}")
        elif before != after:
            line = f"{key}: {_show(key, before)} → {_show(key, after)}"
            if key == "weights_sha256":
                line = (f"checkpoint weights: {old.get('checkpoint') or NOT_RECORDED} ({_show(key, before)}) "
                        f"→ {new.get('checkpoint')} ({_show(key, after)})")
            out.append(line)
    return out


OLD_DUMP_PREFIX = ".old-dump."
"""Hidden folder under the dump root where an ``--overwrite`` with other provenance moves the old
frames before it records the new provenance; removed then, or by the next run if that one was killed."""


def _old_frames(root: Path) -> list[Path]:
    """What belongs to the provenance of the dump at ``root``: its ``scene_XXXX`` folders (every
    camera) and the reports ``edgegrasp eval`` wrote there (``eval_*.json`` and their ``_acc.npz``)."""
    return sorted(
        p for p in root.iterdir()
        if (p.is_dir() and re.fullmatch(r"scene_\d+", p.name))
        or (p.is_file() and p.name.startswith("eval_") and p.suffix in (".json", ".npz"))
    )


def remove_old_dumps(root: Path) -> None:
    """Delete the ``OLD_DUMP_PREFIX`` folders a killed ``--overwrite`` left under ``root``."""
    for trash in root.glob(OLD_DUMP_PREFIX + "*"):
        if trash.is_dir():
            shutil.rmtree(trash, ignore_errors=True)


def _check_provenance(root: Path, info: dict, overwrite: bool) -> None:
    """Refuse a resume whose model or settings differ from the folder's; then record ``info``.

    ``overwrite`` with other provenance clears the whole folder's frames first (every scene, split and
    camera, not only those this run writes), so no frame of the old model stays beside the new ones:
    they are moved into a hidden folder, the new provenance is recorded, then that folder is deleted. A
    run killed in between leaves the old frames with the old record, or no frame with the new one.
    """
    path = root / DUMP_INFO
    remove_old_dumps(root)
    if path.exists():
        try:
            old = read_dump_info(path)
        except DatasetError:
            if not overwrite:
                raise
            old = {}  # unreadable: nothing of the old dump can be trusted to match
        differences = provenance_differences(old, info) if old else [f"{DUMP_INFO} unreadable"]
        if differences and not overwrite:
            raise InputError(
                f"{root}: holds a dump made with another model or settings ({path}); "
                + "; ".join(differences)
                + ". Resume with the same checkpoint and options, use another folder, or --overwrite to "
                "predict again (the folder's other frames are then deleted)"
            )
        if differences:
            stale = _old_frames(root)
            if stale:
                log.warning("--overwrite with another model or settings: deleting the %d scene folder(s) and "
                            "reports of the old dump in %s (%s)", len(stale), root, "; ".join(differences))
                _replace_dump(root, stale, info)
                return
        else:
            for key in ACCUMULATED_KEYS:
                previous = old.get(key) if isinstance(old.get(key), list) else []
                info[key] = sorted({str(v) for v in previous} | set(info.get(key, [])))
    with output_errors(path):
        write_text_atomic(path, json.dumps(info, indent=1))


def _replace_dump(root: Path, stale: list[Path], info: dict) -> None:
    """Move ``stale`` (the old dump's frames and reports) aside, record ``info``, delete them; on any
    failure the moved entries go back, so the old dump stays whole with its own record."""
    moved: list[Path] = []
    with output_errors(root):
        trash = Path(tempfile.mkdtemp(dir=root, prefix=OLD_DUMP_PREFIX))
        try:
            for entry in stale:
                os.replace(entry, trash / entry.name)
                moved.append(entry)
            write_text_atomic(root / DUMP_INFO, json.dumps(info, indent=1))
        except BaseException:
            for entry in reversed(moved):
                try:
                    os.replace(trash / entry.name, entry)
                except OSError:  # pragma: no cover - keep the first error; this one stays in the trash
                    log.warning("could not put %s back from %s", entry, trash)
            if not any(trash.iterdir()):
                trash.rmdir()
            raise
    shutil.rmtree(trash, ignore_errors=True)


def _frame_with_workspace(dataset: GraspNetDataset, scene_id: int, ann_id: int, use_workspace: bool
                          ) -> RGBDFrame:
    frame = dataset.frame(scene_id, ann_id)
    return frame.with_mask(dataset.workspace_mask(scene_id, ann_id, frame)) if use_workspace else frame


def dump_split(
    predictor: GraspPredictor,
    dataset: GraspNetDataset,
    out_dir: str | Path,
    split: str = "test",
    scene_ids: Sequence[int] | None = None,
    use_workspace: bool = True,
    batch_size: int = 1,
    overwrite: bool = False,
    info: dict | None = None,
    progress: bool = True,
    executor: str | Executor = "local",
) -> DumpSummary:
    """Predict and write every frame of ``split`` (or of ``scene_ids``) that is not dumped yet.

    Args:
        predictor: the model and its post-processing.
        dataset: frames to predict on (GraspNet layout).
        out_dir: dump folder.
        split: split whose scenes are dumped (unless ``scene_ids`` is given).
        scene_ids: explicit scenes.
        use_workspace: restrict each frame to GraspNet's workspace mask (False: the whole frame).
        batch_size: frames per forward pass.
        overwrite: predict frames again even when their file exists (and record new provenance); with
            other provenance than the folder's, every old frame of the folder is deleted first.
        info: extra provenance written to ``dump_info.json`` (device, ...); the compared entries
            (:func:`dump_provenance`) are always computed here.
        progress: tqdm bar over frames.
        executor: ``"local"`` (in this process), ``"ray"`` or an ``edgegrasp.runtime.Executor`` (a Ray
            task per batch of frames, the predictor shipped to each Ray worker once).
    Raises:
        InputError: the folder holds a dump of another model or settings (the differences are listed).
        DatasetError: its ``dump_info.json`` is unreadable.
        OutputError: ``out_dir`` is a file, lies under a file or cannot be written; a write failed
            (disk full, a folder in the way).
    """
    if batch_size < 1:
        raise InputError(f"dump batch_size must be ≥ 1, got {batch_size}")
    root = check_output_dir(out_dir, "dump folder")
    with output_errors(root):
        root.mkdir(parents=True, exist_ok=True)
    record = {**(info or {}), **dump_provenance(predictor, dataset, use_workspace),
              "splits": [split], "cameras": [dataset.camera]}
    _check_provenance(root, record, overwrite)
    scenes = list(scene_ids) if scene_ids is not None else dataset.scene_ids(split)
    tasks = [(s, a) for s in scenes for a in dataset.ann_ids(s)]
    todo = [t for t in tasks if overwrite or not dump_path(root, t[0], dataset.camera, t[1]).is_file()]
    if len(todo) < len(tasks):
        log.info("%d of %d frames already dumped in %s; resuming", len(tasks) - len(todo), len(tasks), root)
    empty = run_items(
        partial(_dump_batch, predictor, dataset, root, use_workspace),
        [todo[start:start + batch_size] for start in range(0, len(todo), batch_size)],
        label=lambda batch: f"scene {batch[0][0]} frame {batch[0][1]}",
        progress=Progress(f"dump {split}", "frame", total=len(todo), steps=len, enabled=progress),
        executor=executor,
    )
    return DumpSummary(written=len(todo), skipped=len(tasks) - len(todo), empty=sum(map(sum, empty)),
                       root=root)


def _dump_batch(predictor: GraspPredictor, dataset: GraspNetDataset, root: Path, use_workspace: bool,
                batch: list[tuple[int, int]]) -> list[bool]:
    """Predict and write one batch of ``(scene_id, ann_id)`` frames; which of them got no grasp."""
    frames = {t: _frame_with_workspace(dataset, *t, use_workspace) for t in batch}
    results = {t: GraspSet.empty() for t in batch}
    ready = [t for t in batch if frames[t].valid_mask().any()]
    for t in sorted(set(batch) - set(ready)):
        log.warning("scene %d frame %d: empty workspace; writing no grasps", *t)
    if ready:
        results.update(zip(ready, predictor.predict_frames([frames[t] for t in ready])))
    for t in batch:
        path = dump_path(root, t[0], dataset.camera, t[1])
        with output_errors(path):
            results[t].save_npy(path)
    return [len(results[t]) == 0 for t in batch]
