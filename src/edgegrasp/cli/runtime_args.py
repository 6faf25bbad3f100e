"""``--workers``, ``--executor local|ray`` and ``--ray-address``: where the items of a job run (``synth``,
``graspness``, ``eval``, ``dump``, ``simgrasp``, ``study``; ``--workers`` also ``pretrain corpus``),
declared once; docs/synth.md, "Running synth on a cluster".

The values go to the job's API function as one ``executor=`` (an ``edgegrasp.runtime.Executor``) and
from there to ``edgegrasp.runtime.run_items``.
"""

from __future__ import annotations

import argparse

from edgegrasp.errors import InputError
from edgegrasp.runtime.items import EXECUTORS, Executor


def worker_count(text: str) -> int:
    """``--workers``: a whole number ≥ 1 (argparse refuses anything else: exit 2)."""
    try:
        count = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}") from None
    if count < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {count}")
    return count


def add_workers_argument(p: argparse.ArgumentParser, each: str) -> None:
    """``--workers N``: the local executor's processes, each taking one ``each`` (``"scene"``) at a time."""
    p.add_argument("--workers", type=worker_count, default=1, metavar="N",
                   help=f"processes on this machine, each working on one {each} at a time (default 1)")


def add_executor_arguments(p: argparse.ArgumentParser, tasks: str, workers: bool = True,
                           local: str | None = None) -> None:
    """Add ``--workers`` (with ``workers``: the local executor's pool) and the two options to ``p``;
    ``tasks`` names what one process or one Ray task takes (``"scene"``); ``local`` says where the local
    executor runs them (default: ``--workers`` processes, or this process)."""
    if workers:
        add_workers_argument(p, tasks)
    if local is None:
        local = "this machine, --workers processes" if workers else "this process"
    p.add_argument("--executor", choices=EXECUTORS, default="local",
                   help=f"local: {local} (default); ray: one Ray task per {tasks} on a Ray cluster "
                   "(pip install 'edgegrasp[ray]'), the same files")
    p.add_argument("--ray-address", metavar="ADDRESS",
                   help="with --executor ray: the cluster to join, e.g. auto or ray://HEAD:10001 (default: "
                   "RAY_ADDRESS, else a new local Ray instance)")


def executor_from_args(args: argparse.Namespace) -> Executor:
    """The :class:`~edgegrasp.runtime.Executor` the options name, for the job's API function.

    Raises:
        InputError: ``--ray-address`` without ``--executor ray``.
    """
    if args.ray_address is not None and args.executor != "ray":
        raise InputError(f"--ray-address {args.ray_address} needs --executor ray")
    return Executor(args.executor, args.ray_address)
