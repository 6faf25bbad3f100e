"""Predictions for every frame of a dataset split, in graspnetAPI's dump layout.

``DUMP/scene_XXXX/<camera>/NNNN.npy`` holds one frame's grasps, (N, 17) float32, camera frame — what
``edgegrasp eval`` and graspnetAPI's ``GraspNetEval`` read. Each file is written atomically, so an
interrupted run resumes by skipping the frames already on disk. ``DUMP/dump_info.json`` records the
checkpoint and settings; resuming with another checkpoint is refused.

The workspace of a frame is GraspNet's (``GraspNetDataset.workspace_mask``: the objects' box in the
table frame + 2 cm), as GSNet and graspnet-baseline use at test time.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from edgegrasp.data.frame import RGBDFrame
from edgegrasp.data.graspnet import GraspNetDataset, dump_path
from edgegrasp.errors import InputError
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.predictor import GraspPredictor
from edgegrasp.utils.atomic import write_text_atomic

log = logging.getLogger(__name__)

DUMP_INFO = "dump_info.json"
"""Provenance file at the dump root."""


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


def _check_provenance(root: Path, info: dict, overwrite: bool) -> None:
    path = root / DUMP_INFO
    if path.is_file() and not overwrite:
        old = json.loads(path.read_text())
        if old.get("checkpoint") != info.get("checkpoint") or old.get("model") != info.get("model"):
            raise InputError(
                f"{root}: holds a dump of checkpoint {old.get('checkpoint')} ({old.get('model')}), not "
                f"{info.get('checkpoint')} ({info.get('model')}); use another folder or --overwrite"
            )
    write_text_atomic(path, json.dumps(info, indent=1))


def _frame_with_workspace(dataset: GraspNetDataset, scene_id: int, ann_id: int, use_workspace: bool
                          ) -> RGBDFrame:
    frame = dataset.frame(scene_id, ann_id)
    return frame.with_mask(dataset.workspace_mask(scene_id, ann_id)) if use_workspace else frame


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
        overwrite: predict frames again even when their file exists.
        info: provenance written to ``dump_info.json``.
        progress: tqdm bar over frames.
    """
    if batch_size < 1:
        raise InputError(f"dump batch_size must be ≥ 1, got {batch_size}")
    root = Path(out_dir)
    root.mkdir(parents=True, exist_ok=True)
    _check_provenance(root, {**(info or {}), "dataset": str(dataset.root), "camera": dataset.camera,
                             "split": split}, overwrite)
    scenes = list(scene_ids) if scene_ids is not None else dataset.scene_ids(split)
    tasks = [(s, a) for s in scenes for a in dataset.ann_ids(s)]
    todo = [t for t in tasks if overwrite or not dump_path(root, t[0], dataset.camera, t[1]).is_file()]
    skipped, empty = len(tasks) - len(todo), 0
    if skipped:
        log.info("%d of %d frames already dumped in %s; resuming", skipped, len(tasks), root)
    bar = tqdm(total=len(todo), unit="frame", desc=f"dump {split}", disable=not progress)
    try:
        for start in range(0, len(todo), batch_size):
            batch = todo[start:start + batch_size]
            frames = {t: _frame_with_workspace(dataset, *t, use_workspace) for t in batch}
            results = {t: GraspSet.empty() for t in batch}
            ready = [t for t in batch if frames[t].valid_mask().any()]
            for t in sorted(set(batch) - set(ready)):
                log.warning("scene %d frame %d: empty workspace; writing no grasps", *t)
            if ready:
                results.update(zip(ready, predictor.predict_frames([frames[t] for t in ready])))
            for t in batch:
                results[t].save_npy(dump_path(root, t[0], dataset.camera, t[1]))
                empty += len(results[t]) == 0
            bar.update(len(batch))
    finally:
        bar.close()
    return DumpSummary(written=len(todo), skipped=skipped, empty=empty, root=root)
