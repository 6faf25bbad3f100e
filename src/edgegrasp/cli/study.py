"""``edgegrasp study CONFIG --out STUDY_DIR [--dataset ROOT]``: the paper's Tables I-III, reproduced.

CONFIG is a study YAML or a shipped one (``small``: gsnet, gsnet_rgb, edgegrasp_no_esea, edgegrasp;
``full``: all six rows), see docs/study.md. Trains every (variant, seed) under the same budget, dumps
and scores each on every test split, and writes STUDY_DIR/tables.md, results.json and ap_chart.png.
Rerunning continues unfinished runs and skips finished ones; a finished study reruns nothing. A rerun
may add variants, seeds or splits (``full`` after ``small`` on the same folder trains only the new rows).
``--executor ray`` runs every (variant, seed) as one Ray task, the runs in parallel on the cluster.
"""

from __future__ import annotations

import argparse

from edgegrasp.cli.runtime_args import add_executor_arguments, executor_from_args
from edgegrasp.runtime.signals import exit_code

HELP = "train, dump and score several variants; write the paper's tables"


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "study", help=HELP, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("config", help="study YAML, or a shipped study name (small, full)")
    p.add_argument("--out", required=True, help="study folder (runs, dumps, evaluations, tables)")
    p.add_argument("--dataset", default=None, help="dataset root (overrides the config's dataset)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_executor_arguments(p, "run (its train, dump and eval, in order)", workers=False,
                           local="this machine, one stage after the other")
    p.set_defaults(func=run)


SHIPPED_STUDIES = ("small", "full")
"""Study configs in ``edgegrasp/configs/study/``."""


def run(args: argparse.Namespace) -> int:
    from importlib import resources
    from pathlib import Path

    from edgegrasp.errors import InputError
    from edgegrasp.study import load_study_config, run_study
    from edgegrasp.utils.outputs import check_output_dir

    executor = executor_from_args(args)
    overrides = {"dataset": args.dataset} if args.dataset else {}
    if args.config in SHIPPED_STUDIES:
        source = resources.files("edgegrasp").joinpath("configs", "study", f"{args.config}.yaml")
        with resources.as_file(source) as path:
            cfg = load_study_config(path, overrides)
    elif Path(args.config).is_file():
        cfg = load_study_config(args.config, overrides)
    else:
        raise InputError(
            f"study config {args.config!r}: no such file, and not one of {list(SHIPPED_STUDIES)}"
        )
    out = check_output_dir(args.out, "study folder")
    try:
        tables, ran = run_study(cfg, out, progress=not args.no_progress, executor=executor)
    except KeyboardInterrupt as stop:
        print(f"interrupted; continue with: edgegrasp study {args.config} --out {args.out}")
        return exit_code(stop)  # 130 for Ctrl-C, 143 for SIGTERM, as every other command
    print(f"{len(ran)} stage(s) run; tables -> {tables}")
    return 0
