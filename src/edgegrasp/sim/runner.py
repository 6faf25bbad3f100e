"""Every scene of a split: load, run the episode, write ``OUT/scenes/scene_XXXX.json``, then the reports.

Resumable per scene: a scene whose JSON exists is read back, not rerun; ``OUT/settings.json`` records the
settings, and a rerun into the same folder with other settings is refused. Deterministic given the seed:
scene ``s`` renders attempt ``k`` with the seed sequence ``[seed, s, k]`` and draws a ``random`` order
from ``[seed, s, ORDER_STREAM]``; the physics is deterministic.
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import DatasetError, InputError
from edgegrasp.grasp.collision import COLLISION_VOXEL_SIZE
from edgegrasp.predict.config import SETTINGS_ADDED, without_target_settings
from edgegrasp.runtime import Executor, Progress, run_items
from edgegrasp.sim.episode import EpisodeConfig, EpisodeResult, image_path, play, run_episode
from edgegrasp.sim.errors import MissingModelsError, TargetNotInSceneError
from edgegrasp.sim.execution_labels import LabellingEpisode, labels_file
from edgegrasp.sim.predictors import Predictor
from edgegrasp.sim.report import attempt_picture, write_reports
from edgegrasp.sim.world import SceneSpec, SimWorld, WorldConfig, load_scene_spec
from edgegrasp.utils.atomic import write_text_atomic
from edgegrasp.utils.outputs import check_output_dir, output_errors

log = logging.getLogger(__name__)

RANDOM_ORDER = "random"
"""``--order random``: every object of the scene, in a seeded random order."""
ORDER_STREAM = 7
"""Seed stream of the random target orders."""
SETTINGS_FILE = "settings.json"
CACHE_DIR = "cache"
"""Under the output folder: V-HACD decompositions made for datasets without ``synth``'s."""


@dataclass(frozen=True)
class RunSettings:
    """One ``simgrasp`` run.

    Attributes:
        dataset: dataset root (GraspNet-1Billion layout with ``models/``).
        scene_ids: the scenes, in order.
        out: output folder.
        predictor: the predictor's name and provenance (checkpoint, ...), recorded in the outputs.
        order: None = clutter removal; ``random`` or a list of object ids / names = ordered grasping.
        camera: camera folder.
        seed: master seed.
        episode, world: limits, physics, gripper.
        images: write each attempt's picture and the contact sheet.
        progress: tqdm bars.
    """

    dataset: Path
    scene_ids: tuple[int, ...]
    out: Path
    predictor: dict
    order: tuple[str, ...] | None = None
    camera: str = "realsense"
    seed: int = 0
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    images: bool = True
    progress: bool = True

    def record(self) -> dict:
        """What a resumed run must share (JSON-ready)."""
        data = asdict(self)
        for key in ("out", "progress"):
            data.pop(key)
        data["dataset"] = str(Path(self.dataset).resolve())
        return json.loads(json.dumps(data, default=str))


def parse_order(text: str | None) -> tuple[str, ...] | None:
    """``--order`` text → None (no ordering), ``("random",)`` or the comma-separated entries."""
    if text is None:
        return None
    entries = tuple(e.strip() for e in text.split(",") if e.strip())
    if not entries:
        raise InputError("--order: give object ids or names separated by commas, or 'random'")
    if RANDOM_ORDER in entries and len(entries) > 1:
        raise InputError("--order: 'random' cannot be combined with other entries")
    return entries


def resolve_targets(order: tuple[str, ...], spec: SceneSpec, seed: int) -> tuple[int, ...]:
    """The scene's target ids for ``order``.

    Raises:
        TargetNotInSceneError: an id or name is not an object of the scene (the message lists them).
    """
    if order == (RANDOM_ORDER,):
        rng = np.random.default_rng([seed, spec.scene_id, ORDER_STREAM])
        return tuple(int(i) for i in rng.permutation(np.array(spec.object_ids)))
    by_name = {name.lower(): i for i, name in spec.names.items()}
    out = []
    for entry in order:
        obj_id = int(entry) if entry.lstrip("-").isdigit() else by_name.get(entry.lower())
        if obj_id is None or obj_id not in spec.object_ids:
            known = ", ".join(f"{i} ({spec.names[i]})" for i in spec.object_ids)
            raise TargetNotInSceneError(
                f"--order: {entry!r} is not an object of scene {spec.scene_id}; it holds {known}"
            )
        out.append(obj_id)
    return tuple(out)


def check_dataset(dataset: GraspNetDataset, scene_ids: tuple[int, ...]) -> None:
    """Fail early: no ``models/`` folder, or scenes that are not on disk."""
    root = Path(dataset.root)
    if not (root / "models").is_dir():
        raise MissingModelsError(
            f"{root / 'models'}: no models folder; simgrasp needs each object's mesh "
            "(models/NNN/textured.obj)"
        )
    if not scene_ids:
        raise InputError("simgrasp: no scenes to run")
    on_disk = set(dataset.scenes_on_disk())
    missing = [i for i in scene_ids if i not in on_disk]
    if missing:
        raise DatasetError(f"{dataset.layout.scenes_dir}: scene(s) {missing[:5]} not found")


EPISODE_FIELDS_ADDED = {"max_approach_deg": None, "check_executed_opening": False, "collision_clearance": 0.0,
                        "collision_voxel_size": COLLISION_VOXEL_SIZE, "collision_fallback": "first",
                        "max_contact_angle_deg": None, "occlusion_depth": 0.0, "vertical_within_deg": None,
                        "square_within_deg": None, "stability_model": None, "label_candidates": 0,
                        "table_margin": None, "exact_candidates": 50,
                        "lift_turn_within_deg": None, "centre_max_shift": None,
                        "centre_across_view_deg": None, "open_extra": None}
"""Episode settings added after runs were recorded, with the value those runs had (they resume as it)."""


PREDICTOR_SETTINGS_KEY = "settings"
"""Entry of a model predictor's record holding its ``PredictorConfig`` (``predict.config.grasp_settings``)."""


def _old_predictor_record(old: dict, new: dict, out: Path) -> dict:
    """``old`` (a stored predictor record) as it compares with ``new``: settings added since filled in with
    their old values; a record older than the settings entry takes ``new``'s (not known; logged)."""
    if PREDICTOR_SETTINGS_KEY not in new:
        return old
    if PREDICTOR_SETTINGS_KEY not in old:
        log.warning("%s: recorded before simgrasp recorded the predictor's settings; resuming with today's "
                    "(make sure they are the run's)", out)
        return {**old, PREDICTOR_SETTINGS_KEY: new[PREDICTOR_SETTINGS_KEY]}
    return {**old, PREDICTOR_SETTINGS_KEY: {**SETTINGS_ADDED, **old[PREDICTOR_SETTINGS_KEY]}}


def _without_target_settings(record: dict) -> dict:
    """A run record whose predictor settings leave out those that only targets feel (``TARGET_SETTINGS``)."""
    predictor = record["predictor"]
    if not isinstance(predictor.get(PREDICTOR_SETTINGS_KEY), dict):
        return record
    settings = without_target_settings(predictor[PREDICTOR_SETTINGS_KEY])
    return {**record, "predictor": {**predictor, PREDICTOR_SETTINGS_KEY: settings}}


def _check_settings(out: Path, record: dict) -> None:
    path = out / SETTINGS_FILE
    if path.is_file():
        old = json.loads(path.read_text())
        if isinstance(old.get("episode"), dict):
            old["episode"] = {**EPISODE_FIELDS_ADDED, **old["episode"]}
        if isinstance(old.get("predictor"), dict) and isinstance(record.get("predictor"), dict):
            old["predictor"] = _old_predictor_record(old["predictor"], record["predictor"], out)
            if record.get("order") is None:  # clutter removal: no frame has a target
                old, record = _without_target_settings(old), _without_target_settings(record)
        if old != record:
            changed = sorted(k for k in set(old) | set(record) if old.get(k) != record.get(k))
            raise InputError(
                f"{out} holds a simgrasp run with other settings ({', '.join(changed)}); "
                "use another --out or delete it"
            )
    else:
        write_text_atomic(path, json.dumps(record, indent=1))


def scene_file(out: Path, scene_id: int) -> Path:
    return Path(out) / "scenes" / f"scene_{scene_id:04d}.json"


class _Pictures:
    """The episode's ``on_attempt``: saves each attempt's picture, ticks the attempt bar."""

    def __init__(self, out: Path, scene_id: int, enabled: bool, bar) -> None:
        self.out, self.scene_id, self.enabled, self.bar = out, scene_id, enabled, bar

    def __call__(self, index, observation, choice, outcome) -> str:
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(outcome.reason)
        if not self.enabled:
            return ""
        rel = image_path(self.scene_id, index)
        (self.out / rel).parent.mkdir(parents=True, exist_ok=True)
        attempt_picture(observation, choice, outcome, f"scene {self.scene_id} #{index}").save(self.out / rel)
        return str(rel)


def run_scene(
    settings: RunSettings,
    dataset: GraspNetDataset,
    predictor: Predictor,
    scene_id: int,
    targets: tuple[int, ...] | None,
    bar=None,
) -> EpisodeResult:
    """Load one scene, run its episode, write its JSON."""
    spec = load_scene_spec(dataset, scene_id)
    out = Path(settings.out)
    with SimWorld(spec, settings.world, out / CACHE_DIR) as world:
        seed, pictures = _scene_seed(settings.seed, scene_id), _Pictures(out, scene_id, settings.images, bar)
        if settings.episode.label_candidates:  # the labels first: a scene with its JSON is finished
            episode = LabellingEpisode(world, predictor, settings.episode, seed, pictures)
            result = play(episode, targets)
            episode.labels.save(labels_file(out, scene_id))
        else:
            result = run_episode(world, predictor, settings.episode, seed=seed, targets=targets,
                                 on_attempt=pictures)
    write_text_atomic(scene_file(out, scene_id), json.dumps(result.to_dict(), indent=1))
    return result


def _scene_seed(seed: int, scene_id: int) -> int:
    return int(np.random.SeedSequence([seed, scene_id]).generate_state(1)[0])


def run_simgrasp(settings: RunSettings, predictor: Predictor, executor: str | Executor = "local"
                 ) -> tuple[list[EpisodeResult], dict[str, Path]]:
    """Run (or resume) every scene, then write the reports. Returns the results and the report paths.

    ``executor="ray"`` (or an ``edgegrasp.runtime.Executor``) runs every scene as a Ray task (the
    predictor shipped to each Ray worker; the same scene files).

    Raises:
        MissingModelsError: the dataset has no meshes.
        TargetNotInSceneError: an ``order`` entry is not in one of the scenes (checked before any run).
        InputError: the output folder holds a run with other settings.
        OutputError: ``--out`` is a file, under a file or read-only, or a write fails.
    """
    out = check_output_dir(settings.out, "--out")
    dataset = GraspNetDataset(settings.dataset, settings.camera)
    check_dataset(dataset, settings.scene_ids)
    targets = {}
    if settings.order is not None:
        for scene_id in settings.scene_ids:
            targets[scene_id] = resolve_targets(
                settings.order, load_scene_spec(dataset, scene_id), settings.seed
            )
    with output_errors(out):  # read-only, a file in the way, disk full: one named error
        return _run_scenes(settings, dataset, predictor, targets, out, executor)


def _run_scenes(
    settings: RunSettings, dataset: GraspNetDataset, predictor: Predictor, targets: dict, out: Path,
    executor: str | Executor = "local",
) -> tuple[list[EpisodeResult], dict[str, Path]]:
    from tqdm import tqdm

    out.mkdir(parents=True, exist_ok=True)
    _check_settings(out, settings.record())

    def scene(scene_id: int) -> EpisodeResult:  # a finished scene is read back, not rerun
        path = scene_file(out, scene_id)
        if path.is_file():
            return EpisodeResult.from_dict(json.loads(path.read_text()))
        with tqdm(
            desc=f"scene {scene_id} attempts", unit="attempt", leave=False, disable=not settings.progress
        ) as bar:
            return run_scene(settings, dataset, predictor, scene_id, targets.get(scene_id), bar)

    results = run_items(scene, settings.scene_ids, label=lambda s: f"scene {s}", progress=Progress(
        "scenes", "scene", postfix=lambda r: f"SR {r.success_rate:.0%} CR {r.completion_rate:.0%}",
        enabled=settings.progress), executor=executor)
    header = {
        "predictor": settings.predictor.get("name", "?"),
        "mode": "clutter" if settings.order is None else "ordered",
        "dataset": str(settings.dataset),
        "camera": settings.camera,
        "scenes": ",".join(map(str, settings.scene_ids)),
        "order": ",".join(settings.order or ()) or None,
        "seed": settings.seed,
        **{k: v for k, v in settings.predictor.items() if k not in ("name", PREDICTOR_SETTINGS_KEY)},
    }
    return results, write_reports(out, results, header)
