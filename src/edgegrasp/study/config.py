"""What a study is: one YAML that names the dataset, the variants, the budget, the seeds and the splits.

``StudyConfig`` is the typed form of ``edgegrasp study CONFIG.yaml``. Every variant trains under the
same budget (``budget.epochs`` x ``budget.steps_per_epoch`` optimizer steps, one frame per step) and,
for a given seed, on the same samples in the same order (the training loop draws its samples from
``loop.seed``), so that the rows of the tables differ only in the model.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from edgegrasp.errors import InputError
from edgegrasp.models.registry import SIZES, VARIANTS
from edgegrasp.predictor_config import PAPER_DEPTH_PREFERENCE
from edgegrasp.utils.config import config_from_dict, config_to_dict, load_yaml, merge_dicts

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
        if self.epochs < 1:
            raise ValueError(f"budget.epochs must be >= 1, got {self.epochs}")
        if self.steps_per_epoch < 0 or self.max_train_frames < 0:
            raise ValueError("budget.steps_per_epoch and budget.max_train_frames must be >= 0")
        for item in self.overrides:
            if "=" not in item:
                raise ValueError(f"budget.overrides: {item!r} is not key=value")

    def resume_overrides(self) -> list[str]:
        """What ``edgegrasp train --resume`` is given: the step budget (the rest lives in the run)."""
        return [f"optim.epochs={self.epochs}", f"loop.max_steps_per_epoch={self.steps_per_epoch}"]

    def train_overrides(self, seed: int) -> list[str]:
        """The ``key=value`` list passed to ``edgegrasp train`` for one seed."""
        return [
            f"optim.epochs={self.epochs}",
            f"loop.max_steps_per_epoch={self.steps_per_epoch}",
            f"data.max_train_frames={self.max_train_frames}",
            f"loop.seed={seed}",
            "data.val_splits=[]",  # the study evaluates every split itself, once, after training
            *self.overrides,
        ]


@dataclass(frozen=True)
class EvalSettings:
    """How each trained run is dumped and scored.

    Attributes:
        edge_only: also score edge-only AP (Table III; needs the label images).
        edge_px: the edge band of the edge-only AP, pixels (``edgegrasp eval --edge-px``).
        collision_thresh: ``edgegrasp dump --collision-thresh`` (negative = no collision filter).
        threads: torch CPU threads of the dump (1 is often fastest on a busy machine).
        depth_preference: ``edgegrasp dump --depth-preference``; the paper's argmax decode (1) by
            default, so that the rows compare the networks as the paper does.
    """

    edge_only: bool = True
    edge_px: float = 10.0
    collision_thresh: float = 0.01
    threads: int = 1
    depth_preference: float = PAPER_DEPTH_PREFERENCE

    def __post_init__(self) -> None:
        if self.edge_px <= 0:
            raise ValueError(f"eval.edge_px must be > 0, got {self.edge_px}")
        if self.threads < 1:
            raise ValueError(f"eval.threads must be >= 1, got {self.threads}")
        if not 0 < self.depth_preference <= 1:
            raise ValueError(f"eval.depth_preference must be in (0, 1], got {self.depth_preference}")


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
        device: ``edgegrasp train --device`` (``None``: CUDA when available).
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
            raise ValueError("dataset is not set (a dataset root, or --dataset on the command line)")
        if self.size not in SIZES:
            raise ValueError(f"size {self.size!r} is not one of {list(SIZES)}")
        unknown = [v for v in self.variants if v not in VARIANTS]
        if unknown:
            raise ValueError(f"unknown variant(s) {unknown}; registered: {list(VARIANTS)}")
        for name, values in (("variants", self.variants), ("seeds", self.seeds), ("splits", self.splits)):
            if not values:
                raise ValueError(f"{name} is empty")
            if len(set(values)) != len(values):
                raise ValueError(f"{name} has repeats: {list(values)}")
        bad = [s for s in self.splits if s not in TEST_SPLITS]
        if bad:
            raise ValueError(f"split(s) {bad} are not test splits {list(TEST_SPLITS)}")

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
