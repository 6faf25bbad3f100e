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
import os
import shutil
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path

import numpy as np
import trimesh

from edgegrasp.data.grasp_labels import read_grasp_labels
from edgegrasp.data.graspnet_writer import GraspNetWriter
from edgegrasp.errors import EdgeGraspError, InputError
from edgegrasp.geometry.rotations import invert_transform
from edgegrasp.labels.antipodal import label_object
from edgegrasp.labels.collision_labels import scene_collision_labels
from edgegrasp.labels.eval_points import voxel_average
from edgegrasp.runtime import Executor, ItemError, ItemErrors, Progress, run_items
from edgegrasp.synth.appearance import (
    FIXTURE_FIELDS_ADDED_OFF,
    PLAIN_TABLE_RGBA,
    apply_image_pipeline,
    draw_image,
    draw_light,
    draw_object_texture,
    draw_table_texture,
)
from edgegrasp.synth.depth_noise import add_depth_noise
from edgegrasp.synth.fixtures import FIXTURES_FILE, SceneFixtures, sample_fixtures, write_scene_fixtures
from edgegrasp.synth.objects import LibraryEntry, MeshReport, build_library, clean_mesh, dense_mesh
from edgegrasp.synth.png import write_rgb_fast
from edgegrasp.synth.presets import SPLIT_OBJECTS, SynthConfig
from edgegrasp.synth.render import GRASPNET_REALSENSE, RenderLook, SceneRenderer, sample_camera_poses
from edgegrasp.synth.scene import VHACD_TMP_SUFFIX, drop_and_settle, physics_object_for
from edgegrasp.synth.sdf import signed_distance_grid
from edgegrasp.synth.visual_mesh import RenderMesh, render_texture, write_render_mesh
from edgegrasp.utils.atomic import write_text_atomic
from edgegrasp.utils.outputs import check_output_dir, output_errors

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
    """What a run did: items made and skipped, wall time per stage (s), the fate of every user mesh."""

    objects_made: int
    objects_skipped: int
    scenes_made: int
    scenes_skipped: int
    object_time_s: float
    scene_time_s: float
    meshes: tuple[MeshReport, ...] = ()
    """One row per user / household mesh: used, repaired or skipped, and why."""
    warnings: tuple[str, ...] = ()
    """Things the user should know (no test scenes, objects without a good label grasp)."""


def state_dir(root: Path) -> Path:
    return Path(root) / STATE_DIR


def plan_scenes(config: SynthConfig, library: list[LibraryEntry]) -> list[ScenePlan]:
    """Every scene's split and objects, drawn from its split's object pool with a per-scene seed."""
    pools = {s: [e.obj_id for e in library if e.split == s] for s in ("seen", "similar", "novel")}
    plans = []
    for split, ids in config.scenes.split_ranges().items():
        pool = pools[SPLIT_OBJECTS[split]]
        if len(ids) and not pool:
            kind = SPLIT_OBJECTS[split]
            raise InputError(
                f"{len(ids)} {split} scenes requested but the library has no {kind} objects (with "
                f"--mesh-dir, put {kind} meshes in its {kind}/ subfolder, or use a preset or --scenes "
                "without such scenes)"
            )
        plans += [plan_scene(config, pool, scene_id, split) for scene_id in ids]
    return plans


def plan_scene(config: SynthConfig, pool: list[int], scene_id: int, split: str) -> ScenePlan:
    """One scene's objects: ``objects_per_scene`` of ``pool``, drawn with the scene's own seed."""
    rng = np.random.default_rng([config.seed, _STREAM_SCENE_OBJECTS, scene_id])
    lo, hi = config.objects_per_scene
    n = min(int(rng.integers(lo, hi + 1)), len(pool))
    chosen = sorted(int(i) for i in rng.choice(pool, size=n, replace=False))
    return ScenePlan(scene_id, split, tuple(chosen))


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


@dataclass
class _SettledScene:
    """A plan's objects cleaned, made physical and settled, with the scene's look stream after its first
    draw (the fixtures): what :func:`make_scene` and :func:`render_scene_frames` both start from."""

    writer: GraspNetWriter
    by_id: dict
    cleans: dict
    physics: dict
    scene_rng: np.random.Generator
    fixtures: list
    settled: object
    obj_ids: list
    obj_poses: object


def _settle_scene(root: str, camera: str, config: SynthConfig, library: list[LibraryEntry],
                  plan: ScenePlan) -> _SettledScene:
    writer = GraspNetWriter(root, camera)
    by_id = {e.obj_id: e for e in library}
    cleans = {i: clean_mesh(by_id[i].source) for i in plan.object_ids}
    physics = {
        i: physics_object_for(c, i, writer.layout.model_obj(i), state_dir(Path(root)) / "vhacd")
        for i, c in cleans.items()
    }
    scene_rng = np.random.default_rng(_seed(config.seed, _STREAM_SCENE_LOOK, plan.scene_id))
    fixtures = sample_fixtures(scene_rng, config.appearance)  # the stream's first draw: scene_fixtures
    settled, obj_ids, obj_poses = _settle(config, plan, physics, fixtures)
    return _SettledScene(writer, by_id, cleans, physics, scene_rng, fixtures, settled, obj_ids, obj_poses)


def make_scene(
    root: str, camera: str, config: SynthConfig, library: list[LibraryEntry], plan: ScenePlan
) -> dict:
    """Scene item: physics, scene files, collision labels and all views. Returns timings (s)."""
    t0 = time.perf_counter()
    root_path = Path(root)
    s = _settle_scene(root, camera, config, library, plan)
    writer, by_id, cleans, physics, scene_rng, fixtures = (s.writer, s.by_id, s.cleans, s.physics,
                                                           s.scene_rng, s.fixtures)
    settled, obj_ids, obj_poses = s.settled, s.obj_ids, s.obj_poses
    t_physics = time.perf_counter()

    intrinsics = _scene_intrinsics(config, scene_rng)
    cams = _write_scene_cameras(writer, config, plan, obj_ids, intrinsics)
    collisions = _write_collision_labels(writer, config, plan, cleans, obj_ids, obj_poses, fixtures)
    t_collision = time.perf_counter()

    scene = _PosedScene(plan, obj_ids, obj_poses, by_id, fixtures)
    meshes = _render_meshes(root_path, config.appearance, scene, cleans)
    view_times = _render_views(writer, config, scene, physics, meshes, cams, intrinsics)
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
        **view_times,
        "views_total_s": t_end - t_collision,
        "total_s": t_end - t0,
        "collision_free_grasps": int(sum((~c).sum() for c in collisions)),
    }
    write_scene_fixtures(writer.layout.scene_dir(plan.scene_id), fixtures)  # what simgrasp replays
    write_text_atomic(scene_marker(root_path, plan.scene_id), json.dumps(timings, indent=1))
    return timings


@dataclass(frozen=True)
class RenderedFrame:
    """One rendered view of a settled scene, as ``synth`` would write it (no labels).

    Attributes:
        rgb: (H, W, 3) uint8 after the appearance pipeline.
        depth: (H, W) float32 noisy depth, metres (0 = no reading).
        label: (H, W) int32, 0 = background (table, fixtures), k = object k − 1 (GraspNet's label image).
        intrinsics: the view's camera.
    """

    rgb: np.ndarray
    depth: np.ndarray
    label: np.ndarray
    intrinsics: object


def make_object_model(root: str, camera: str, entry: LibraryEntry) -> dict:
    """The part of an object item that rendering needs: ``models/NNN/{nontextured.ply, textured.obj}``
    and the physics body (V-HACD cached in ``.synth/vhacd``); no SDF, no grasp labels. Idempotent."""
    t0 = time.perf_counter()
    writer = GraspNetWriter(root, camera)
    if not writer.layout.model_obj(entry.obj_id).is_file():
        clean = clean_mesh(entry.source)
        writer.write_model(entry.obj_id, dense_mesh(clean.mesh), textured=clean.mesh)
    else:
        clean = clean_mesh(entry.source)
    physics_object_for(
        clean, entry.obj_id, writer.layout.model_obj(entry.obj_id), state_dir(Path(root)) / "vhacd"
    )
    return {"obj_id": entry.obj_id, "model_s": time.perf_counter() - t0}


def render_scene_frames(
    root: str, camera: str, config: SynthConfig, library: list[LibraryEntry], plan: ScenePlan
) -> Iterator[RenderedFrame]:
    """Settle a scene and render its ``config.views`` views exactly as :func:`make_scene` does (same
    seeds, appearance, noise), without collision labels or files: the render-only path of image corpora
    (``edgegrasp pretrain-corpus``). Needs :func:`make_object_model` of the plan's objects first."""
    root_path = Path(root)
    s = _settle_scene(root, camera, config, library, plan)
    by_id, cleans, physics, scene_rng, fixtures = s.by_id, s.cleans, s.physics, s.scene_rng, s.fixtures
    obj_ids, obj_poses = s.obj_ids, s.obj_poses
    intrinsics = _scene_intrinsics(config, scene_rng)
    cam_rng = np.random.default_rng(_seed(config.seed, _STREAM_CAMERAS, plan.scene_id))
    cams = sample_camera_poses(config.views, cam_rng, config.cameras)
    scene = _PosedScene(plan, obj_ids, obj_poses, by_id, fixtures)
    meshes = _render_meshes(root_path, config.appearance, scene, cleans)
    look_cfg = config.appearance
    render_look = RenderLook(
        meshes=meshes, fixtures=fixtures, textured_table=look_cfg.random, table_tiles=look_cfg.table.tiles
    )
    times = {"render_s": 0.0, "noise_s": 0.0, "appearance_s": 0.0}
    with SceneRenderer([physics[i] for i in obj_ids], obj_poses, PLAIN_TABLE_RGBA, render_look) as renderer:
        for view, cam in enumerate(cams):
            rgb, depth, label = _render_view(renderer, config, scene, view, cam, intrinsics, times)
            yield RenderedFrame(rgb, depth.astype(np.float32), label, intrinsics)


@dataclass(frozen=True)
class _PosedScene:
    """A settled scene: the objects still on the table (ids sorted), their model → table poses, the
    library by id and the scene's fixtures."""

    plan: ScenePlan
    obj_ids: list[int]
    obj_poses: np.ndarray
    by_id: dict[int, LibraryEntry]
    fixtures: SceneFixtures


def _write_scene_cameras(
    writer: GraspNetWriter, config: SynthConfig, plan: ScenePlan, obj_ids: list[int], intrinsics
) -> np.ndarray:
    """Draw the scene's camera poses and write the scene files; returns the (V, 4, 4) camera → table."""
    cams = sample_camera_poses(
        config.views,
        np.random.default_rng(_seed(config.seed, _STREAM_CAMERAS, plan.scene_id)),
        config.cameras,
    )  # (V, 4, 4) camera → table
    cam0_wrt_table = cams[0]
    camera_poses = invert_transform(cam0_wrt_table) @ cams
    camera_poses[0] = np.eye(4)
    writer.write_scene(plan.scene_id, obj_ids, intrinsics.matrix, camera_poses, cam0_wrt_table)
    return cams


def _write_collision_labels(
    writer: GraspNetWriter,
    config: SynthConfig,
    plan: ScenePlan,
    cleans: dict,
    obj_ids: list[int],
    obj_poses: np.ndarray,
    fixtures: SceneFixtures,
) -> list[np.ndarray]:
    """Every object's label grasps against the posed scene (objects, table, fixtures), written; returned."""
    parts = [cleans[i].mesh.copy().apply_transform(p) for i, p in zip(obj_ids, obj_poses)]
    fixture_mesh = fixtures.mesh()
    scene_mesh = trimesh.util.concatenate(parts + ([fixture_mesh] if fixture_mesh is not None else []))
    labels = [read_grasp_labels(writer.layout.grasp_label(i)) for i in obj_ids]
    collisions = scene_collision_labels(labels, obj_poses, scene_mesh, config=config.collision)
    writer.write_collision_label(plan.scene_id, collisions)
    return collisions


def _render_meshes(root: Path, look_cfg, scene: _PosedScene, cleans: dict) -> dict[int, RenderMesh]:
    """Render meshes of the objects that need one (all in random appearance, textured ones always)."""
    meshes = {}
    for i in scene.obj_ids:
        if look_cfg.random or scene.by_id[i].source.texture is not None:
            meshes[i] = write_or_reuse_render_mesh(root, i, cleans[i])
    return meshes


def _render_views(
    writer: GraspNetWriter,
    config: SynthConfig,
    scene: _PosedScene,
    physics: dict,
    meshes: dict[int, RenderMesh],
    cams: np.ndarray,
    intrinsics,
) -> dict[str, float]:
    """Render, add noise to and write every view; returns the stage times (s)."""
    look_cfg = config.appearance
    render_look = RenderLook(
        meshes=meshes,
        fixtures=scene.fixtures,
        textured_table=look_cfg.random,
        table_tiles=look_cfg.table.tiles,
    )
    times = {"render_s": 0.0, "noise_s": 0.0, "appearance_s": 0.0}
    names = {i: scene.by_id[i].source.name for i in scene.obj_ids}
    bodies = [physics[i] for i in scene.obj_ids]
    with SceneRenderer(bodies, scene.obj_poses, PLAIN_TABLE_RGBA, render_look) as renderer:
        for view, cam in enumerate(cams):
            rgb, depth, label = _render_view(renderer, config, scene, view, cam, intrinsics, times)
            depth_units = np.clip(np.round(depth * DEPTH_UNITS_PER_M), 0, MAX_DEPTH_UNITS).astype(np.uint16)
            table_to_cam = invert_transform(cam)
            poses = {i: table_to_cam @ p for i, p in zip(scene.obj_ids, scene.obj_poses)}
            # a noisy random image costs Pillow's PNG encoder 4x a plain one: synth.png writes it instead
            write = partial(writer.write_frame, rgb_writer=write_rgb_fast if look_cfg.random else None)
            write(
                scene.plan.scene_id,
                view,
                rgb,
                depth_units,
                label,
                poses,
                intrinsics,
                DEPTH_UNITS_PER_M,
                object_names=names,
            )
    return times


def _render_view(
    renderer: SceneRenderer,
    config: SynthConfig,
    scene: _PosedScene,
    view: int,
    cam: np.ndarray,
    intrinsics,
    times: dict[str, float],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One view: (rgb, noisy depth in m, label image); adds its stage times to ``times``."""
    look_cfg = config.appearance
    scene_id = scene.plan.scene_id
    rng = np.random.default_rng(_seed(config.seed, _STREAM_VIEW, scene_id, view))
    t = time.perf_counter()
    light_draw = image_draw = view_rng = None
    if look_cfg.random:
        view_rng = np.random.default_rng(_seed(config.seed, _STREAM_VIEW_LOOK, scene_id, view))
        if view == 0 or view_rng.uniform() < look_cfg.retexture_probability:
            _retexture(renderer, view_rng, look_cfg, scene.obj_ids, scene.by_id)
        light_draw = draw_light(view_rng, look_cfg.light)
        image_draw = draw_image(view_rng, look_cfg.image)
    times["appearance_s"] += time.perf_counter() - t
    t = time.perf_counter()
    shot = renderer.render(cam, intrinsics, rng, config.light, light_draw=light_draw)
    times["render_s"] += time.perf_counter() - t
    t = time.perf_counter()
    noise_rgb = shot.rgb if look_cfg.random else None
    depth = add_depth_noise(
        shot.depth, intrinsics, rng, config.noise, rgb=noise_rgb, depth_drop=shot.depth_drop
    )
    times["noise_s"] += time.perf_counter() - t
    rgb = shot.rgb
    if image_draw is not None:
        t = time.perf_counter()
        rgb = apply_image_pipeline(shot.rgb, image_draw, view_rng)
        times["appearance_s"] += time.perf_counter() - t
    return rgb, depth, shot.label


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
    """The object's render mesh (``.synth/visual/NNN.obj``), written by the first scene that needs it;
    its texture by ``visual_mesh.render_texture``, the same rule either way."""
    path = render_mesh_path(root, obj_id)
    if path.is_file():
        return RenderMesh(str(path), render_texture(clean.source, path))
    return write_render_mesh(clean, path)


def scene_fixtures(config: SynthConfig, scene_id: int) -> SceneFixtures:
    """The fixtures ``make_scene`` draws for a scene: the first draw of its look stream, so a dataset
    made before ``fixtures.json`` was written gets its scenes' fixtures back without rendering again."""
    return sample_fixtures(
        np.random.default_rng(_seed(config.seed, _STREAM_SCENE_LOOK, scene_id)), config.appearance
    )


def restore_missing_fixtures(root: Path, writer: GraspNetWriter, config: SynthConfig, plans) -> int:
    """Write ``fixtures.json`` for finished scenes without one (datasets made before it existed);
    returns how many were written."""
    written = 0
    for plan in plans:
        scene_dir = writer.layout.scene_dir(plan.scene_id)
        if scene_marker(root, plan.scene_id).is_file() and not (scene_dir / FIXTURES_FILE).is_file():
            write_scene_fixtures(scene_dir, scene_fixtures(config, plan.scene_id))
            written += 1
    return written


def _seed(*parts: int) -> list[int]:
    return [int(p) for p in parts]


def _check_config(root: Path, config: SynthConfig) -> None:
    """Write ``.synth/config.json``, or refuse when the folder holds a dataset made with another config."""
    path = state_dir(root) / "config.json"
    text = json.dumps(config.to_dict(), indent=1, sort_keys=True, default=list)
    if path.is_file():
        stored = _with_defaults(
            _with_added_parts_off(json.loads(path.read_text())),
            json.loads(json.dumps(SynthConfig().to_dict(), default=list)),
        )
        if stored != json.loads(text):
            raise InputError(
                f"{root} already holds a synthetic dataset made with a different configuration ({path}); "
                "use a new OUT_DIR, or the same preset and options to resume it"
            )
        return
    write_text_atomic(path, text)


def _with_added_parts_off(stored: dict) -> dict:
    """``stored`` with the fixture fields it lacks that draw parts added later set to "none"
    (``FIXTURE_FIELDS_ADDED_OFF``): a dataset made before the parts existed has none, so resuming it
    with today's defaults (which draw them) is refused rather than mixing scenes with and without."""
    appearance = stored.get("appearance", {})
    fixtures = appearance.get("fixtures")
    if isinstance(fixtures, dict) and appearance.get("mode") == "random":  # plain scenes draw no fixtures
        added = {k: list(v) if isinstance(v, tuple) else v for k, v in FIXTURE_FIELDS_ADDED_OFF.items()}
        stored["appearance"]["fixtures"] = {**added, **fixtures}
    return stored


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


def _write_library(
    root: Path, library: list[LibraryEntry], skipped: list[str], meshes: list[MeshReport]
) -> None:
    data = {
        "objects": [{"obj_id": e.obj_id, "split": e.split, **asdict(e.source)} for e in library],
        "skipped": skipped,
    }
    if meshes:  # user / household meshes only: packaged-only datasets keep their file as it was
        data["meshes"] = [asdict(m) for m in meshes]
    write_text_atomic(root / LIBRARY_FILE, json.dumps(data, indent=1))


class SynthItemError(ItemError):
    """An object or scene item failed with an unexpected error (or its worker process died); the
    message names the item and where its traceback was written. Finished items are kept: fix the
    cause and rerun the same command to resume."""


RESUME_HINT = ": finished items are kept, rerun the same command to resume"
"""The end of the message about a worker process that died."""


def run_synth_items(
    fn, items: list, label, root: Path, workers: int, desc: str, unit: str, progress: bool, done=None,
    executor: str | Executor = "local",
) -> list:
    """``fn(item)`` for every item (not ``done``) through :func:`edgegrasp.runtime.run_items`, with the
    data engine's conventions: a tqdm bar (rate, ETA); an unexpected failure is one ``SynthItemError``
    line naming the item (``label(item)``), its traceback in ``root/.synth/errors``. Also
    ``pretrain.corpus``'s.

    Raises:
        SynthItemError: an item failed unexpectedly, or a worker process died.
        Interrupted: Ctrl-C or SIGTERM, after stopping the workers (no worker prints a traceback).
    """
    return run_items(
        fn,
        items,
        workers=workers,
        label=label,
        progress=Progress(desc, unit, smoothing=0.1, enabled=progress),
        done=done,
        errors=ItemErrors(SynthItemError, state_dir(root) / "errors", RESUME_HINT),
        executor=executor,
    )


STALE_TMP_SUFFIXES = (".tmp", VHACD_TMP_SUFFIX, VHACD_TMP_SUFFIX + ".log")
"""Hidden files (``.name.XXXX<suffix>``) that atomic writes and V-HACD leave when a run is killed."""


def remove_stale_temp_files(root: Path) -> list[Path]:
    """Delete the temporary files a killed run left under ``root`` (SIGKILL skips their clean-up);
    returns them. Only call it while no other run writes into ``root`` (``_claim_dataset``)."""
    removed = []
    for path in root.rglob(".*"):
        name = path.name
        legacy_vhacd = path.parent.name == "vhacd" and name.startswith("tmp")  # older runs' names
        if path.is_file() and (name.endswith(STALE_TMP_SUFFIXES) or legacy_vhacd):
            path.unlink(missing_ok=True)
            removed.append(path)
    vhacd = state_dir(root) / "vhacd"
    if vhacd.is_dir():
        for path in vhacd.glob("tmp*.obj*"):  # V-HACD outputs named by mkstemp's default before
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed


@contextmanager
def _claim_dataset(root: Path) -> Iterator[None]:
    """Hold a shared lock on ``root/.synth`` for the run; whoever gets it exclusively first (no other
    run in this folder now: shards may run side by side) removes a killed run's temporary files."""
    folder = state_dir(root)
    folder.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # no flock (Windows): leftovers stay, harmless
        yield
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            removed = remove_stale_temp_files(root)
            if removed:
                log.info("removed %d temporary files of an interrupted run", len(removed))
        except BlockingIOError:
            pass  # another run is writing here: its temporary files are in use
        fcntl.flock(fd, fcntl.LOCK_SH)
        yield
    finally:
        os.close(fd)


def run_synth(
    out_dir: str | Path,
    config: SynthConfig,
    scene_range: tuple[int, int] | None = None,
    workers: int = 1,
    progress: bool = True,
    executor: str | Executor = "local",
) -> SynthSummary:
    """Generate (or resume) a synthetic dataset.

    Args:
        out_dir: dataset root.
        config: the recipe.
        scene_range: ``[A, B)`` scene ids to make (a shard); objects are made for those scenes only.
            None = every scene and every library object.
        workers: processes.
        progress: show tqdm bars.
        executor: ``"local"`` (this machine), ``"ray"`` (Ray tasks on a cluster, the same files; see
            :mod:`edgegrasp.runtime.ray_backend`) or an ``edgegrasp.runtime.Executor`` (its cluster).
    Returns:
        ``SynthSummary``.
    Raises:
        OutputError: ``out_dir`` cannot be created or written.
        InputError: a bad configuration or mesh folder, or a folder made with another configuration.
        SynthItemError: an item failed unexpectedly (finished items are kept).
    """
    root = check_output_dir(out_dir, "OUT_DIR")
    _check_scene_range(config, scene_range)
    existed = root.exists()
    with output_errors(root):
        fresh = not existed or not any(root.iterdir())  # nothing of ours (or anyone's) in it yet
        root.mkdir(parents=True, exist_ok=True)
    try:
        with _claim_dataset(root):
            return _run_claimed(root, config, scene_range, workers, progress, executor)
    except EdgeGraspError:
        if fresh and not (root / LIBRARY_FILE).exists():
            # refused before the dataset began (no usable mesh, a bad recipe): leave the folder as it
            # was, not a half-built dataset (.synth/ with its config)
            _remove_new_folder(root, existed)
        raise


def _remove_new_folder(root: Path, existed: bool) -> None:
    """Delete what this run made in ``root``, which was empty or absent before it."""
    if not existed:
        shutil.rmtree(root, ignore_errors=True)
        return
    for entry in root.iterdir():
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)


def _run_claimed(
    root: Path, config: SynthConfig, scene_range: tuple[int, int] | None, workers: int, progress: bool,
    executor: str | Executor = "local",
) -> SynthSummary:
    _check_config(root, config)
    writer = GraspNetWriter(root, config.camera)
    meshes: list[MeshReport] = []
    library, skipped = build_library(
        config.library, config.seed, report=meshes, physics_dir=state_dir(root) / "vhacd"
    )
    _write_library(root, library, skipped, meshes)
    plans = plan_scenes(config, library)
    warnings = _split_warnings(config)
    writer.write_splits({name: list(r) for name, r in config.scenes.split_ranges().items() if len(r)})
    plans, needed = _shard(plans, library, scene_range)
    by_id = {e.obj_id: e for e in library}

    t0 = time.perf_counter()
    obj_results = run_synth_items(
        partial(make_object, str(root), config.camera, config),
        [by_id[i] for i in needed],
        lambda e: f"object {e.obj_id:03d} ({e.source.name})",
        root, workers, "objects", "obj", progress,
        done=lambda e: object_complete(writer, e.obj_id), executor=executor,
    )
    t1 = time.perf_counter()
    restored = restore_missing_fixtures(root, writer, config, plans)
    if restored:
        log.info("fixtures.json restored for %d finished scene(s) made before it was written", restored)
    scene_results = run_synth_items(
        partial(make_scene, str(root), config.camera, config, library),
        plans,
        lambda p: f"scene {p.scene_id:04d}",
        root, workers, "scenes", "scene", progress,
        done=lambda p: scene_marker(root, p.scene_id).is_file(), executor=executor,
    )
    t2 = time.perf_counter()
    _append_timings(root, obj_results, scene_results, t1 - t0, t2 - t1, workers)
    warnings += _label_warnings(root, library, needed)
    for w in warnings:
        log.warning("%s", w)
    return SynthSummary(
        len(obj_results),
        len(needed) - len(obj_results),
        len(scene_results),
        len(plans) - len(scene_results),
        t1 - t0,
        t2 - t1,
        tuple(meshes),
        tuple(warnings),
    )


def _shard(plans: list[ScenePlan], library: list[LibraryEntry], scene_range: tuple[int, int] | None
           ) -> tuple[list[ScenePlan], list[int]]:
    """The plans of ``scene_range`` (all without one) and the object ids they need (every library
    object without a range)."""
    if scene_range is None:
        return plans, [e.obj_id for e in library]
    a, b = scene_range
    plans = [p for p in plans if a <= p.scene_id < b]
    return plans, sorted({i for p in plans for i in p.object_ids})


def _check_scene_range(config: SynthConfig, scene_range: tuple[int, int] | None) -> None:
    """Refuse a ``--scene-range`` that holds none of the recipe's scenes (it would make nothing)."""
    if scene_range is None:
        return
    a, b = scene_range
    total = config.scenes.total
    if a >= total:
        raise InputError(
            f"--scene-range {a}:{b} holds none of the recipe's scenes: the {config.preset} preset with these "
            f"options has {total} scene(s), ids 0:{total}; give a range that starts below {total}"
        )


def _split_warnings(config: SynthConfig) -> list[str]:
    """A warning when the dataset has no test scene (``dump``/``eval`` of ``test`` find nothing)."""
    counts = config.scenes
    if counts.test_seen + counts.test_similar + counts.test_novel == 0:
        least = least_scenes_for_every_split(config.preset)
        hint = f"use --scenes {least} or more" if least is not None else "use more --scenes"
        return [
            f"no test scenes: all {counts.total} scenes are train scenes, so the test splits are empty "
            f"(dump and eval need --split train or all); {hint} (the least that gives each of the "
            f"{config.preset} preset's splits a scene), or another preset"
        ]
    return []


def least_scenes_for_every_split(preset: str) -> int | None:
    """The smallest ``--scenes`` that gives every split of ``preset`` (those it has) a scene, None when
    the preset is unknown or has no test split."""
    from edgegrasp.synth.presets import PRESETS, rescale_scenes

    if preset not in PRESETS:
        return None
    counts = PRESETS[preset].scenes
    splits = [name for name, r in counts.split_ranges().items() if len(r)]
    if splits == ["train"]:
        return None
    for n in range(2, counts.total + 1):
        ranges = rescale_scenes(counts, n).split_ranges()
        if all(len(ranges[name]) for name in splits):
            return n
    return counts.total


def _label_warnings(root: Path, library: list[LibraryEntry], needed: list[int]) -> list[str]:
    """A warning per object of this run whose labels hold no good grasp (from its done marker)."""
    out = []
    for i in needed:
        marker = object_marker(root, i)
        try:
            good = json.loads(marker.read_text()).get("good")
        except (OSError, ValueError, AttributeError):
            continue
        if good == 0:
            name = library[i].source.name
            out.append(f"object {i:03d} ({name}) has no good label grasp (too small or too thin to grasp?)")
    return out


def _append_timings(
    root: Path, objects: list[dict], scenes: list[dict], t_obj: float, t_scene: float, workers: int
) -> None:
    """Record this run's per-item timings in ``.synth/runs/<time>_<pid>.json`` (one file per run, so
    shards running at the same time never overwrite each other)."""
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
