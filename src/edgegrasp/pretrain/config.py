"""Configs of the pretraining stage: the corpus recipe and the training loop."""

from __future__ import annotations

from dataclasses import dataclass, field

from edgegrasp.errors import ConfigError
from edgegrasp.models.config import IMAGE_CHANNEL_SETS, IMAGE_ENCODER_KINDS
from edgegrasp.pretrain.depth_noise import DepthNoise
from edgegrasp.utils.config import check_fields

CORPUS_SCENE_OFFSET = 100_000
"""Corpus scene ids start here, so that their seeded objects, drops and cameras never repeat a
dataset scene made with the same synth recipe (``synth`` numbers its scenes from 0)."""


TRAINING_OBJECTS = "seen"
"""The library pool of a training corpus (the synth recipe's training objects)."""
CORPUS_OBJECT_POOLS = (TRAINING_OBJECTS, "similar", "novel")
"""Pools a corpus may draw from; the other two are held out for calibration on unseen objects."""


CORPUS_LOOKS = (1, 2)
"""Versions of the corpus's random look (:attr:`CorpusConfig.look`); the last is the default."""
LOOK_BEFORE_VERSIONS = 1
"""The look of a corpus whose corpus.json names none (made before looks had versions)."""


@dataclass(frozen=True)
class CorpusConfig:
    """What ``edgegrasp pretrain corpus`` renders.

    Attributes:
        synth_preset: the synth recipe whose object library (same seed: its seen objects, so the
            test splits' similar and novel objects stay unseen), physics, cameras, light, noise and
            appearance the corpus uses.
        appearance: ``random`` (textures, light, fixtures, bins) or ``plain``.
        scenes: settled scenes; every one is a shard.
        views: camera views per scene (a view of an already-settled scene costs only its render).
        width, height: render size, px (then resized to the network image, as a camera frame is).
        model: the model whose ``input`` config makes the network images (size, normalisation); a
            shard holds every channel, the training picks its set.
        val_every: every this-th scene is held out for validation.
        household_dir, mesh_dir: extra / other meshes, as ``synth --household-dir / --mesh-dir``.
        objects: the library pool the scenes draw from: ``seen`` (a training corpus) or ``similar`` /
            ``novel`` (a held-out corpus of the test splits' objects, for calibration only: ``pretrain
            train`` refuses it).
        look: the version of the random look's fixtures: ``1`` as before robot-cell parts existed (a
            corpus.json without ``look`` is one), ``2`` with them (extrusion profiles and large
            perforated base plates, ``FixtureLookConfig.profiles`` / ``base_plate_*``). A corpus keeps
            its look when it grows.
        first_scene: the first scene's number (its id is ``CORPUS_SCENE_OFFSET`` + this): another
            corpus of one recipe with other scenes (another seed for every scene) starts past the
            first one's scene count.
    """

    synth_preset: str = "small"
    appearance: str = "random"
    scenes: int = 400
    views: int = 24
    width: int = 640
    height: int = 360
    model: str = "edgegrasp_small"
    val_every: int = 20
    household_dir: str | None = None
    mesh_dir: str | None = None
    objects: str = TRAINING_OBJECTS
    look: int = CORPUS_LOOKS[-1]
    first_scene: int = 0

    def __post_init__(self) -> None:
        if self.look not in CORPUS_LOOKS:
            raise ConfigError(f"corpus.look: one of {list(CORPUS_LOOKS)}, got {self.look!r}")
        if self.objects not in CORPUS_OBJECT_POOLS:
            raise ConfigError(f"corpus.objects: one of {list(CORPUS_OBJECT_POOLS)}, got {self.objects!r}")
        check_fields(self, "corpus", "scenes", "views", "width", "height", "val_every", gt=0)
        check_fields(self, "corpus", "first_scene", ge=0)


@dataclass(frozen=True)
class PretrainConfig:
    """The pretraining loop.

    Attributes:
        steps: optimiser steps.
        batch_size: images per step.
        lr, weight_decay: AdamW.
        warmup_steps: linear warm-up, then cosine decay to ``lr · min_lr_ratio``.
        boundary_weight: weight of the boundary loss beside the graspable-map loss (weight 1).
        boundary_pos_weight: BCE weight of boundary pixels (they are few).
        hflip_probability: mirror an image left–right (the normal's x channel negated).
        color_jitter: brightness / contrast factors drawn in 1 ± this, per image.
        val_images: held-out images scored at every checkpoint.
        checkpoint_every: steps between checkpoints (resume points).
        seed: sampling and initialisation seed.
        threads: torch threads (0: torch's default).
        image_channels: the network image's channel set (``input.image_channels``): ``rgb``,
            ``rgb_geometry`` or ``rgb_geometry_plane`` — the same views either way, so the sets are
            measured alike.
        encoder: the image encoder trained (``image.kind`` of the corpus's model): ``vit`` (its ViT) or
            ``conv`` (the convolutional encoder, ``models.conv_encoder``). A run resumes with its own.
        depth_noise: extra RealSense-like depth noise on the geometric channels
            (:class:`edgegrasp.pretrain.depth_noise.DepthNoise`); probability 0 trains on the rendered
            channels alone (as runs made before it existed did).
    """

    steps: int = 2000
    batch_size: int = 16
    lr: float = 1e-3
    weight_decay: float = 0.05
    warmup_steps: int = 100
    min_lr_ratio: float = 0.05
    boundary_weight: float = 0.5
    boundary_pos_weight: float = 4.0
    hflip_probability: float = 0.5
    color_jitter: float = 0.25
    val_images: int = 96
    checkpoint_every: int = 200
    seed: int = 0
    threads: int = 0
    image_channels: str = "rgb_geometry_plane"
    encoder: str = "vit"
    depth_noise: DepthNoise = field(default_factory=DepthNoise)

    def __post_init__(self) -> None:
        if self.encoder not in IMAGE_ENCODER_KINDS:
            raise ConfigError(f"pretrain.encoder: one of {list(IMAGE_ENCODER_KINDS)}, got {self.encoder!r}")
        if self.image_channels not in IMAGE_CHANNEL_SETS:
            raise ConfigError(
                f"pretrain.image_channels: one of {list(IMAGE_CHANNEL_SETS)}, got {self.image_channels!r}"
            )
        check_fields(self, "pretrain", "steps", "batch_size", "lr", "checkpoint_every", gt=0)
        if not 0 <= self.hflip_probability <= 1 or not 0 <= self.color_jitter < 1:
            raise ConfigError("pretrain: hflip_probability in [0, 1], color_jitter in [0, 1)")
