"""Simulated grasping big enough to trust (issue 22): the model, the ground-truth oracle and random
grasps on the same scenes in one run, pooled SR / CR with 95 % Wilson intervals, a chart.

    python benchmarks/simgrasp_benchmark.py --out BENCH \
        --set plain=DATA_PLAIN:test_novel --set bins=DATA_BINS:test_novel \
        --set ordered=DATA_PLAIN:test_novel:random \
        [--checkpoint CKPT] [--max-scenes 40] [--predictors model,oracle,random] [--threads 1]

A set is ``NAME=DATASET:SPLIT`` (clutter removal, paper Table IV) or ``NAME=DATASET:SPLIT:ORDER``
(ordered grasping with target masks, Table V; ORDER ``random`` or object ids). Each (set, predictor) is
one ``edgegrasp simgrasp`` run into ``BENCH/NAME/PREDICTOR/`` (its report.md, report.json, contact
sheet); simgrasp resumes scene by scene, so rerunning this command continues where it stopped.
Afterwards ``BENCH/benchmark.md`` / ``benchmark.json`` hold one row per (set, predictor) and
``BENCH/benchmark.png`` the pooled SR and CR with their intervals.

The sets (issue 22's floors ask ≥ 40 scenes each; ≥ 20 for ordered grasping) are made with ``synth``.
The ``benchmark`` recipe gives 1/6 of its scenes to each test split (``--scenes 240``: 120 train, then
40 test_seen, 40 test_similar, 40 test_novel, ids 200–239), so ``--scene-range 200:240`` makes only the
40 novel-object scenes (and only their objects), one view each::

    edgegrasp synth DATA_PLAIN --preset benchmark --appearance plain --scenes 240 --views 1 \
        --resolution 640x360 --scene-range 200:240 --workers 2
    edgegrasp synth DATA_BINS --preset benchmark --appearance random --scenes 240 --views 1 \
        --resolution 640x360 --scene-range 200:240 --workers 2

(``--appearance random`` puts a quarter of its scenes in bins; ``fixtures.json`` makes simgrasp replay
them). The simulator's settings are simgrasp's defaults: this script never changes them.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from edgegrasp.cli.simgrasp import float_or_off
from edgegrasp.utils.atomic import write_text_atomic
from edgegrasp.utils.stats import wilson_interval

PREDICTORS = ("model", "oracle", "random")


@dataclass(frozen=True)
class BenchSet:
    name: str
    dataset: Path
    split: str
    order: str | None

    @classmethod
    def parse(cls, text: str) -> BenchSet:
        name, sep, rest = text.partition("=")
        parts = rest.split(":")
        if not sep or not name or len(parts) not in (2, 3) or not all(parts):
            raise SystemExit(f"--set must be NAME=DATASET:SPLIT[:ORDER], got {text!r}")
        return cls(name, Path(parts[0]), parts[1], parts[2] if len(parts) == 3 else None)


EPISODE_RULES = (
    "max_approach_deg",
    "check_executed_opening",
    "collision_clearance",
    "collision_voxel",
    "collision_fallback",
    "max_contact_angle_deg",
    "occlusion_depth",
    "vertical_within_deg",
    "square_within_deg",
    "centre_between_fingers",
    "centre_across_view_deg",
    "stability_model",
    "lift_above_table",
    "oracle_candidates",
    "lift_turn_within_deg",
    "open_wide",
    "rules",
)
"""simgrasp's episode rules the benchmark passes on (as ``--max-approach-deg`` …), to every predictor."""


def episode_flags(args, defaults: dict) -> list[str]:
    """The simgrasp flags of the episode rules given away from their ``defaults`` (a switch alone, a value
    after its flag): every predictor runs under the same ones."""
    flags = []
    for name in EPISODE_RULES:
        value = getattr(args, name)
        if value == defaults[name]:
            continue
        flag = "--" + name.replace("_", "-")
        flags += [flag] if value is True else [flag, str(value)]
    return flags


def run_one(s: BenchSet, predictor: str, out: Path, args) -> dict:
    """One simgrasp run (resumed when its folder holds one); its report.json summary."""
    cmd = [
        sys.executable, "-m", "edgegrasp.cli.main", "simgrasp",
        "--dataset", str(s.dataset), "--split", s.split, "--predictor", predictor,
        "--out", str(out), "--seed", str(args.seed), "--no-progress",
    ]  # fmt: skip
    if args.max_scenes:
        cmd += ["--max-scenes", str(args.max_scenes)]
    cmd += episode_flags(args, args.rule_defaults)
    if s.order:
        cmd += ["--order", s.order]
    if predictor == "model":
        cmd += ["--threads", str(args.threads)]
        if args.checkpoint:
            cmd += ["--checkpoint", str(args.checkpoint)]
    print(f"[{s.name} / {predictor}] {' '.join(cmd[2:])}", flush=True)
    done = subprocess.run(cmd, check=False)
    if done.returncode != 0:
        raise SystemExit(f"[{s.name} / {predictor}] simgrasp exited {done.returncode}; see {out}")
    return json.loads((out / "report.json").read_text())["summary"]


def row(s: BenchSet, predictor: str, summary: dict) -> dict:
    attempts, successes, objects = summary["attempts"], summary["successes"], summary["objects"]
    return {
        "set": s.name,
        "mode": "ordered" if s.order else "clutter",
        "predictor": predictor,
        "scenes": summary["scenes"],
        "objects": objects,
        "attempts": attempts,
        "successes": successes,
        "sr": successes / attempts if attempts else 0.0,
        "sr_ci95": list(wilson_interval(successes, attempts)),
        "cr": min(1.0, successes / objects) if objects else 0.0,
        "cr_ci95": list(wilson_interval(min(successes, objects), objects)),
        "failures": summary["failures"],
    }


def markdown(rows: list[dict], header: dict) -> str:
    lines = ["# simgrasp benchmark", ""] + [f"- {k}: `{v}`" for k, v in header.items()] + [""]
    lines += [
        "| set | mode | predictor | scenes | objects | attempts | SR [95 % CI] | CR [95 % CI] | failures |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        fail = ", ".join(f"{k} {v}" for k, v in r["failures"].items() if v)
        lines.append(
            f"| {r['set']} | {r['mode']} | {r['predictor']} | {r['scenes']} | {r['objects']} "
            f"| {r['attempts']} "
            f"| {100 * r['sr']:.1f} % [{100 * r['sr_ci95'][0]:.1f}, {100 * r['sr_ci95'][1]:.1f}] "
            f"| {100 * r['cr']:.1f} % [{100 * r['cr_ci95'][0]:.1f}, {100 * r['cr_ci95'][1]:.1f}] | {fail} |"
        )
    lines += [
        "",
        "SR = successes / attempts, CR = successes / objects (targets when ordered), pooled over the "
        "set's scenes; intervals: Wilson score, attempts counted as independent trials.",
    ]
    return "\n".join(lines) + "\n"


def chart(rows: list[dict], path: Path, highlight: str = "model") -> None:
    """Bars of pooled SR and CR with their intervals; the rows of predictor ``highlight`` in blue."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    labels = [f"{r['set']}\n{r['predictor']}" for r in rows]
    x = np.arange(len(rows))
    for ax, key in zip(axes, ("sr", "cr")):
        vals = np.array([r[key] for r in rows]) * 100
        lo = vals - np.array([r[f"{key}_ci95"][0] for r in rows]) * 100
        hi = np.array([r[f"{key}_ci95"][1] for r in rows]) * 100 - vals
        colors = ["tab:blue" if r["predictor"] == highlight else "tab:gray" for r in rows]
        ax.bar(x, vals, yerr=[lo, hi], color=colors, capsize=3)
        ax.set_xticks(x, labels, fontsize=7)
        ax.set_title(f"pooled {key.upper()} (95 % Wilson)")
        ax.set_ylim(0, 105)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("%")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options (the episode rules among them, :data:`EPISODE_RULES`)."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--set", action="append", required=True, help="NAME=DATASET:SPLIT[:ORDER]")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--checkpoint", type=Path, default=None, help="model checkpoint (default: shipped)")
    ap.add_argument("--predictors", default=",".join(PREDICTORS), help="comma-separated subset")
    ap.add_argument("--max-scenes", type=int, default=40, help="first N scenes of each set (0 = all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1, help="torch threads of the model runs")
    ap.add_argument("--max-approach-deg", type=float, default=None,
                    help="the episodes' approach-angle selection (simgrasp --max-approach-deg), for every "
                         "predictor (default: the score order)")
    ap.add_argument("--check-executed-opening", action="store_true",
                    help="simgrasp --check-executed-opening, for every predictor")
    ap.add_argument("--collision-clearance", type=float, default=0.0,
                    help="simgrasp --collision-clearance (m), for every predictor (default 0)")
    ap.add_argument("--collision-voxel", type=float, default=None,
                    help="simgrasp --collision-voxel (m), for every predictor (default: simgrasp's)")
    ap.add_argument("--collision-fallback", default=None,
                    help="simgrasp --collision-fallback, for every predictor (default: simgrasp's)")
    ap.add_argument("--occlusion-depth", type=float, default=0.0,
                    help="simgrasp --occlusion-depth (m), for every predictor (default 0)")
    ap.add_argument("--max-contact-angle-deg", type=float, default=None,
                    help="simgrasp --max-contact-angle-deg, for every predictor (default: off)")
    ap.add_argument("--vertical-within-deg", type=float, default=None,
                    help="simgrasp --vertical-within-deg, for every predictor (default: off)")
    ap.add_argument("--square-within-deg", type=float, default=None,
                    help="simgrasp --square-within-deg, for every predictor (default: off)")
    ap.add_argument("--centre-between-fingers", type=float, default=None,
                    help="simgrasp --centre-between-fingers (m), for every predictor (default: off)")
    ap.add_argument("--centre-across-view-deg", type=float, default=None,
                    help="simgrasp --centre-across-view-deg, for every predictor (default: off)")
    ap.add_argument("--stability-model", type=Path, default=None,
                    help="simgrasp --stability-model (a scripts/fit_stability.py JSON), for every predictor "
                         "(default: off)")
    ap.add_argument("--lift-above-table", type=float, default=None,
                    help="simgrasp --lift-above-table (m), for every predictor (default: off)")
    ap.add_argument("--rules", choices=("none", "recommended"), default="none",
                    help="simgrasp --rules: recommended = the rules chosen on the tuning scenes, for every "
                         "predictor (a rule also given keeps its value; default: none)")
    ap.add_argument("--lift-turn-within-deg", type=float, default=None,
                    help="simgrasp --lift-turn-within-deg, for every predictor (default: off)")
    ap.add_argument("--open-wide", type=float_or_off, default=None,
                    help="simgrasp --open-wide (m, or none), for every predictor (default: simgrasp's)")
    ap.add_argument("--oracle-candidates", type=int, default=50,
                    help="simgrasp --oracle-candidates: the oracle's label grasps the exact sweep examines "
                         "(default 50)")
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    args.rule_defaults = {name: ap.get_default(name) for name in EPISODE_RULES}
    sets = [BenchSet.parse(t) for t in args.set]
    predictors = [p for p in args.predictors.split(",") if p]
    unknown = sorted(set(predictors) - set(PREDICTORS))
    if unknown:
        raise SystemExit(f"--predictors: unknown {unknown}; choose from {list(PREDICTORS)}")
    rows = []
    for s in sets:
        for p in predictors:
            rows.append(row(s, p, run_one(s, p, args.out / s.name / p, args)))
    header = {
        "checkpoint": str(args.checkpoint or "shipped"),
        "max_scenes": args.max_scenes,
        "seed": args.seed,
        **{name: getattr(args, name) for name in EPISODE_RULES},
        "sets": {s.name: f"{s.dataset}:{s.split}" + (f":{s.order}" if s.order else "") for s in sets},
    }
    args.out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out / "benchmark.md", markdown(rows, header))
    write_text_atomic(args.out / "benchmark.json", json.dumps({"settings": header, "rows": rows}, indent=1))
    chart(rows, args.out / "benchmark.png")
    print(markdown(rows, header))
    return 0


if __name__ == "__main__":
    sys.exit(main())
