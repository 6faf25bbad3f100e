"""Evaluate a dump folder over the scenes of a split: per-frame (top_k, n_μ) precision, AP summary, report.

A dump is graspnetAPI's layout, ``DUMP/scene_XXXX/<camera>/NNNN.npy`` with (N, 17) grasps in the
camera frame. The frames a scene should have are one per pose in its ``camera_poses.npy``
(``GraspNetDataset.expected_ann_ids``); a frame among them without its ground truth (``meta/NNNN.mat``,
or the XML annotation with ``pose_source="xml"``) is a :class:`MissingFramesError` unless
``allow_missing`` is given, in which case it is left out of the AP and listed in the report. A frame
whose dump file is missing scores zero (with a warning), a malformed file raises :class:`DumpError`
naming it.
Frames run in a process pool with ``workers > 1`` (``edgegrasp.runtime.run_items``); each process
builds an object's model points and ray caster once.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Literal

import numpy as np
import trimesh

from edgegrasp.data.graspnet import GraspNetDataset, dump_path
from edgegrasp.data.images import read_label
from edgegrasp.errors import DatasetError, InputError
from edgegrasp.eval.ap import APSummary, EvalObject, FrameScene, evaluate_frame
from edgegrasp.eval.edge import check_edge_px, edge_grasp_mask
from edgegrasp.eval.force_closure import NORMAL_METHOD, ContactFinder, NormalMethod
from edgegrasp.eval.model_points import TableGrid, voxel_sample_points
from edgegrasp.eval.protocol import GRASPNET_PROTOCOL, EvalProtocol
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.runtime import Executor, PerProcess, Progress, run_items
from edgegrasp.utils.atomic import atomic_write, write_text_atomic
from edgegrasp.utils.caches import InstanceCaches
from edgegrasp.utils.outputs import output_errors

log = logging.getLogger(__name__)

PoseSource = Literal["meta", "xml"]
REPORT_SPLITS = ("test_seen", "test_similar", "test_novel")
"""Sub-splits reported on their own (paper Table I: seen / similar / novel) when evaluated."""
OBJECT_CACHE_SIZE = 32
"""Objects (model points, mesh, SDF: up to ~10 MB each) kept per process; a GraspNet scene has ≤ ~10."""


MISSING_LIST_LEN = 10
"""Scenes / frames named in a message about missing ground truth before it says "..."."""


class DumpError(InputError):
    """A grasp dump file is malformed (not an (N, 17) finite array with proper rotations)."""


class MissingFramesError(DatasetError):
    """Frames that a split's scenes should have are not in the dataset (their ground truth is gone)."""


@dataclass(frozen=True)
class FrameResult:
    """One evaluated frame.

    Attributes:
        scene_id, ann_id: the frame.
        precision: (top_k, n_μ) float64 precision@k (zeros for a missing dump).
        status: ``"ok"`` or ``"missing"`` (no dump file).
        num_input: grasps in the dump (after the edge filter, when on).
        num_after_nms: grasps left by NMS.
        num_evaluated: grasps that went through the checks (≤ ~top_k).
        num_collision: of those, colliding with the scene.
        num_empty: of those, empty.
        num_force_closure: of those, in force closure at the largest μ.
        seconds: wall time of the frame, s.
    """

    scene_id: int
    ann_id: int
    precision: np.ndarray
    status: str
    num_input: int = 0
    num_after_nms: int = 0
    num_evaluated: int = 0
    num_collision: int = 0
    num_empty: int = 0
    num_force_closure: int = 0
    seconds: float = 0.0

    @property
    def ap(self) -> float:
        return float(100.0 * self.precision.mean())

    def to_dict(self) -> dict:
        return {
            "scene": self.scene_id,
            "ann": self.ann_id,
            "AP": self.ap,
            "status": self.status,
            "grasps_in": self.num_input,
            "after_nms": self.num_after_nms,
            "evaluated": self.num_evaluated,
            "collision": self.num_collision,
            "empty": self.num_empty,
            "force_closure": self.num_force_closure,
            "time_s": self.seconds,
        }


@dataclass(frozen=True)
class EvalSettings:
    """How a dump is evaluated (everything but the dataset and the dump).

    Attributes:
        protocol: the metric's parameters.
        pose_source: object poses from ``meta`` (exact) or the ``xml`` annotations (what graspnetAPI's
            ``eval_scene`` reads; rounded to 8 decimals by graspnetAPI's writer).
        edge_px: when set, edge-only AP: only grasps within this many pixels of a ground-truth object
            boundary are evaluated (``edgegrasp.eval.edge``).
        normal_method: contact normals, ``"probe"`` (dex-net's plane fit) or ``"face"`` (``force_closure``).
    """

    protocol: EvalProtocol = field(default=GRASPNET_PROTOCOL)
    pose_source: PoseSource = "meta"
    edge_px: float | None = None
    normal_method: NormalMethod = NORMAL_METHOD

    def __post_init__(self) -> None:
        if self.edge_px is not None:
            check_edge_px(self.edge_px, "EvalSettings.edge_px")


@dataclass(frozen=True)
class EvalReport:
    """All frames of one evaluation and where they came from.

    Attributes:
        expected: ``{scene id: frames it should have}`` (``camera_poses.npy``); empty = ``frames``' scenes.
        missing_ground_truth: (scene, ann) frames that should exist but have no ground truth in the
            dataset; not scored (only possible with ``allow_missing``).
    """

    dataset: str
    dump: str
    camera: str
    split: str
    settings: EvalSettings
    frames: tuple[FrameResult, ...]
    splits: dict[str, list[int]]
    expected: dict[int, int] = field(default_factory=dict)
    missing_ground_truth: tuple[tuple[int, int], ...] = ()

    def expected_frames(self, scene_ids: Iterable[int] | None = None) -> int:
        """Frames the scenes of ``scene_ids`` (all evaluated scenes when None) should have."""
        expected = self.expected or _count_by_scene(self.frames)
        wanted = expected.keys() if scene_ids is None else set(int(s) for s in scene_ids)
        return sum(n for s, n in expected.items() if s in wanted)

    def scored_frames(self, scene_ids: Iterable[int] | None = None) -> int:
        """Frames of ``scene_ids`` (all when None) that were scored (with or without a dump file)."""
        wanted = None if scene_ids is None else set(int(s) for s in scene_ids)
        return sum(wanted is None or f.scene_id in wanted for f in self.frames)

    @property
    def precision(self) -> np.ndarray:
        """(F, top_k, n_μ) float64 per-frame precision, in ``frames`` order."""
        p = self.settings.protocol
        if not self.frames:
            return np.zeros((0, p.top_k, len(p.friction_coefficients)))
        return np.stack([f.precision for f in self.frames])

    def summary(self, scene_ids: Iterable[int] | None = None) -> APSummary:
        """AP over the frames of ``scene_ids`` (all frames when None)."""
        wanted = None if scene_ids is None else set(int(s) for s in scene_ids)
        keep = [i for i, f in enumerate(self.frames) if wanted is None or f.scene_id in wanted]
        return APSummary.from_precision(self.precision[keep])

    def split_scenes(self) -> dict[str, set[int] | None]:
        """``{split: evaluated scene ids}`` of the rows of :meth:`split_summaries` (None = every scene)."""
        evaluated = {f.scene_id for f in self.frames} | set(self.expected)
        out: dict[str, set[int] | None] = {}
        for name in REPORT_SPLITS:
            scenes = set(self.splits.get(name, [])) & evaluated
            if name != self.split and scenes:
                out[name] = scenes
        out[self.split] = None
        return out

    def split_summaries(self) -> dict[str, APSummary]:
        """``{split: APSummary}``: the standard test sub-splits that were evaluated, then the asked split."""
        return {name: self.summary(scenes) for name, scenes in self.split_scenes().items()}

    def to_dict(self) -> dict:
        proto = self.settings.protocol
        scenes = sorted({f.scene_id for f in self.frames})
        return {
            "dataset": self.dataset,
            "dump": self.dump,
            "camera": self.camera,
            "split": self.split,
            "settings": {
                "protocol": proto.to_dict(),
                "pose_source": self.settings.pose_source,
                "edge_px": self.settings.edge_px,
                "normal_method": self.settings.normal_method,
            },
            "summary": {
                name: {**self.summary(ids).to_dict(proto), "expected_frames": self.expected_frames(ids)}
                for name, ids in self.split_scenes().items()
            },
            "scenes": {str(s): self.summary([s]).to_dict(proto) for s in scenes},
            "expected_frames": self.expected_frames(),
            "scored_frames": self.scored_frames(),
            "missing_ground_truth": [list(t) for t in self.missing_ground_truth],
            "missing_frames": sum(f.status == "missing" for f in self.frames),
            "time_per_frame_s": float(np.mean([f.seconds for f in self.frames])) if self.frames else 0.0,
            "frames": [f.to_dict() for f in self.frames],
        }

    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write the JSON report at ``path`` and the per-frame arrays at ``<path stem>_acc.npz`` (atomic).

        The npz holds ``precision`` (F, top_k, n_μ), ``scene`` (F,), ``ann`` (F,) and ``mu`` (n_μ,).

        Raises:
            OutputError: a file cannot be written (the message names it).
        """
        path = Path(path)
        npz = accuracy_path(path)
        with output_errors(path):
            write_text_atomic(path, json.dumps(self.to_dict(), indent=1) + "\n")
        with output_errors(npz), atomic_write(npz) as f:
            np.savez(
                f,
                precision=self.precision,
                scene=np.array([fr.scene_id for fr in self.frames], dtype=np.int64),
                ann=np.array([fr.ann_id for fr in self.frames], dtype=np.int64),
                mu=np.array(self.settings.protocol.friction_coefficients),
            )
        return path, npz


def accuracy_path(report_path: str | Path) -> Path:
    """Where :meth:`EvalReport.save` puts the per-frame arrays of the report at ``report_path``."""
    report_path = Path(report_path)
    return report_path.with_name(report_path.stem + "_acc.npz")


def _count_by_scene(frames: Iterable[FrameResult]) -> dict[int, int]:
    counts: dict[int, int] = {}
    for f in frames:
        counts[f.scene_id] = counts.get(f.scene_id, 0) + 1
    return counts


# ---------------------------------------------------------------------------------------------- dumps
def load_dump(path: str | Path) -> GraspSet:
    """One frame's grasps from an (N, 17) ``.npy``, widths below 0 clipped to 0 (as graspnetAPI does).

    The checks are :meth:`GraspSet.load_npy`'s, with :class:`DumpError` as the error.

    Raises:
        DatasetError: no file at ``path`` (a ``FileNotFoundError``).
        DumpError: unreadable (empty, truncated, an ``.npz``), wrong shape or dtype, NaN/inf, or a
            rotation that is not orthonormal.
    """
    return GraspSet.load_npy(path, error=DumpError, clip_negative_widths=True)


# ---------------------------------------------------------------------------------------------- models
def load_eval_object(
    dataset: GraspNetDataset,
    obj_id: int,
    protocol: EvalProtocol = GRASPNET_PROTOCOL,
    normal_method: NormalMethod = NORMAL_METHOD,
) -> EvalObject:
    """Model points (ply vertices voxel-sampled) and the ray caster of one object.

    The force-closure mesh is ``nontextured.ply`` when it has faces, else ``textured.obj``; the normal
    probe reads ``textured.sdf`` when the dataset has one (the grid dex-net reads).
    """
    points = voxel_sample_points(dataset.model_points(obj_id), protocol.model_voxel_size)
    try:
        mesh = dataset.model_mesh(obj_id)
    except DatasetError:
        obj_path = dataset.layout.model_obj(obj_id)
        if not obj_path.is_file():
            raise DatasetError(
                f"object {obj_id}: {dataset.layout.model_ply(obj_id)} has no faces and {obj_path} is "
                "missing; force closure needs a triangle mesh"
            ) from None
        mesh = trimesh.load(obj_path, force="mesh", process=False)
    sdf = dataset.model_sdf(obj_id) if dataset.layout.model_sdf(obj_id).is_file() else None
    return EvalObject(obj_id=int(obj_id), points=points, contacts=ContactFinder(mesh, normal_method, sdf))


class FrameGroundTruth(InstanceCaches):
    """A dataset's ground truth for the metric, frame by frame; caches objects (one instance per process).

    Loading a frame's ground truth is all it does: scoring a dump is :class:`FrameEvaluator`'s, scoring
    grasps in memory :func:`edgegrasp.eval.ap.evaluate_frame`'s.
    """

    def __init__(self, dataset: GraspNetDataset, settings: EvalSettings | None = None) -> None:
        self.dataset = dataset
        self.settings = settings or EvalSettings()
        self.add_cache("_object", "_load_object", OBJECT_CACHE_SIZE)

    def _load_object(self, obj_id: int) -> EvalObject:
        return load_eval_object(self.dataset, obj_id, self.settings.protocol, self.settings.normal_method)

    def scene(self, scene_id: int, ann_id: int) -> FrameScene:
        """The frame's ground truth: objects with poses (object_id_list order), table in the camera frame."""
        poses = self.dataset.object_poses(scene_id, ann_id, self.settings.pose_source)
        listed = self.dataset.object_ids(scene_id)
        order = [o for o in listed if o in poses] + sorted(o for o in poses if o not in listed)
        cam_to_table = self.dataset.cam0_wrt_table(scene_id) @ self.dataset.camera_pose(scene_id, ann_id)
        return FrameScene(
            objects=tuple(self._object(o) for o in order),
            poses=np.stack([poses[o] for o in order]) if order else np.zeros((0, 4, 4)),
            table=TableGrid.graspnet(np.linalg.inv(cam_to_table)),
        )


class FrameEvaluator:
    """Scores single frames of one dump against a dataset's ground truth (one instance per process)."""

    def __init__(self, dataset: GraspNetDataset, dump_root: str | Path, settings: EvalSettings) -> None:
        self.dataset = dataset
        self.dump_root = Path(dump_root)
        self.settings = settings
        self.ground_truth = FrameGroundTruth(dataset, settings)

    def __call__(self, scene_id: int, ann_id: int) -> FrameResult:
        start = time.perf_counter()
        protocol = self.settings.protocol
        path = dump_path(self.dump_root, scene_id, self.dataset.camera, ann_id)
        if not path.is_file():
            log.warning("no dump for scene %d frame %d (%s): counted as zero AP", scene_id, ann_id, path)
            zeros = np.zeros((protocol.top_k, len(protocol.friction_coefficients)))
            return FrameResult(scene_id, ann_id, zeros, "missing", seconds=time.perf_counter() - start)
        grasps = load_dump(path)
        if self.settings.edge_px is not None and len(grasps):
            grasps = grasps[self._edge_mask(grasps, scene_id, ann_id)]
        result = evaluate_frame(grasps, self.ground_truth.scene(scene_id, ann_id), protocol)
        return FrameResult(
            scene_id=scene_id,
            ann_id=ann_id,
            precision=result.precision,
            status="ok",
            num_input=result.num_input,
            num_after_nms=result.num_after_nms,
            num_evaluated=len(result.grasps),
            num_collision=int(result.collision.sum()),
            num_empty=int(result.empty.sum()),
            num_force_closure=int((result.friction > 0).sum()),
            seconds=time.perf_counter() - start,
        )

    def _edge_mask(self, grasps: GraspSet, scene_id: int, ann_id: int) -> np.ndarray:
        label_path = self.dataset.layout.label(scene_id, ann_id)
        if not label_path.is_file():
            raise DatasetError(f"edge-only AP needs the label image, not found: {label_path}")
        label = read_label(label_path)
        intrinsics = self.dataset.intrinsics(scene_id, ann_id)
        return edge_grasp_mask(grasps.translations, intrinsics, label, self.settings.edge_px)


def frame_evaluator(dataset: GraspNetDataset, dump_root: str | Path, settings: EvalSettings
                    ) -> Callable[[tuple[int, int]], FrameResult]:
    """One process's evaluator of ``(scene_id, ann_id)`` frames (``runtime.PerProcess``: each worker
    builds an object's model points and ray caster once)."""
    evaluator = FrameEvaluator(dataset, dump_root, settings)
    return lambda frame: evaluator(*frame)


def ground_truth_path(dataset: GraspNetDataset, scene_id: int, ann_id: int, pose_source: PoseSource) -> Path:
    """The file holding a frame's object poses: ``meta/NNNN.mat``, or the XML annotation."""
    if pose_source == "xml":
        return dataset.layout.annotation(scene_id, ann_id)
    return dataset.layout.meta(scene_id, ann_id)


def frame_inventory(
    dataset: GraspNetDataset, scenes: Sequence[int], pose_source: PoseSource = "meta"
) -> tuple[list[tuple[int, int]], dict[int, int], list[tuple[int, int]]]:
    """Which frames of ``scenes`` the dataset should have and which of them have their ground truth.

    Returns:
        ``(present, expected, missing)``: the (scene, ann) frames with a ground-truth file, in order;
        ``{scene: frames it should have}``; the (scene, ann) frames without one.
    Raises:
        DatasetError: a scene's ``camera_poses.npy`` (which fixes its number of frames) is missing.
    """
    present: list[tuple[int, int]] = []
    missing: list[tuple[int, int]] = []
    expected: dict[int, int] = {}
    for s in scenes:
        ids = dataset.expected_ann_ids(s)
        expected[s] = len(ids)
        for a in ids:
            (present if ground_truth_path(dataset, s, a, pose_source).is_file() else missing).append((s, a))
    return present, expected, missing


def _describe_missing(missing: Sequence[tuple[int, int]], expected: dict[int, int]) -> str:
    """``scene 3: 3 of 3 frames (0, 1, 2); scene 5: 1 of 3 frames (2)``, cut after a few scenes."""
    by_scene: dict[int, list[int]] = {}
    for s, a in missing:
        by_scene.setdefault(s, []).append(a)
    parts = []
    for s, anns in list(by_scene.items())[:MISSING_LIST_LEN]:
        shown = ", ".join(str(a) for a in anns[:MISSING_LIST_LEN]) + (", ..." if len(anns) > MISSING_LIST_LEN
                                                                      else "")
        parts.append(f"scene {s}: {len(anns)} of {expected[s]} frames ({shown})")
    more = f"; and {len(by_scene) - MISSING_LIST_LEN} more scenes" if len(by_scene) > MISSING_LIST_LEN else ""
    return "; ".join(parts) + more


def _scenes_to_evaluate(dataset: GraspNetDataset, split: str, scene_ids: Sequence[int] | None) -> list[int]:
    """``scene_ids`` (or the split's scenes) once each, in order, all on disk.

    Raises:
        InputError: no scene.  DatasetError: a scene is not on disk.
    """
    scenes = list(dict.fromkeys(int(s) for s in (scene_ids if scene_ids is not None
                                                 else dataset.scene_ids(split))))
    if not scenes:
        source = "the scene ids given" if scene_ids is not None else f"split {split!r}"
        raise InputError(f"{dataset.root}: {source} name no scene; nothing to evaluate")
    on_disk = set(dataset.scenes_on_disk())
    absent = [s for s in scenes if s not in on_disk]
    if absent:
        raise DatasetError(
            f"{dataset.root}: scenes of split {split!r} not on disk: {absent[:10]}"
            f"{' ...' if len(absent) > 10 else ''} (on disk: {sorted(on_disk)[:10]}; pick scenes explicitly)"
        )
    return scenes


def _check_some_dump(dump_root: Path, camera: str, tasks: Sequence[tuple[int, int]], split: str) -> None:
    """A dump folder with no file for any frame to score is a mistake (another folder, camera or split),
    not a 0.00 AP.

    Raises:
        DatasetError: none of ``tasks``' dump files exists.
    """
    if tasks and not any(dump_path(dump_root, s, camera, a).is_file() for s, a in tasks):
        s, a = tasks[0]
        raise DatasetError(
            f"{dump_root}: no dump file for any of the {len(tasks)} frame(s) of split {split!r} "
            f"({camera}); the first would be {dump_path(dump_root, s, camera, a)} (another folder, "
            "--camera or --split?)"
        )


def evaluate_dump(
    dataset: GraspNetDataset,
    dump_root: str | Path,
    split: str = "test",
    scene_ids: Sequence[int] | None = None,
    settings: EvalSettings | None = None,
    workers: int = 1,
    progress: bool = True,
    allow_missing: bool = False,
    executor: str | Executor = "local",
) -> EvalReport:
    """Evaluate every frame of a split's scenes (or of ``scene_ids``) against the dump.

    Args:
        dataset: ground truth.
        dump_root: dump folder (``scene_XXXX/<camera>/NNNN.npy``).
        split: split name (its scenes are evaluated unless ``scene_ids`` is given; also the report label).
        scene_ids: explicit scenes, overriding the split's (duplicates are evaluated once).
        settings: protocol, pose source, edge filter.
        workers: processes (1 = in this process).
        progress: show a tqdm bar over frames.
        allow_missing: score the frames present when some of the scenes' frames have no ground truth
            (they are listed in the report's ``missing_ground_truth``) instead of raising.
        executor: ``"local"``, ``"ray"`` or an ``edgegrasp.runtime.Executor`` (a Ray task per frame).
    Returns:
        :class:`EvalReport` with frames in (scene, ann) order.
    Raises:
        InputError: no scene to evaluate (an empty ``scene_ids`` or split).
        DatasetError: the dump folder or a scene is missing; :class:`MissingFramesError` when frames of
            the scenes lack their ground truth and ``allow_missing`` is False, or no frame is left.
    """
    settings = settings or EvalSettings()
    dump_root = Path(dump_root)
    if not dump_root.is_dir():
        raise DatasetError(f"dump folder not found: {dump_root}")
    tasks, expected, missing = _frames_to_score(dataset, split, scene_ids, settings.pose_source,
                                                allow_missing)
    _check_some_dump(dump_root, dataset.camera, tasks, split)
    frames = run_items(
        PerProcess(partial(frame_evaluator, dataset, dump_root, settings)),
        tasks,
        workers=workers,
        label=lambda t: f"scene {t[0]} frame {t[1]}",
        progress=Progress(f"eval {split}", "frame", postfix=lambda r: {"AP": f"{r.ap:.1f}"},
                          enabled=progress),
        executor=executor,
    )
    return EvalReport(
        dataset=str(dataset.root),
        dump=str(dump_root),
        camera=dataset.camera,
        split=split,
        settings=settings,
        frames=tuple(frames),
        splits=dataset.splits(),
        expected=expected,
        missing_ground_truth=tuple(missing),
    )


def _frames_to_score(dataset: GraspNetDataset, split: str, scene_ids: Sequence[int] | None,
                     pose_source: PoseSource, allow_missing: bool
                     ) -> tuple[list[tuple[int, int]], dict[int, int], list[tuple[int, int]]]:
    """:func:`frame_inventory` of the scenes to evaluate, refused when frames lack their ground truth
    (unless ``allow_missing``: a warning) or no frame is left; ``(present, expected, missing)``."""
    scenes = _scenes_to_evaluate(dataset, split, scene_ids)
    tasks, expected, missing = frame_inventory(dataset, scenes, pose_source)
    total = sum(expected.values())
    if missing:
        what = "meta/NNNN.mat" if pose_source == "meta" else "annotations/NNNN.xml"
        text = (f"{dataset.root}: {len(missing)} of the {total} frames of split {split!r} have no ground "
                f"truth ({what}) on disk: {_describe_missing(missing, expected)}")
        if not allow_missing:
            raise MissingFramesError(
                f"{text}. Was the dataset's job interrupted? Finish it (edgegrasp synth resumes), or pass "
                "--allow-missing (allow_missing=True) to score only the frames present"
            )
        log.warning("%s; scoring the %d frames present (allow_missing)", text, len(tasks))
    if not tasks:
        raise MissingFramesError(f"{dataset.root}: split {split!r} has no frame with ground truth to "
                                 f"evaluate ({total} expected)")
    return tasks, expected, missing


def format_table(report: EvalReport) -> str:
    """Rows per split: frames scored and expected, AP, AP0.8, AP0.4 (percent), like the paper's Table I."""
    title = "edge-only AP" if report.settings.edge_px is not None else "AP"
    lines = [f"{'split':<14}{'frames':>8}{'of':>6}{title:>14}{'AP0.8':>9}{'AP0.4':>9}"]
    for name, scenes in report.split_scenes().items():
        s = report.summary(scenes)
        lines.append(f"{name:<14}{s.num_frames:>8d}{report.expected_frames(scenes):>6d}"
                     f"{s.ap:>14.2f}{s.ap08:>9.2f}{s.ap04:>9.2f}")
    lines.append(f"scored {report.scored_frames()} of the {report.expected_frames()} frames of split "
                 f"{report.split!r}")
    if report.missing_ground_truth:
        lines.append(f"({len(report.missing_ground_truth)} frame(s) have no ground truth in the dataset and "
                     "were left out: --allow-missing; see missing_ground_truth in the JSON)")
    missing = sum(f.status == "missing" for f in report.frames)
    if missing:
        lines.append(f"({missing} frame(s) had no dump file and count as zero)")
    return "\n".join(lines)
