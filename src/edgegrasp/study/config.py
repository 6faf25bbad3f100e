"""What a study is: one YAML that names the dataset, the variants, the budget, the seeds and the splits.

``StudyConfig`` is the typed form of ``edgegrasp study CONFIG.yaml``. Every variant trains under the
same budget (``budget.epochs`` x ``budget.steps_per_epoch`` optimizer steps, one frame per step) and,
for a given seed, on the same samples in the same order (the training loop draws its samples from
``loop.seed``), so that the rows of the tables differ only in the model.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from edgegrasp.errors import ConfigError, InputError
from edgegrasp.eval.edge import EDGE_PX, check_edge_px
from edgegrasp.models.registry import SIZES, VARIANTS
from edgegrasp.predict.config import PAPER_DEPTH_PREFERENCE, PredictorConfig
from edgegrasp.utils.config import (
    check_bounds,
    config_from_dict,
    config_to_dict,
    is_number,
    load_yaml,
    merge_dicts,
    parse_overrides,
)

TEST_SPLITS = ("test_seen", "test_similar", "test_novel")
"""The splits of the paper's tables, in their column order."""
PAPER_ROW_ORDER = (
    "gsnet",
    "gsnet_rgb",
    "gsnet_resnet",
    "edgegrasp_no_strategy",
    "edgegrasp_no_esea",
    "edgegrasp",
)
"""The rows of Tables I-III in the order the paper prints them; the baseline comes first."""
BASELINE_VARIANT = "gsnet"
"""The row every margin is measured against (the paper compares with Graspness/GSNet)."""


@dataclass(frozen=True)
class BudgetConfig:
    """The training budget, identical for every (variant, seed) run.

    Attributes:
        epochs: training epochs (``optim.epochs``).
        steps_per_epoch: optimizer steps per epoch (``loop.max_steps_per_epoch``; 0 = every frame once).
        max_train_frames: frames of the training split used (``data.max_train_frames``; 0 = all).
        overrides: further ``key=value`` training overrides applied to every run (``optim.lr=5e-4``).
    """

    epochs: int = 2
    steps_per_epoch: int = 300
    max_train_frames: int = 0
    overrides: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        check_bounds("budget.epochs", self.epochs, ge=1)
        check_bounds("budget.steps_per_epoch", self.steps_per_epoch, ge=0)
        check_bounds("budget.max_train_frames", self.max_train_frames, ge=0)
        for item in self.overrides:
            if "=" not in item:
                raise ConfigError(f"budget.overrides: {item!r} is not key=value")

    def resume_overrides(self) -> dict[str, Any]:
        """What a resumed run is continued to, as typed overrides of its stored config (the rest of
        its config lives in the run): the step budget."""
        return {"optim": {"epochs": self.epochs}, "loop": {"max_steps_per_epoch": self.steps_per_epoch}}

    def train_overrides(self, seed: int) -> dict[str, Any]:
        """The typed overrides of a new run's preset for one seed (``load_train_config``): the budget, the
        seed, no validation (the study evaluates every split itself, once, after training), then
        :attr:`overrides`, which win."""
        budget = merge_dicts(
            self.resume_overrides(),
            {"data": {"max_train_frames": self.max_train_frames, "val_splits": []}, "loop": {"seed": seed}},
        )
        return merge_dicts(budget, parse_overrides(self.overrides))


STUDY_PREDICTOR = PredictorConfig(top_k=None, depth_preference=PAPER_DEPTH_PREFERENCE)
"""The dump's predictor: every grasp (no top-k) and the paper's argmax decode, so that the rows compare
the networks as the paper does; the rest is the predictor's own defaults (the collision filter at
``COLLISION_THRESH``, NMS, the empty-table check, GraspNet's gripper)."""
LEGACY_PREDICTOR_KEYS = ("collision_thresh", "depth_preference")
"""``eval`` keys of older study YAMLs (and of the shipped ones) that are :class:`PredictorConfig` fields
now; ``collision_thresh < 0`` meant no collision filter (``predictor.collision_thresh: null``)."""


@dataclass(frozen=True)
class EvalSettings:
    """How each trained run is dumped and scored.

    Attributes:
        edge_only: also score edge-only AP (Table III; needs the label images).
        edge_px: the edge band of the edge-only AP, pixels ≥ 0 (``edgegrasp.eval.edge.EDGE_PX`` by default).
        threads: torch CPU threads of the dump (1 is often fastest on a busy machine).
        predictor: the dump's predictor settings, :data:`STUDY_PREDICTOR` by default. A YAML gives only
            the keys it changes (``predictor: {collision_thresh: 0.02}``); the others stay the study's, not
            :class:`PredictorConfig`'s (the paper's decode, no top-k). ``eval.collision_thresh`` (< 0 =
            off) and ``eval.depth_preference``, the keys of older study YAMLs, still mean these.
    """

    edge_only: bool = True
    edge_px: float = EDGE_PX
    threads: int = 1
    predictor: PredictorConfig = field(default=STUDY_PREDICTOR)

    def __post_init__(self) -> None:
        check_edge_px(self.edge_px, "eval.edge_px")  # eval's own check: what it accepts, the study does
        check_bounds("eval.threads", self.threads, ge=1)

    @classmethod
    def migrate_config_dict(cls, data: Mapping[str, Any], path: str) -> Mapping[str, Any]:
        """``predictor`` as :data:`STUDY_PREDICTOR` with the given keys on top, and the older flat keys
        :data:`LEGACY_PREDICTOR_KEYS` moved into it (a ``predictor`` key given beside one wins).

        Raises:
            ConfigError: ``predictor`` is not a mapping, ``collision_thresh`` is not a number.
        """
        given = data.get("predictor", {})
        if isinstance(given, PredictorConfig):
            return data
        if not isinstance(given, Mapping):
            raise ConfigError(f"config {path}.predictor: expected a mapping of PredictorConfig fields, got "
                              f"{given!r}")
        legacy = {k: data[k] for k in LEGACY_PREDICTOR_KEYS if k in data}
        if "collision_thresh" in legacy:
            thresh = legacy["collision_thresh"]
            if not is_number(thresh):
                raise ConfigError(f"config {path}.collision_thresh must be a number (< 0 = off), got "
                                  f"{thresh!r}")
            legacy["collision_thresh"] = None if thresh < 0 else thresh
        predictor = merge_dicts(merge_dicts(config_to_dict(STUDY_PREDICTOR), legacy), given)
        rest = {k: v for k, v in data.items() if k not in LEGACY_PREDICTOR_KEYS}
        return {**rest, "predictor": predictor}


@dataclass(frozen=True)
class StudyConfig:
    """One study: which models, trained how, scored where.

    Attributes:
        dataset: dataset root in the GraspNet-1Billion layout (train split + the test splits).
        size: model size of every variant (``tiny``, ``small``, ``paper``); also the training preset.
        variants: registered variants (rows), e.g. ``gsnet``, ``edgegrasp``; ``gsnet`` is the baseline.
        seeds: training seeds; every (variant, seed) is one run.
        splits: test splits (columns).
        budget: the training budget shared by every run.
        eval: dump and scoring settings.
        device: the training device (``None``: CUDA when available); the dump runs on the CPU.
    """

    dataset: str = ""
    size: str = "small"
    variants: tuple[str, ...] = ("gsnet", "gsnet_rgb", "edgegrasp_no_esea", "edgegrasp")
    seeds: tuple[int, ...] = (0, 1)
    splits: tuple[str, ...] = TEST_SPLITS
    budget: BudgetConfig = field(default_factory=BudgetConfig)
    eval: EvalSettings = field(default_factory=EvalSettings)
    device: str | None = None

    def __post_init__(self) -> None:
        if not self.dataset:
            raise ConfigError("dataset is not set (a dataset root, or --dataset on the command line)")
        if self.size not in SIZES:
            raise ConfigError(f"size {self.size!r} is not one of {list(SIZES)}")
        unknown = [v for v in self.variants if v not in VARIANTS]
        if unknown:
            raise ConfigError(f"unknown variant(s) {unknown}; registered: {list(VARIANTS)}")
        for name, values in (("variants", self.variants), ("seeds", self.seeds), ("splits", self.splits)):
            if not values:
                raise ConfigError(f"{name} is empty")
            if len(set(values)) != len(values):
                raise ConfigError(f"{name} has repeats: {list(values)}")
        bad = [s for s in self.splits if s not in TEST_SPLITS]
        if bad:
            raise ConfigError(f"split(s) {bad} are not test splits {list(TEST_SPLITS)}")

    @property
    def ordered_variants(self) -> list[str]:
        """The variants in the paper's row order (unknown-to-the-paper ones last, as given)."""
        known = [v for v in PAPER_ROW_ORDER if v in self.variants]
        return known + [v for v in self.variants if v not in PAPER_ROW_ORDER]

    def model_name(self, variant: str) -> str:
        """Registry name of a variant at this study's size, e.g. ``gsnet_small``."""
        return f"{variant}_{self.size}"

    def run_names(self) -> list[tuple[str, int, str]]:
        """``(variant, seed, run name)`` for every run, rows in paper order, seeds inner."""
        return [(v, s, f"{v}_seed{s}") for v in self.ordered_variants for s in self.seeds]

    def to_dict(self) -> dict[str, Any]:
        return config_to_dict(self)


def load_study_config(path: str | Path, overrides: dict[str, Any] | None = None) -> StudyConfig:
    """Read a study YAML; ``overrides`` (e.g. ``{"dataset": ...}`` from the command line) win.

    Raises:
        FileNotFoundError: no such file.  InputError: not YAML, an unknown key, a bad value.
    """
    data = load_yaml(path)
    data = merge_dicts(data, overrides or {})
    return config_from_dict(StudyConfig, data)


def check_dataset(cfg: StudyConfig) -> Path:
    """The dataset root, checked to exist before any run starts.

    Raises:
        InputError: the folder is missing.
    """
    root = Path(cfg.dataset).expanduser()
    if not root.is_dir():
        raise InputError(f"study dataset not found: {root}")
    return root
