"""``--executor local|ray`` and ``--ray-address``: where the items of a job run (``synth``, ``graspness``,
``eval``, ``dump``, ``simgrasp``), declared once; docs/synth.md, "Running synth on a cluster".

The values go to the job's API function as ``executor=`` / ``ray_address=`` and from there to
``edgegrasp.runtime.run_items``.
"""

from __future__ import annotations

import argparse

from edgegrasp.errors import InputError
from edgegrasp.runtime.items import EXECUTORS


def add_executor_arguments(p: argparse.ArgumentParser, tasks: str, local: str = "this machine, --workers "
                           "processes") -> None:
    """Add both options to ``p``; ``tasks`` names what becomes one Ray task (``"scene"``), ``local``
    what the local executor is."""
    p.add_argument("--executor", choices=EXECUTORS, default="local",
                   help=f"local: {local} (default); ray: one Ray task per {tasks} on a Ray cluster "
                   "(pip install 'edgegrasp[ray]'), the same files")
    p.add_argument("--ray-address", metavar="ADDRESS",
                   help="with --executor ray: the cluster to join, e.g. auto or ray://HEAD:10001 (default: "
                   "RAY_ADDRESS, else a new local Ray instance)")


def executor_options(args: argparse.Namespace) -> dict:
    """``{"executor": ..., "ray_address": ...}`` for the job's API function.

    Raises:
        InputError: ``--ray-address`` without ``--executor ray``.
    """
    if args.ray_address is not None and args.executor != "ray":
        raise InputError(f"--ray-address {args.ray_address} needs --executor ray")
    return {"executor": args.executor, "ray_address": args.ray_address}
