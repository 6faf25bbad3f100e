"""The synthetic data pipeline: objects → labels → scenes → views, in GraspNet-1Billion's layout.

Stages and work items:

1. **library** (main process, cheap): choose and validate the objects (``synth.objects``);
   ``object_library.json`` lists them and every skipped source with its reason.
2. **object items** (one per object, parallel): ``models/NNN/{nontextured.ply, textured.obj,
   textured.sdf}``, then ``grasp_label/NNN_labels.npz`` (written last: its presence marks the item done).
3. **scene items** (one per scene, parallel): drop and settle, ``object_id_list.txt``, camera files,
   ``collision_label/scene_XXXX/collision_labels.npz``, every view's rgb/depth/label/meta/annotation,
   then a done marker ``.synth/scenes/scene_XXXX.json`` with the item's timings.

Everything is seeded (a scene's objects, drop, cameras and noise depend only on the master seed and the
scene id), so ``--scene-range`` shards on different machines write disjoint scenes of the same dataset.
Every file is written atomically and items already complete are skipped, so a killed run loses at most
the items in flight; a rerun with a different config in the same folder is refused.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from edgegrasp.data.grasp_labels import read_grasp_labels
from edgegrasp.data.graspnet_writer import GraspNetWriter
from edgegrasp.errors import InputError
from edgegrasp.geometry.rotations import invert_transform
from edgegrasp.labels.antipodal import label_object
from edgegrasp.labels.collision_labels import scene_collision_labels
from edgegrasp.labels.eval_points import voxel_average
from edgegrasp.synth.appearance import (
    PLAIN_TABLE_RGBA,
    apply_image_pipeline,
    draw_image,
    draw_light,
    draw_object_texture,
    draw_table_texture,
)
from edgegrasp.synth.depth_noise import add_depth_noise
from edgegrasp.synth.fixtures import sample_fixtures
from edgegrasp.synth.objects import LibraryEntry, build_library, clean_mesh, dense_mesh
from edgegrasp.synth.presets import SPLIT_OBJECTS, SynthConfig
from edgegrasp.synth.render import GRASPNET_REALSENSE, RenderLook, SceneRenderer, sample_camera_poses
from edgegrasp.synth.scene import drop_and_settle, physics_object_for
from edgegrasp.synth.sdf import signed_distance_grid
from edgegrasp.synth.visual_mesh import RenderMesh, write_render_mesh
from edgegrasp.utils.atomic import write_text_atomic

log = logging.getLogger(__name__)

STATE_DIR = ".synth"
"""Folder under the dataset root for the config, caches and done markers (not part of GraspNet's layout)."""
LIBRARY_FILE = "object_library.json"
MAX_DROP_ATTEMPTS = 3
"""Re-drops (new seed) of a scene whose objects all left the table."""
DEPTH_UNITS_PER_M = 1000.0
"""uint16 depth PNG units per metre (GraspNet ``factor_depth``)."""
MAX_DEPTH_UNITS = np.iinfo(np.uint16).max
# seed streams: independent generators per purpose, all derived from the master seed
_STREAM_SCENE_OBJECTS, _STREAM_DROP, _STREAM_CAMERAS, _STREAM_VIEW = 1, 2, 3, 4
_STREAM_SCENE_LOOK, _STREAM_VIEW_LOOK = (
    5,
    6,
)  # appearance: separate streams, so plain datasets stay as they were


@dataclass(frozen=True)
class ScenePlan:
    """Which objects a scene holds (before physics removes any that fall off)."""

    scene_id: int
    split: str
    object_ids: tuple[int, ...]


@dataclass(frozen=True)
class SynthSummary:
    """What a run did: items made and skipped, and wall time per stage, s."""

    objects_made: int
    objects_skipped: int
    scenes_made: int
    scenes_skipped: int
    object_time_s: float
    scene_time_s: float


def state_dir(root: Path) -> Path:
    return Path(root) / STATE_DIR


def plan_scenes(config: SynthConfig, library: list[LibraryEntry]) -> list[ScenePlan]:
    """Every scene's split and objects, drawn from its split's object pool with a per-scene seed."""
    pools = {s: [e.obj_id for e in library if e.split == s] for s in ("seen", "similar", "novel")}
    plans = []
    for split, ids in config.scenes.split_ranges().items():
        pool = pools[SPLIT_OBJECTS[split]]
        if len(ids) and not pool:
            raise InputError(
                f"{len(ids)} {split} scenes requested but the library has no {SPLIT_OBJECTS[split]} objects"
            )
        for scene_id in ids:
            rng = np.random.default_rng([config.seed, _STREAM_SCENE_OBJECTS, scene_id])
            lo, hi = config.objects_per_scene
            n = min(int(rng.integers(lo, hi + 1)), len(pool))
            chosen = sorted(int(i) for i in rng.choice(pool, size=n, replace=False))
            plans.append(ScenePlan(scene_id, split, tuple(chosen)))
    return plans


def object_complete(writer: GraspNetWriter, obj_id: int) -> bool:
    layout = writer.layout
    return all(
        p.is_file()
        for p in (
            layout.model_ply(obj_id),
            layout.model_obj(obj_id),
            layout.model_sdf(obj_id),
            layout.grasp_label(obj_id),
        )
    )


def object_marker(root: Path, obj_id: int) -> Path:
    """Timings of a finished object item (informational; completeness is judged by the files)."""
    return state_dir(root) / "objects" / f"{obj_id:03d}.json"


def scene_marker(root: Path, scene_id: int) -> Path:
    return state_dir(root) / "scenes" / f"scene_{scene_id:04d}.json"


def make_object(root: str, camera: str, config: SynthConfig, entry: LibraryEntry) -> dict:
    """Object item: models/NNN files and grasp labels. Returns timings (s) and label counts."""
    t0 = time.perf_counter()
    writer = GraspNetWriter(root, camera)
    clean = clean_mesh(entry.source)
    dense = dense_mesh(clean.mesh)
    writer.write_model(entry.obj_id, dense, textured=clean.mesh)
    t_model = time.perf_counter()
    sdf = signed_distance_grid(clean.mesh, seed=config.seed + entry.obj_id)
    writer.write_sdf(entry.obj_id, sdf.values, sdf.origin, sdf.voxel_size)
    physics_object_for(
        clean, entry.obj_id, writer.layout.model_obj(entry.obj_id), state_dir(Path(root)) / "vhacd"
    )
    t_sdf = time.perf_counter()
    eval_points = voxel_average(np.asarray(dense.vertices))
    labels = label_object(clean.mesh, eval_points, config.labels, seed=config.seed + entry.obj_id)
    t_label = time.perf_counter()
    writer.write_grasp_label(entry.obj_id, labels.points, labels.offsets, labels.scores, labels.collision)
    t_end = time.perf_counter()
    timings = {
        "obj_id": entry.obj_id,
        "name": entry.source.name,
        "points": int(len(labels.points)),
        "good": int(labels.good.sum()),
        "model_s": t_model - t0,
        "sdf_physics_s": t_sdf - t_model,
        "label_s": t_label - t_sdf,
        "write_s": t_end - t_label,
    }
    write_text_atomic(object_marker(Path(root), entry.obj_id), json.dumps(timings, indent=1))
    return timings


def render_mesh_path(root: Path, obj_id: int) -> Path:
    """The object's render mesh with UVs (``synth.visual_mesh``), made on first use."""
    return state_dir(root) / "visual" / f"{obj_id:03d}.obj"


def make_scene(
    root: str, camera: str, config: SynthConfig, library: list[LibraryEntry], plan: ScenePlan
) -> dict:
    """Scene item: physics, scene files, collision labels and all views. Returns timings (s)."""
    t0 = time.perf_counter()
    root_path = Path(root)
    writer = GraspNetWriter(root, camera)
    look_cfg = config.appearance
    by_id = {e.obj_id: e for e in library}
    cleans = {i: clean_mesh(by_id[i].source) for i in plan.object_ids}
    physics = {
        i: physics_object_for(c, i, writer.layout.model_obj(i), state_dir(root_path) / "vhacd")
        for i, c in cleans.items()
    }
    scene_rng = np.random.default_rng(_seed(config.seed, _STREAM_SCENE_LOOK, plan.scene_id))
    fixtures = sample_fixtures(scene_rng, look_cfg)
    settled, obj_ids, obj_poses = _settle(config, plan, physics, fixtures)
    t_physics = time.perf_counter()

    intrinsics = _scene_intrinsics(config, scene_rng)
    cams = sample_camera_poses(
        config.views,
        np.random.default_rng(_seed(config.seed, _STREAM_CAMERAS, plan.scene_id)),
        config.cameras,
    )  # (V, 4, 4) camera → table
    cam0_wrt_table = cams[0]
    camera_poses = invert_transform(cam0_wrt_table) @ cams
    camera_poses[0] = np.eye(4)
    writer.write_scene(plan.scene_id, obj_ids, intrinsics.matrix, camera_poses, cam0_wrt_table)

    parts = [cleans[i].mesh.copy().apply_transform(p) for i, p in zip(obj_ids, obj_poses)]
    fixture_mesh = fixtures.mesh()
    scene_mesh = trimesh.util.concatenate(parts + ([fixture_mesh] if fixture_mesh is not None else []))
    labels = [read_grasp_labels(writer.layout.grasp_label(i)) for i in obj_ids]
    collisions = scene_collision_labels(labels, obj_poses, scene_mesh, config=config.collision)
    writer.write_collision_label(plan.scene_id, collisions)
    t_collision = time.perf_counter()

    names = {i: by_id[i].source.name for i in obj_ids}
    meshes = {}
    for i in obj_ids:
        src = by_id[i].source
        if look_cfg.random or src.texture is not None:
            meshes[i] = write_or_reuse_render_mesh(root_path, i, cleans[i])
    render_look = RenderLook(
        meshes=meshes, fixtures=fixtures, textured_table=look_cfg.random, table_tiles=look_cfg.table.tiles
    )
    t_render = t_noise = t_look = 0.0
    with SceneRenderer([physics[i] for i in obj_ids], obj_poses, PLAIN_TABLE_RGBA, render_look) as renderer:
        for view, cam in enumerate(cams):
            rng = np.random.default_rng(_seed(config.seed, _STREAM_VIEW, plan.scene_id, view))
            t = time.perf_counter()
            light_draw = image_draw = view_rng = None
            if look_cfg.random:
                view_rng = np.random.default_rng(_seed(config.seed, _STREAM_VIEW_LOOK, plan.scene_id, view))
                if view == 0 or view_rng.uniform() < look_cfg.retexture_probability:
                    _retexture(renderer, view_rng, look_cfg, obj_ids, by_id)
                light_draw = draw_light(view_rng, look_cfg.light)
                image_draw = draw_image(view_rng, look_cfg.image)
            t_look += time.perf_counter() - t
            t = time.perf_counter()
            shot = renderer.render(cam, intrinsics, rng, config.light, light_draw=light_draw)
            t_render += time.perf_counter() - t
            t = time.perf_counter()
            depth = add_depth_noise(
                shot.depth, intrinsics, rng, config.noise, rgb=shot.rgb if look_cfg.random else None
            )
            t_noise += time.perf_counter() - t
            rgb = shot.rgb
            if image_draw is not None:
                t = time.perf_counter()
                rgb = apply_image_pipeline(shot.rgb, image_draw, view_rng)
                t_look += time.perf_counter() - t
            depth_units = np.clip(np.round(depth * DEPTH_UNITS_PER_M), 0, MAX_DEPTH_UNITS).astype(np.uint16)
            table_to_cam = invert_transform(cam)
            poses = {i: table_to_cam @ p for i, p in zip(obj_ids, obj_poses)}
            writer.write_frame(
                plan.scene_id,
                view,
                rgb,
                depth_units,
                shot.label,
                poses,
                intrinsics,
                DEPTH_UNITS_PER_M,
                object_names=names,
            )
    t_end = time.perf_counter()
    timings = {
        "scene_id": plan.scene_id,
        "split": plan.split,
        "objects": obj_ids,
        "dropped_off": sorted(set(plan.object_ids) - set(obj_ids)),
        "bin": fixtures.is_bin,
        "fixtures": [b.kind for b in fixtures.boxes],
        "physics_steps": settled.steps,
        "physics_s": t_physics - t0,
        "collision_s": t_collision - t_physics,
        "render_s": t_render,
        "noise_s": t_noise,
        "appearance_s": t_look,
        "views_total_s": t_end - t_collision,
        "total_s": t_end - t0,
        "collision_free_grasps": int(sum((~c).sum() for c in collisions)),
    }
    write_text_atomic(scene_marker(root_path, plan.scene_id), json.dumps(timings, indent=1))
    return timings


def _settle(config: SynthConfig, plan: ScenePlan, physics: dict, fixtures):
    """Drop (re-drop with new seeds when every object fell off); (settled, ids sorted, (K, 4, 4) poses)."""
    for attempt in range(MAX_DROP_ATTEMPTS):
        settled = drop_and_settle(
            [physics[i] for i in plan.object_ids],
            seed=_seed(config.seed, _STREAM_DROP, plan.scene_id, attempt),
            config=config.physics,
            static_boxes=fixtures.boxes,
        )
        if settled.object_ids:
            break
    else:
        raise InputError(f"scene {plan.scene_id}: every object left the table in {MAX_DROP_ATTEMPTS} drops")
    order = np.argsort(settled.object_ids)
    return settled, [settled.object_ids[k] for k in order], settled.poses[order]  # model → table


def _scene_intrinsics(config: SynthConfig, rng: np.random.Generator):
    """The preset's camera scaled to the image size, with the per-scene jitter of random appearance."""
    base = GRASPNET_REALSENSE.scaled(config.width, config.height)
    if not config.appearance.random:
        return base
    cam = config.appearance.camera
    f = rng.uniform(*cam.focal_scale)
    du, dv = rng.uniform(-cam.principal_jitter, cam.principal_jitter, 2) * (base.width, base.height)
    return type(base)(base.fx * f, base.fy * f, base.cx + du, base.cy + dv, base.width, base.height)


def _retexture(renderer: SceneRenderer, rng: np.random.Generator, look_cfg, obj_ids, by_id) -> None:
    """A new table texture and a new texture (or its own) for every object."""
    renderer.set_table_texture(draw_table_texture(rng, look_cfg))
    for i in obj_ids:
        src = by_id[i].source
        label_like = src.family == "blocky" or any(k in src.name.lower() for k in ("box", "can", "bottle"))
        tex = draw_object_texture(
            rng, look_cfg, "blocky" if label_like else src.family, src.texture is not None
        )
        renderer.set_object_texture(i, tex)


def write_or_reuse_render_mesh(root: Path, obj_id: int, clean) -> RenderMesh:
    """The object's render mesh (``.synth/visual/NNN.obj``), written by the first scene that needs it."""
    path = render_mesh_path(root, obj_id)
    if path.is_file():
        atlas = path.with_name(path.stem + "_atlas.png")
        if atlas.is_file():
            return RenderMesh(str(path), str(atlas))
        src = clean.source
        return RenderMesh(str(path), src.texture if (src.has_uv and not src.compound) else None)
    return write_render_mesh(clean, path)


def _seed(*parts: int) -> list[int]:
    return [int(p) for p in parts]


def _check_config(root: Path, config: SynthConfig) -> None:
    """Write ``.synth/config.json``, or refuse when the folder holds a dataset made with another config."""
    path = state_dir(root) / "config.json"
    text = json.dumps(config.to_dict(), indent=1, sort_keys=True, default=list)
    if path.is_file():
        stored = _with_defaults(
            json.loads(path.read_text()), json.loads(json.dumps(SynthConfig().to_dict(), default=list))
        )
        if stored != json.loads(text):
            raise InputError(
                f"{root} already holds a synthetic dataset made with a different configuration ({path}); "
                "use a new OUT_DIR, or the same preset and options to resume it"
            )
        return
    write_text_atomic(path, text)


def _with_defaults(stored: dict, defaults: dict) -> dict:
    """``stored`` with the keys it lacks taken from ``defaults`` (recursively): a dataset written before a
    config field existed was made with that field's default."""
    out = dict(stored)
    for key, value in defaults.items():
        if key not in out:
            out[key] = value
        elif isinstance(value, dict) and isinstance(out[key], dict):
            out[key] = _with_defaults(out[key], value)
    return out


def _write_library(root: Path, library: list[LibraryEntry], skipped: list[str]) -> None:
    data = {
        "objects": [{"obj_id": e.obj_id, "split": e.split, **asdict(e.source)} for e in library],
        "skipped": skipped,
    }
    write_text_atomic(root / LIBRARY_FILE, json.dumps(data, indent=1))


def _run_items(fn, items: list[tuple], workers: int, desc: str, unit: str, progress: bool) -> list[dict]:
    """Run ``fn(*item)`` for every item, in-process (workers ≤ 1) or in a spawn process pool; tqdm bar."""
    from tqdm import tqdm

    results = []
    bar = tqdm(total=len(items), desc=desc, unit=unit, disable=not progress, smoothing=0.1)
    try:
        if workers <= 1:
            for item in items:
                results.append(fn(*item))
                bar.update(1)
        else:
            with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
                futures = [pool.submit(fn, *item) for item in items]
                for fut in as_completed(futures):
                    results.append(fut.result())
                    bar.update(1)
    finally:
        bar.close()
    return results


def run_synth(
    out_dir: str | Path,
    config: SynthConfig,
    scene_range: tuple[int, int] | None = None,
    workers: int = 1,
    progress: bool = True,
) -> SynthSummary:
    """Generate (or resume) a synthetic dataset.

    Args:
        out_dir: dataset root.
        config: the recipe.
        scene_range: ``[A, B)`` scene ids to make (a shard); objects are made for those scenes only.
            None = every scene and every library object.
        workers: processes.
        progress: show tqdm bars.
    Returns:
        ``SynthSummary``.
    """
    root = Path(out_dir)
    root.mkdir(parents=True, exist_ok=True)
    _check_config(root, config)
    writer = GraspNetWriter(root, config.camera)
    library, skipped = build_library(config.library, config.seed)
    _write_library(root, library, skipped)
    plans = plan_scenes(config, library)
    writer.write_splits({name: list(r) for name, r in config.scenes.split_ranges().items() if len(r)})
    if scene_range is not None:
        a, b = scene_range
        plans = [p for p in plans if a <= p.scene_id < b]
        needed = sorted({i for p in plans for i in p.object_ids})
    else:
        needed = [e.obj_id for e in library]
    by_id = {e.obj_id: e for e in library}

    t0 = time.perf_counter()
    todo_obj = [i for i in needed if not object_complete(writer, i)]
    obj_results = _run_items(
        make_object,
        [(str(root), config.camera, config, by_id[i]) for i in todo_obj],
        workers,
        "objects",
        "obj",
        progress,
    )
    t1 = time.perf_counter()
    todo_scenes = [p for p in plans if not scene_marker(root, p.scene_id).is_file()]
    scene_results = _run_items(
        make_scene,
        [(str(root), config.camera, config, library, p) for p in todo_scenes],
        workers,
        "scenes",
        "scene",
        progress,
    )
    t2 = time.perf_counter()
    _append_timings(root, obj_results, scene_results, t1 - t0, t2 - t1, workers)
    return SynthSummary(
        len(obj_results),
        len(needed) - len(todo_obj),
        len(scene_results),
        len(plans) - len(todo_scenes),
        t1 - t0,
        t2 - t1,
    )


def _append_timings(
    root: Path, objects: list[dict], scenes: list[dict], t_obj: float, t_scene: float, workers: int
) -> None:
    """Record this run's per-item timings in ``.synth/runs/<time>_<pid>.json`` (one file per run, so
    shards running at the same time never overwrite each other)."""
    import os

    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = state_dir(root) / "runs" / f"{stamp}_{os.getpid()}.json"
    data = {
        "time": stamp,
        "workers": workers,
        "objects_wall_s": t_obj,
        "scenes_wall_s": t_scene,
        "objects": objects,
        "scenes": scenes,
    }
    write_text_atomic(path, json.dumps(data, indent=1))
