"""``edgegrasp train --config NAME|file.yaml --dataset ROOT --out RUN_DIR [key=value ...]``.

NAME is a training preset (``tiny``, ``small``, ``paper``) or a model name (``gsnet_small`` = the
``small`` preset with that model). ``key=value`` overrides any field (``optim.epochs=3``,
``model.fusion.keys=point``, ``model_name=edgegrasp_no_esea_small``). Several GPUs:
``torchrun --nproc_per_node=4 -m edgegrasp.cli.main train ...``.

Ctrl-C or SIGTERM stops after the step in progress and saves ``checkpoints/last.pt`` there (a second
Ctrl-C stops at once, without saving); ``--resume`` then continues exactly as an uninterrupted run.
Exit codes: 0 done, 2 bad input (a named error), 130 after Ctrl-C, 143 after SIGTERM.

The graspness labels are cached per frame in ``DATASET/graspness/``; for a read-only dataset give
``--cache-dir DIR`` (config ``data.cache_dir``), or training stops with exit code 2 unless every
training frame is cached there already.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace

HELP = "train EdgeGrasp or a baseline/ablation variant"


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "train", help=HELP, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--config", default="small", help="preset (tiny/small/paper), model name or YAML file")
    p.add_argument("--dataset", required=True, help="dataset root in the GraspNet-1Billion layout")
    p.add_argument(
        "--extra-dataset",
        action="append",
        default=[],
        metavar="ROOT",
        help="another dataset whose train split joins the training frames (repeatable; "
        "config data.extra_train_datasets); validation stays on --dataset",
    )
    p.add_argument("--out", required=True, help="run folder (checkpoints, scalars, loss curve, validation)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument(
        "--cache-dir",
        default=None,
        help="folder for the graspness cache (default: DATASET/graspness; needed for a read-only dataset)",
    )
    p.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: CUDA when available)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("overrides", nargs="*", metavar="key=value", help="config overrides")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from edgegrasp.train.config import load_train_config
    from edgegrasp.train.interrupt import TrainingInterrupted
    from edgegrasp.train.run import fit, resolve_run_config
    from edgegrasp.utils.outputs import check_output_dir

    check_output_dir(args.out, "--out")  # a file in the way or a read-only folder: a named error, now
    cfg = None if args.resume else load_train_config(args.config, args.overrides)
    cfg = resolve_run_config(cfg, Path(args.out), args.resume, args.overrides if args.resume else [])
    if args.cache_dir is not None:  # not a key=value override: a path is not parsed as YAML
        cfg = replace(cfg, data=replace(cfg.data, cache_dir=str(Path(args.cache_dir).expanduser())))
    if args.extra_dataset:
        extra = tuple(str(Path(root).expanduser()) for root in args.extra_dataset)
        cfg = replace(cfg, data=replace(cfg.data, extra_train_datasets=extra))
    main_process = int(os.environ.get("RANK", "0")) == 0  # under torchrun only the first one reports
    try:
        result = fit(
            cfg, args.dataset, args.out, resume=args.resume, device=args.device, progress=not args.no_progress
        )
    except TrainingInterrupted as stop:
        if main_process:
            _report_interrupt(stop, args)
        return stop.exit_code
    if not main_process:
        return 0
    print(result.summary())
    for epoch, aps in sorted(result.validation.items()):
        print(f"epoch {epoch} validation: {json.dumps({s: round(r['AP'], 2) for s, r in aps.items()})}")
    return 0


def _report_interrupt(stop, args: argparse.Namespace) -> None:
    resume = f"edgegrasp train --dataset {args.dataset} --out {args.out} --resume"
    if stop.checkpoint is None:
        print(f"{stop}; nothing to resume: start again with the same command", file=sys.stderr)
    elif stop.saved:
        print(f"stopped at step {stop.step}, saved {stop.checkpoint}; resume with: {resume}", file=sys.stderr)
    else:
        print(
            f"stopped at once; {stop.checkpoint} holds step {stop.step}; resume with: {resume}",
            file=sys.stderr,
        )
