"""Training configuration: model ⊕ loss ⊕ labels ⊕ augmentation ⊕ data ⊕ optimiser ⊕ loop.

Presets live in ``edgegrasp/configs/train/<size>.yaml`` (``tiny``, ``small``, ``paper``). A preset names
its model (``model_name: edgegrasp_small``) and may override model fields under ``model:``. On the
command line, ``model_name=gsnet_small`` switches the variant and ``model.fusion.num_heads=2`` (any
dotted path) overrides a field. The resolved config is stored in every checkpoint.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from edgegrasp.errors import ConfigError, InputError
from edgegrasp.grasp.grid import DEPTH_TOL, GRASPNET_GRID
from edgegrasp.models.config import EdgeGraspConfig
from edgegrasp.models.registry import SIZES, model_config, split_name
from edgegrasp.utils.config import (
    apply_overrides,
    check_bounds,
    config_from_dict,
    is_number,
    load_yaml,
    merge_dicts,
    parse_overrides,
)

ViewChoice = Literal["sample", "label", "predicted"]
DEFAULT_MODEL_NAME = "edgegrasp_small"
"""Registry entry of :class:`TrainConfig`'s default ``model`` (and of a config without ``model_name``)."""


@dataclass(frozen=True)
class LossConfig:
    """Eq. 7 plus the objectness and graspable-map terms (reference D.5; paper V.A.2).

    L = objectness·CE + λ1·L_graspness + λ2·L_view + λ3·L_pos + λ4·L_width + graspable_map·BCE.

    Attributes:
        objectness: weight of the objectness cross-entropy (GSNet: 1).
        graspness: λ1, point-wise graspness smooth-L1 on object points (10).
        view: λ2, view-wise graspness smooth-L1 over all 300 views of each seed (100).
        score: λ3 (L_pos), grasp score smooth-L1 over the 12 × 4 bins of the chosen view (15).
        width: λ4, width smooth-L1 where the score label is positive (10).
        graspable_map: weight of the binary cross-entropy of Ĝ against the graspable-object mask.
        smooth_l1_beta: transition point of the smooth-L1 loss (torch's ``beta``; GSNet: 1).
    """

    objectness: float = 1.0
    graspness: float = 10.0
    view: float = 100.0
    score: float = 15.0
    width: float = 10.0
    graspable_map: float = 1.0
    smooth_l1_beta: float = 1.0

    def __post_init__(self) -> None:
        for name in ("objectness", "graspness", "view", "score", "width", "graspable_map"):
            check_bounds(f"loss.{name}", getattr(self, name), ge=0)
        check_bounds("loss.smooth_l1_beta", self.smooth_l1_beta, gt=0)


@dataclass(frozen=True)
class LabelConfig:
    """Training-time labels (reference C.2–C.4).

    Label grasps wider than the grasp grid's ``max_width`` (``model.heads.grid.max_width``, GraspNet's
    0.10 m opening) score 0, as in GSNet, whose one ``GRASP_MAX_WIDTH`` is both that cut-off and the
    decoded width clip; the cut-off is read from the heads' grid, not set here.

    Attributes:
        view_mu_threshold: view graspness counts (angle, depth) bins with 0 < μ ≤ this (GSNet: 0.6).
        score_log_eps: added to log(μ_max / μ_min) in the score normalisation (GSNet: 1e-6).
        min_object_points: objects with fewer sampled scene points get no grasp labels (GSNet: 50).
        grasp_point_fraction: share of an object's label points kept per frame (GSNet: 1/4) ...
        min_grasp_points: ... but at least this many (GSNet: 300), or all when there are fewer.
        match_max_distance: a seed farther than this (metres) from every label point gets no grasp label;
            ``None`` = no cut-off (GSNet).
    """

    view_mu_threshold: float = 0.6
    score_log_eps: float = 1e-6
    min_object_points: int = 50
    grasp_point_fraction: float = 0.25
    min_grasp_points: int = 300
    match_max_distance: float | None = None

    def __post_init__(self) -> None:
        check_bounds("labels.grasp_point_fraction", self.grasp_point_fraction, gt=0, le=1)
        check_bounds("labels.min_object_points", self.min_object_points, ge=0)
        check_bounds("labels.min_grasp_points", self.min_grasp_points, ge=1)

    @classmethod
    def migrate_config_dict(cls, data: Mapping[str, Any], path: str) -> Mapping[str, Any]:
        """Drop ``score_max_width``, a field of older versions (their runs' ``config.yaml``, checkpoints),
        where it holds what it always had to hold: the grid's max width.

        Raises:
            ConfigError: any other value: the cut-off is the heads' grid's ``max_width`` now.
        """
        if "score_max_width" not in data:
            return data
        width = data["score_max_width"]
        if not (is_number(width) and abs(width - GRASPNET_GRID.max_width) <= DEPTH_TOL):
            raise ConfigError(
                f"config {path}.score_max_width: {width!r} is not a setting any more; the score label's "
                f"width cut-off is the grasp grid's max width (model.heads.grid.max_width, "
                f"{GRASPNET_GRID.max_width:g} m)"
            )
        return {k: v for k, v in data.items() if k != "score_max_width"}


@dataclass(frozen=True)
class AugmentConfig:
    """Geometric augmentation (GSNet ``augment_data``), applied to points, image, poses and labels together.

    Attributes:
        enabled: augment training frames.
        flip_probability: probability of mirroring x → −x (the camera's YZ plane); the image is mirrored
            horizontally with it.
        max_rotation_deg: rotation about the camera x axis, uniform in ±this, degrees (GSNet: 30).
    """

    enabled: bool = True
    flip_probability: float = 0.5
    max_rotation_deg: float = 30.0

    def __post_init__(self) -> None:
        check_bounds("augment.flip_probability", self.flip_probability, ge=0, le=1)
        check_bounds("augment.max_rotation_deg", self.max_rotation_deg, ge=0)


@dataclass(frozen=True)
class DataConfig:
    """Which frames train and validate.

    Attributes:
        camera: camera folder (``realsense`` / ``kinect``).
        train_split: split of the training scenes.
        val_splits: splits evaluated with the GraspNet AP after each epoch (empty = no validation).
        num_workers: DataLoader worker processes (0 = in the main process).
        max_train_frames: use at most this many training frames (0 = all), e.g. to overfit one frame.
        cache_dir: folder of the point-graspness cache (``cache_dir/scene_XXXX/<camera>/NNNN.npy``,
            for one dataset only); None = ``<dataset>/graspness/``, which must then be writable unless
            every training frame is cached there already. Maps that ``edgegrasp graspness`` wrote into
            the dataset are read from there when ``cache_dir`` lacks them.
        extra_train_datasets: more dataset roots whose ``train_split`` frames join the training set
            (``edgegrasp train --extra-dataset ROOT``, repeatable), e.g. plain-look scenes beside
            appearance-randomised ones; validation stays on the main dataset. Each keeps its graspness
            cache in its own folder, or in ``cache_dir/extra_K/`` (K = 1, 2, …) when ``cache_dir`` is set.
        label_cache_objects: objects whose derived grasp labels each loader worker keeps in memory
            (:mod:`edgegrasp.train.label_cache`; ~22 MB each at Np = 300, so the default holds a
            synthetic dataset's ~60 objects in ~1.3 GB; lower it for GraspNet-1Billion's larger labels).
        label_cache_scenes: scenes whose collision flags and view graspness each worker keeps
            (~1.5 MB per object at Np = 300).
    """

    camera: str = "realsense"
    train_split: str = "train"
    val_splits: tuple[str, ...] = ("test_seen", "test_similar", "test_novel")
    num_workers: int = 0
    max_train_frames: int = 0
    cache_dir: str | None = None
    extra_train_datasets: tuple[str, ...] = ()
    label_cache_objects: int = 128
    label_cache_scenes: int = 256

    def __post_init__(self) -> None:
        check_bounds("data.num_workers", self.num_workers, ge=0)
        check_bounds("data.max_train_frames", self.max_train_frames, ge=0)
        check_bounds("data.label_cache_objects", self.label_cache_objects, ge=1)
        check_bounds("data.label_cache_scenes", self.label_cache_scenes, ge=1)


@dataclass(frozen=True)
class OptimConfig:
    """Adam with an exponential per-epoch decay (paper V.A.2: lr 1e-3 × 0.95 per epoch, 15 epochs, batch 4).

    Attributes:
        lr: initial learning rate.
        lr_decay: learning rate multiplier applied after every epoch.
        weight_decay: Adam weight decay.
        grad_clip_norm: clip the global gradient norm to this (0 = no clipping).
        epochs: training epochs.
        batch_size: frames per step (per process under DDP).
    """

    lr: float = 1e-3
    lr_decay: float = 0.95
    weight_decay: float = 0.0
    grad_clip_norm: float = 0.0
    epochs: int = 15
    batch_size: int = 4

    def __post_init__(self) -> None:
        check_bounds("optim.lr", self.lr, gt=0)
        check_bounds("optim.lr_decay", self.lr_decay, gt=0, le=1)
        check_bounds("optim.epochs", self.epochs, ge=1)
        check_bounds("optim.batch_size", self.batch_size, ge=1)


@dataclass(frozen=True)
class LoopConfig:
    """The training loop.

    Attributes:
        seed: seeds torch, numpy and the per-frame sampling.
        amp: mixed precision on CUDA (ignored on the CPU).
        log_every: write scalars every this many steps.
        view_choice: how stage 2 gets its views in training: ``sample`` (GSNet: multinomial over the
            detached, min-max normalised predicted view scores), ``label`` (argmax of the view-graspness
            label) or ``predicted`` (argmax of the prediction).
        teacher_masks_epochs: during the first this many epochs the voxelised interior of Eq. 2 (Ĝ > S1)
            and the graspable points (Ĝ > S2) are both the ground-truth object mask, and so is the region
            whose edge ESEA's d_edge measures (the object mask at the network image size), so that the
            fused points and their edge distances come from one ground truth (0 = never; the paper does
            not say).
        max_steps_per_epoch: stop an epoch after this many steps (0 = the whole loader).
        val_every: validate every this many epochs (0 = never).
        checkpoint_every_steps: also checkpoint within an epoch every this many steps (0 = only per epoch).
        num_threads: torch CPU threads (0 = torch's default). On a machine shared with other jobs, 1
            avoids the thread-synchronisation stalls that make 2 threads several times slower there.
        init_checkpoint: start a new run from this checkpoint's weights (``train.warm_start``; None = random
            initialisation); ignored on ``--resume``, which continues the run's own checkpoint.
    """

    seed: int = 0
    amp: bool = True
    log_every: int = 10
    view_choice: ViewChoice = "sample"
    teacher_masks_epochs: int = 0
    max_steps_per_epoch: int = 0
    val_every: int = 1
    checkpoint_every_steps: int = 0
    num_threads: int = 0
    init_checkpoint: str | None = None

    def __post_init__(self) -> None:
        check_bounds("loop.log_every", self.log_every, ge=1)
        for name in (
            "teacher_masks_epochs",
            "max_steps_per_epoch",
            "val_every",
            "checkpoint_every_steps",
            "num_threads",
        ):
            check_bounds(f"loop.{name}", getattr(self, name), ge=0)


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run needs; ``model_name`` is the registry entry ``model`` was resolved from
    (by default both are :data:`DEFAULT_MODEL_NAME`'s)."""

    model_name: str = DEFAULT_MODEL_NAME
    model: EdgeGraspConfig = field(default_factory=lambda: model_config(DEFAULT_MODEL_NAME))
    loss: LossConfig = field(default_factory=LossConfig)
    labels: LabelConfig = field(default_factory=LabelConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    data: DataConfig = field(default_factory=DataConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)


def train_preset(size: str) -> dict[str, Any]:
    """The YAML mapping of ``configs/train/<size>.yaml``."""
    if size not in SIZES:
        raise InputError(f"unknown training preset {size!r}; known: {list(SIZES)}")
    ref = resources.files("edgegrasp").joinpath("configs", "train", f"{size}.yaml")
    with resources.as_file(ref) as path:
        return load_yaml(path)


def resolve_train_config(data: dict[str, Any]) -> TrainConfig:
    """A (possibly partial) nested mapping → TrainConfig; ``model`` overrides go on top of ``model_name``."""
    data = dict(data)
    name = data.get("model_name", DEFAULT_MODEL_NAME)
    if not isinstance(name, str):
        raise InputError(f"config model_name: expected a registry name, got {name!r}")
    base = model_config(name)
    model_over = data.pop("model", None) or {}
    if not isinstance(model_over, dict):
        raise InputError(f"config model: expected a mapping of model overrides, got {model_over!r}")

    data["model"] = apply_overrides(base, model_over)
    return config_from_dict(TrainConfig, data)


def load_train_config(
    name_or_path: str | Path, overrides: Mapping[str, Any] | Sequence[str] | None = None
) -> TrainConfig:
    """``tiny`` / ``small`` / ``paper``, a registry model name (its size's preset with that model), or a
    YAML file (optionally with ``base: <preset or model name>``), then the overrides: a nested mapping of
    typed values (``{"optim": {"epochs": 3}}``, what a library caller passes) or the command line's
    ``a.b=value`` strings (parsed as YAML scalars)."""
    text = str(name_or_path)
    if text.endswith((".yaml", ".yml")):
        data = load_yaml(name_or_path)
        base = data.pop("base", None)
        data = merge_dicts(_named_preset(base), data) if base else data
    else:
        data = _named_preset(text)
    if not isinstance(overrides, Mapping):
        overrides = parse_overrides(list(overrides or []))
    data = merge_dicts(data, overrides)
    return resolve_train_config(data)


def _named_preset(name: str) -> dict[str, Any]:
    if name in SIZES:
        return train_preset(name)
    _, size = split_name(name)
    return merge_dicts(train_preset(size), {"model_name": name})
