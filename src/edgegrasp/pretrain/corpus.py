"""The pretraining corpus: many rendered views of settled synthetic scenes, stored as network images.

``make_corpus(OUT, CorpusConfig)`` builds the synth recipe's object library (its seen objects only), makes
each object's render model and physics body once (``models/``, ``.synth/``), then per scene — a shard —
settles it and renders ``views`` views through synth's own render path
(:func:`edgegrasp.synth.pipeline.render_scene_frames`: the same appearance randomisation, fixtures,
bins, depth noise), turns every view into the pieces of the network image exactly as a camera frame
is at inference (:mod:`edgegrasp.models.inputs`) and writes ``shards/scene_NNNNNN.npz``:

* ``rgb``: (V, 3, H, W) uint8, the antialiased resize to the network size (before normalisation);
* ``geometry``: (V, 5, H, W) float16, every geometric channel (normals, relative depth, height above the
  dominant plane: ``rgb_geometry_plane``; ``rgb_geometry`` takes the first 4, ``rgb`` none);
* ``depth``: (V, H, W) float32 network-size depth, metres, and ``intrinsics`` (V, 4) fx, fy, cx, cy of
  the network image (so other channels can be derived later without rendering again);
* ``label``: (V, H, W) uint8 object labels at the network size (nearest pixel; 0 = background, table,
  fixtures; k = object k − 1).

:func:`shard_images` assembles the network images of any channel set from a shard.

Every shard is written atomically and skipped when present, so a killed run resumes; ``corpus.json``
holds the recipe, and a rerun with another recipe in the same folder is refused — except for the scene
count: scene k is the same whatever the count, so a corpus may grow (or a run stop early and go on).
Scene ids start at :data:`CORPUS_SCENE_OFFSET` (no scene repeats a synth dataset's scene of the same recipe).
"""

from __future__ import annotations

import io
import json
import time
from dataclasses import asdict, replace
from functools import partial
from pathlib import Path

import numpy as np

from edgegrasp.data.frame import RGBDFrame
from edgegrasp.errors import InputError
from edgegrasp.models.config import GEOMETRY_CHANNELS, IMAGE_CHANNEL_SETS, InputConfig
from edgegrasp.models.inputs import (
    clip_plane_channel,
    geometry_channels,
    network_depth,
    network_rgb,
    normalise_rgb,
)
from edgegrasp.models.registry import model_config
from edgegrasp.pretrain.config import (
    CORPUS_SCENE_OFFSET,
    LOOK_BEFORE_VERSIONS,
    TRAINING_OBJECTS,
    CorpusConfig,
)
from edgegrasp.synth.appearance import FIXTURE_FIELDS_ADDED_OFF
from edgegrasp.synth.objects import build_library
from edgegrasp.synth.pipeline import (
    make_object_model,
    plan_scene,
    render_scene_frames,
    run_synth_items,
)
from edgegrasp.synth.presets import SynthConfig, get_preset
from edgegrasp.utils.atomic import write_bytes_atomic, write_text_atomic
from edgegrasp.utils.outputs import check_output_dir, output_errors

CONFIG_FILE = "corpus.json"
SHARD_DIR = "shards"
STORED_CHANNELS = "rgb_geometry_plane"
"""The channel set whose geometric channels a shard stores (every other set takes a prefix of them)."""
RGB_MAX = 255.0


def corpus_input_config(cfg: CorpusConfig, channels: str = STORED_CHANNELS) -> InputConfig:
    """The network-image recipe of the corpus: the model's input config with ``channels``."""
    return replace(model_config(cfg.model).input, image_channels=channels)


def shard_images(shard, inputs: InputConfig, index=slice(None)) -> np.ndarray:
    """(V, C, H, W) float32 network images of ``inputs.image_channels`` from a loaded shard (the views
    ``index``): normalised RGB, then the first geometric channels."""
    rgb = shard["rgb"][index].astype(np.float32) / RGB_MAX
    rgb = np.stack([normalise_rgb(v, inputs) for v in rgb])
    k = IMAGE_CHANNEL_SETS[inputs.image_channels]
    if not k:
        return rgb
    geometry = shard["geometry"][index, :k].astype(np.float32)
    if k > GEOMETRY_CHANNELS:  # the plane channel, clipped as at inference (shards may hold it unclipped)
        geometry[:, GEOMETRY_CHANNELS] = clip_plane_channel(geometry[:, GEOMETRY_CHANNELS], inputs)
    return np.concatenate([rgb, geometry], axis=1)


def read_corpus_config(path: Path) -> CorpusConfig:
    """A corpus.json's recipe; one without ``look`` was made before looks had versions."""
    return CorpusConfig(**{"look": LOOK_BEFORE_VERSIONS, **json.loads(Path(path).read_text())})


def corpus_synth_config(cfg: CorpusConfig) -> SynthConfig:
    """The synth recipe with the corpus's views, size, appearance, look version and meshes."""
    synth = get_preset(cfg.synth_preset).with_overrides(
        views=cfg.views,
        resolution=(cfg.width, cfg.height),
        appearance=cfg.appearance,
        household_dir=cfg.household_dir,
        mesh_dir=cfg.mesh_dir,
    )
    if cfg.look == LOOK_BEFORE_VERSIONS:  # no robot-cell parts
        fixtures = replace(synth.appearance.fixtures, **FIXTURE_FIELDS_ADDED_OFF)
        synth = replace(synth, appearance=replace(synth.appearance, fixtures=fixtures))
    return synth


def shard_path(root: Path, scene_id: int) -> Path:
    return Path(root) / SHARD_DIR / f"scene_{scene_id:06d}.npz"


def scene_ids(cfg: CorpusConfig) -> list[int]:
    return [CORPUS_SCENE_OFFSET + cfg.first_scene + k for k in range(cfg.scenes)]


def is_validation(cfg: CorpusConfig, scene_id: int) -> bool:
    """Every ``val_every``-th scene (counted from the offset) is held out."""
    return (scene_id - CORPUS_SCENE_OFFSET) % cfg.val_every == cfg.val_every - 1


def network_label(label: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H0, W0) int label → (H, W) uint8 by nearest pixel centres (the pixel-centre convention)."""
    h0, w0 = label.shape
    h, w = size
    rows = np.minimum(((np.arange(h) + 0.5) * h0 / h).astype(np.int64), h0 - 1)
    cols = np.minimum(((np.arange(w) + 0.5) * w0 / w).astype(np.int64), w0 - 1)
    return np.clip(label[rows[:, None], cols[None, :]], 0, 255).astype(np.uint8)


def make_corpus_scene(root: str, cfg: CorpusConfig, synth: SynthConfig, library, plan) -> dict:
    """One shard: settle, render every view, network images + labels, written atomically."""
    t0 = time.perf_counter()
    inputs = corpus_input_config(cfg)
    size = (inputs.image_height, inputs.image_width)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("rgb", "geometry", "depth", "intrinsics", "label")}
    for frame in render_scene_frames(root, synth.camera, synth, library, plan):
        rgbd = RGBDFrame(frame.rgb, frame.depth, frame.intrinsics)  # validates what the render made
        z = network_depth(rgbd.depth, inputs)
        k = rgbd.intrinsics.scaled(size[1], size[0])
        parts["rgb"].append(np.round(network_rgb(rgbd.rgb, inputs) * RGB_MAX).astype(np.uint8))
        parts["geometry"].append(geometry_channels(z, k, inputs).astype(np.float16))
        parts["depth"].append(z)
        parts["intrinsics"].append(np.array([k.fx, k.fy, k.cx, k.cy], np.float64))
        parts["label"].append(network_label(frame.label, size))
    buf = io.BytesIO()
    np.savez(buf, **{name: np.stack(v) for name, v in parts.items()})
    write_bytes_atomic(shard_path(Path(root), plan.scene_id), buf.getvalue())
    return {"scene_id": plan.scene_id, "views": len(parts["label"]), "scene_s": time.perf_counter() - t0}


def _check_recipe(root: Path, cfg: CorpusConfig) -> None:
    path = root / CONFIG_FILE
    mine = asdict(cfg)
    if path.is_file():
        stored = asdict(read_corpus_config(path))  # fields added since take defaults
        if {**stored, "scenes": cfg.scenes} != mine:  # a scene is the same whatever the count: it may grow
            diff = {k: (stored.get(k), v) for k, v in mine.items() if stored.get(k) != v}
            raise InputError(
                f"{root}: a corpus of another recipe is here (stored vs. given: {diff}); use another folder"
            )
        if stored["scenes"] >= cfg.scenes:
            return  # the record keeps the largest count asked for
    write_text_atomic(path, json.dumps(mine, indent=1))


def make_corpus(out_dir: str | Path, cfg: CorpusConfig, workers: int = 1, progress: bool = True) -> dict:
    """Render (or resume) a corpus; returns counts and wall times.

    Raises:
        OutputError: ``out_dir`` cannot be created or written.
        InputError: a folder holding a corpus of another recipe; a library without objects of its pool.
        SynthItemError: a scene failed unexpectedly (finished shards are kept; rerun to resume).
    """
    root = check_output_dir(out_dir, "OUT")
    with output_errors(root):
        (root / SHARD_DIR).mkdir(parents=True, exist_ok=True)
    _check_recipe(root, cfg)
    synth = corpus_synth_config(cfg)
    library, skipped = build_library(synth.library, synth.seed)
    used = [e for e in library if e.split == cfg.objects]
    pool = [e.obj_id for e in used]
    if not pool:
        raise InputError(f"corpus: the library has no {cfg.objects} objects ({len(skipped)} skipped)")
    plans = [plan_scene(synth, pool, i, "train") for i in scene_ids(cfg)]
    todo = [p for p in plans if not shard_path(root, p.scene_id).is_file()]
    t0 = time.perf_counter()
    if todo:
        run_synth_items(partial(make_object_model, str(root), synth.camera), used,
                        lambda e: f"object {e.obj_id:03d}", root, workers, "objects", "obj", progress)
    t1 = time.perf_counter()
    results = run_synth_items(partial(make_corpus_scene, str(root), cfg, synth, library), todo,
                              lambda p: f"scene {p.scene_id:06d}", root, workers, "corpus scenes", "scene",
                              progress)
    t2 = time.perf_counter()
    views = sum(r["views"] for r in results)
    return {
        "scenes_made": len(results),
        "scenes_skipped": len(plans) - len(todo),
        "views_made": views,
        "objects": len(used),
        "object_s": t1 - t0,
        "scene_s": t2 - t1,
        "views_per_s": views / (t2 - t1) if t2 > t1 and views else 0.0,
    }


def corpus_shards(root: str | Path) -> tuple[CorpusConfig, list[Path], list[Path]]:
    """(recipe, training shards, validation shards) of a corpus folder, sorted. A held-out corpus
    (``objects`` not ``seen``) has no training shards: every shard is a validation one.

    Raises:
        InputError: no corpus there, or no shard yet.
    """
    root = Path(root)
    path = root / CONFIG_FILE
    if not path.is_file():
        raise InputError(
            f"{root}: not a pretraining corpus (no {CONFIG_FILE}; make one with `edgegrasp pretrain corpus`)"
        )
    cfg = read_corpus_config(path)
    shards = sorted((root / SHARD_DIR).glob("scene_*.npz"))
    if not shards:
        raise InputError(f"{root}: the corpus has no shards yet (run `edgegrasp pretrain corpus {root}`)")
    ids = [int(p.stem.split("_")[1]) for p in shards]
    if cfg.objects != TRAINING_OBJECTS:
        return cfg, [], shards
    train = [p for p, i in zip(shards, ids) if not is_validation(cfg, i)]
    val = [p for p, i in zip(shards, ids) if is_validation(cfg, i)]
    return cfg, train, val
