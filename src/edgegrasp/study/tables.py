"""The study's results in the paper's layout: Table I (AP), Table II (ablation), Table III (edge-only AP).

Every cell is the mean over the study's seeds with the sample standard deviation (``± s``; one seed
gives no spread and prints the mean alone); margins are differences of means to the baseline row.
"""

from __future__ import annotations

import json
import statistics
from dataclasses import dataclass, field
from pathlib import Path

from edgegrasp.study.config import BASELINE_VARIANT, StudyConfig
from edgegrasp.study.state import RunState, StudyError, StudyPaths
from edgegrasp.utils.atomic import write_text_atomic

METRICS = ("AP", "AP0.8", "AP0.4")
"""The columns of Table I per split (graspnetAPI's AP, and AP at friction 0.8 and 0.4)."""
SPLIT_TITLES = {"test_seen": "Seen", "test_similar": "Similar", "test_novel": "Novel"}
ABLATION = {
    "edgegrasp_no_strategy": ("✗", "✗"),
    "edgegrasp_no_esea": ("✓", "✗"),
    "edgegrasp": ("✓", "✓"),
}
"""Table II rows: variant -> (interior/exterior strategy, ESEA), as the paper marks them."""


@dataclass(frozen=True)
class RunResult:
    """One (variant, seed): its scores and its cost.

    Attributes:
        ap: split -> metric (``AP``, ``AP0.8``, ``AP0.4``) -> value, percent.
        edge_ap: split -> edge-only AP, percent (empty without edge-only evaluation).
        train_s: training wall time, seconds.  steps: optimizer steps trained.
        losses: loss term -> its mean over the last training epoch (``epoch/<term>`` of the run's
            ``scalars.csv``; empty when the run logged none).
    """

    variant: str
    seed: int
    ap: dict[str, dict[str, float]]
    edge_ap: dict[str, float] = field(default_factory=dict)
    train_s: float = 0.0
    steps: int = 0
    losses: dict[str, float] = field(default_factory=dict)


EPOCH_TAG = "epoch/"
"""Prefix of the per-epoch means in a run's ``scalars.csv`` (``epoch/loss``, ``epoch/score``, ...)."""


def last_epoch_losses(scalars_csv: Path) -> dict[str, float]:
    """term -> value of the last epoch's ``epoch/<term>`` rows of ``scalars.csv`` ({} if absent)."""
    import csv

    if not scalars_csv.is_file():
        return {}
    rows: dict[int, dict[str, float]] = {}
    with open(scalars_csv, newline="") as f:
        for row in csv.DictReader(f):
            tag = row.get("tag") or ""
            if tag.startswith(EPOCH_TAG):
                try:
                    rows.setdefault(int(row["epoch"]), {})[tag[len(EPOCH_TAG):]] = float(row["value"])
                except (KeyError, TypeError, ValueError):
                    continue  # a torn last line of an interrupted run
    return rows[max(rows)] if rows else {}


def _summary(path: Path, split: str) -> dict[str, float]:
    try:
        report = json.loads(path.read_text())
        row = report["summary"][split]
        return {m: float(row[m]) for m in METRICS}
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise StudyError(f"{path}: not an evaluation report with split {split!r} ({exc})") from exc


def collect_results(cfg: StudyConfig, paths: StudyPaths) -> list[RunResult]:
    """Read every run's evaluation reports (all stages must have finished)."""
    results = []
    for variant, seed, name in cfg.run_names():
        state = RunState.load(paths.state(name))
        ap = {s: _summary(paths.eval(name, s, edge=False), s) for s in cfg.splits}
        edge = {}
        if cfg.eval.edge_only:
            edge = {s: _summary(paths.eval(name, s, edge=True), s)["AP"] for s in cfg.splits}
        losses = last_epoch_losses(paths.run(name) / "scalars.csv")
        results.append(RunResult(variant, seed, ap, edge, state.train_s, state.steps, losses))
    return results


@dataclass(frozen=True)
class Stat:
    """Mean and sample standard deviation over seeds (``std`` is None for one seed)."""

    mean: float
    std: float | None

    @classmethod
    def of(cls, values: list[float]) -> Stat:
        return cls(statistics.fmean(values), statistics.stdev(values) if len(values) > 1 else None)

    def cell(self, fmt: str = ".2f") -> str:
        """``mean ± std`` in ``fmt`` (``.2f`` for AP; ``.3g`` for losses spanning 1e-3 to 1e3)."""
        return f"{self.mean:{fmt}}" if self.std is None else f"{self.mean:{fmt}} ± {self.std:{fmt}}"


def aggregate(results: list[RunResult]) -> dict[str, dict[str, Stat]]:
    """variant -> key -> Stat, keys ``<split>/<metric>``, ``<split>/edge``, ``train_s``, ``steps``."""
    by_variant: dict[str, list[RunResult]] = {}
    for r in results:
        by_variant.setdefault(r.variant, []).append(r)
    out: dict[str, dict[str, Stat]] = {}
    for variant, runs in by_variant.items():
        stats = {f"{s}/{m}": Stat.of([r.ap[s][m] for r in runs]) for s in runs[0].ap for m in METRICS}
        stats.update({f"{s}/edge": Stat.of([r.edge_ap[s] for r in runs]) for s in runs[0].edge_ap})
        terms = sorted({t for r in runs for t in r.losses})
        stats.update({f"loss/{t}": Stat.of([r.losses[t] for r in runs if t in r.losses]) for t in terms})
        stats["train_s"] = Stat.of([r.train_s for r in runs])
        stats["steps"] = Stat.of([float(r.steps) for r in runs])
        out[variant] = stats
    return out


def _margin(stats: dict[str, dict[str, Stat]], variant: str, key: str) -> str:
    if BASELINE_VARIANT not in stats or variant == BASELINE_VARIANT:
        return "—"
    delta = stats[variant][key].mean - stats[BASELINE_VARIANT][key].mean
    return f"{delta:+.2f}"


def paired_margins(results: list[RunResult], variant: str, split: str) -> list[tuple[int, float]]:
    """``(seed, AP of variant − AP of the baseline at that seed)`` for the seeds both were run with.

    A seed fixes the training samples of every variant (``budget``), so the per-seed differences are
    paired: their spread says how far the mean margin is from noise, which two unpaired stds do not.
    """
    base = {r.seed: r.ap[split]["AP"] for r in results if r.variant == BASELINE_VARIANT and split in r.ap}
    return [(r.seed, r.ap[split]["AP"] - base[r.seed])
            for r in sorted(results, key=lambda r: r.seed)
            if r.variant == variant and r.seed in base and split in r.ap]  # fmt: skip


def _paired_cell(pairs: list[tuple[int, float]]) -> str:
    """``+0.60 ± 2.37 (2/3 ≥ 0: +0.00, +3.21, -1.41)``: the paired mean ± sample std (the mean alone for
    one seed), how many seeds are at or above the baseline, and each seed's difference in seed order."""
    deltas = [d for _, d in pairs]
    if not deltas:
        return "—"
    at_or_above = sum(d >= 0 for d in deltas)
    listed = ", ".join(f"{d:+.2f}" for d in deltas)
    stat = Stat.of(deltas)
    spread = "" if stat.std is None else f" ± {stat.std:.2f}"
    return f"{stat.mean:+.2f}{spread} ({at_or_above}/{len(deltas)} ≥ 0: {listed})"


def _paired_section(cfg: StudyConfig, results: list[RunResult], variants: list[str]) -> list[str]:
    """Table II's margins seed by seed (only with more than one seed and the baseline in the study)."""
    others = [v for v in variants if v != BASELINE_VARIANT]
    if len(cfg.seeds) < 2 or BASELINE_VARIANT not in variants or not others:
        return []
    rows = [[v] + [_paired_cell(paired_margins(results, v, s)) for s in cfg.splits] for v in others]
    title = (f"## Margins over `{BASELINE_VARIANT}` seed by seed (paired: one seed, the same training "
             "samples; mean ± sample std of the differences, the seeds at or above, each seed's)")
    return ["", title, ""] + _table(["Method", *(f"{SPLIT_TITLES[s]} Δ AP" for s in cfg.splits)], rows)


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min"


def _edge_section(cfg: StudyConfig, stats: dict[str, dict[str, Stat]], variants: list[str]) -> list[str]:
    """Table III: the edge-only AP and its margin over the baseline."""
    lines = ["", f"## Table III — edge-only AP (grasps within {cfg.eval.edge_px:g} px of an edge)", ""]
    header = ["Method"] + [h for s in cfg.splits for h in (SPLIT_TITLES[s], "Δ")]
    rows = [
        [v] + [c for s in cfg.splits for c in (stats[v][f"{s}/edge"].cell(), _margin(stats, v, f"{s}/edge"))]
        for v in variants
    ]
    return lines + _table(header, rows)


def render_tables(cfg: StudyConfig, results: list[RunResult]) -> str:
    """The markdown of ``tables.md`` (deterministic: the same results give the same bytes)."""
    stats = aggregate(results)
    variants = [v for v in cfg.ordered_variants if v in stats]
    splits = list(cfg.splits)
    titles = [SPLIT_TITLES[s] for s in splits]
    b = cfg.budget
    lines = [
        f"# Study: {cfg.size} models, {len(cfg.seeds)} seed(s) {list(cfg.seeds)}",
        "",
        f"Dataset `{cfg.dataset}`; budget {b.epochs} epoch(s) x {b.steps_per_epoch or 'all'} steps "
        f"(batch 1, same samples for every variant at a given seed); "
        f"dump collision threshold {_collision_text(cfg.eval.predictor.collision_thresh)}. Cells: mean ± "
        "sample std over seeds, "
        "AP in percent (graspnetAPI's protocol).",
        "",
        "## Table I — AP on the test splits",
        "",
    ]
    header = ["Method"] + [f"{t} {m}" for t in titles for m in METRICS] + ["train time", "steps"]
    rows = [
        [v]
        + [stats[v][f"{s}/{m}"].cell() for s in splits for m in METRICS]
        + [_minutes(stats[v]["train_s"].mean), f"{stats[v]['steps'].mean:.0f}"]
        for v in variants
    ]
    lines += _table(header, rows)
    lines += ["", f"## Table II — ablation, AP and margin over `{BASELINE_VARIANT}`", ""]
    header = ["Method", "Strategy", "ESEA"] + [h for t in titles for h in (f"{t} AP", "Δ")]
    rows = []
    for v in variants:
        strategy, esea = ABLATION.get(v, ("—", "—"))
        cells = [c for s in splits for c in (stats[v][f"{s}/AP"].cell(), _margin(stats, v, f"{s}/AP"))]
        rows.append([v, strategy, esea, *cells])
    lines += _table(header, rows)
    lines += _paired_section(cfg, results, variants)
    if cfg.eval.edge_only:
        lines += _edge_section(cfg, stats, variants)
    terms = sorted({k[len("loss/"):] for v in variants for k in stats[v] if k.startswith("loss/")})
    if terms:
        title = "## Training losses — each term's last-epoch mean (seeds_valid: valid seeds per frame)"
        lines += ["", title, ""]
        rows = [[v] + [stats[v][f"loss/{t}"].cell(".3g") if f"loss/{t}" in stats[v] else "—" for t in terms]
                for v in variants]  # fmt: skip
        lines += _table(["Method", *terms], rows)
    lines += ["", "## Runs", ""]
    header = ["Run", "steps", "train time"] + [f"{t} AP" for t in titles]
    rows = [
        [f"{r.variant} seed {r.seed}", str(r.steps), _minutes(r.train_s)]
        + [f"{r.ap[s]['AP']:.2f}" for s in splits]
        for r in results
    ]
    lines += _table(header, rows)
    lines += ["", "![AP per split](ap_chart.png)", ""]
    return "\n".join(lines)


def draw_chart(cfg: StudyConfig, results: list[RunResult], path: Path) -> Path:
    """Grouped bars: AP per split (groups) and variant (bars), error bars = std over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    stats = aggregate(results)
    variants = [v for v in cfg.ordered_variants if v in stats]
    splits = list(cfg.splits)
    width = 0.8 / len(variants)
    fig, ax = plt.subplots(figsize=(2.2 + 1.6 * len(splits), 3.6), dpi=120)
    x = np.arange(len(splits))
    for i, v in enumerate(variants):
        means = [stats[v][f"{s}/AP"].mean for s in splits]
        stds = [stats[v][f"{s}/AP"].std or 0.0 for s in splits]
        ax.bar(x + (i - (len(variants) - 1) / 2) * width, means, width, yerr=stds, capsize=3, label=v)
    ax.set_xticks(x, [SPLIT_TITLES[s] for s in splits])
    ax.set_ylabel("AP (%)")
    ax.set_title(f"{cfg.size} models, {len(cfg.seeds)} seed(s)")
    # below the axes: inside, it covers the error bars of whichever group lies under it
    ax.legend(fontsize=7, ncol=min(3, len(variants)), loc="upper center", bbox_to_anchor=(0.5, -0.1),
              frameon=False)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, metadata={"Software": None}, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(path)
    return path


def write_outputs(cfg: StudyConfig, results: list[RunResult], root: Path) -> Path:
    """``results.json``, ``tables.md`` and ``ap_chart.png`` in ``root``; returns the tables' path."""
    payload = {
        "config": cfg.to_dict(),
        "runs": [r.__dict__ for r in results],
    }
    write_text_atomic(root / "results.json", json.dumps(payload, indent=1, sort_keys=True) + "\n")
    draw_chart(cfg, results, root / "ap_chart.png")
    return write_text_atomic(root / "tables.md", render_tables(cfg, results))


def _collision_text(thresh: float | None) -> str:
    """The dump's collision threshold as the tables state it (``off`` without the filter)."""
    return "off" if thresh is None else f"{thresh}"
