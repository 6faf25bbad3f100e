"""The ``edgegrasp`` command line: ``edgegrasp <command> [options]``.

Each subcommand lives in its own module ``edgegrasp.cli.<name>`` exposing
``add_parser(subparsers) -> None`` (which sets ``func``) — parse, build a config, call the library. The
module states its one-line ``HELP`` and its ``DESCRIPTION`` (or uses its docstring) as constants below
its imports, so that ``add_parser`` opens with one call and the help text reads at the top.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from edgegrasp import __version__
from edgegrasp.errors import EdgeGraspError
from edgegrasp.runtime.signals import exit_code

INTERRUPTED_EXIT_CODE = 130
"""Exit code after Ctrl-C (128 + SIGINT), as shells report it."""
SUBCOMMANDS = (
    "demo", "predict", "serve", "view", "dump", "synth", "graspness", "pretrain", "train", "eval", "study",
    "simgrasp", "primitives",
)
"""Modules under ``edgegrasp.cli``; a name whose module is not present yet is skipped."""


def requested_command(argv: list[str]) -> str | None:
    """The subcommand named in ``argv`` (its first word that is not an option), if it is one of ours."""
    word = next((a for a in argv if not a.startswith("-")), None)
    return word if word in SUBCOMMANDS else None


def build_parser(commands: tuple[str, ...] = SUBCOMMANDS) -> argparse.ArgumentParser:
    """The parser with the subcommands ``commands`` (importing only their modules: ``edgegrasp predict``
    does not pay for ``eval``'s dataset readers)."""
    parser = argparse.ArgumentParser(
        prog="edgegrasp",
        description="7-DoF parallel-jaw grasp detection from one RGB-D frame (EdgeGrasp).",
    )
    parser.add_argument("--version", action="version", version=f"edgegrasp {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in commands:
        try:
            module = importlib.import_module(f"edgegrasp.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"edgegrasp.cli.{name}":
                continue
            raise
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    command = requested_command(argv)
    parser = build_parser((command,) if command else SUBCOMMANDS)
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s"
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except (EdgeGraspError, FileNotFoundError, ValueError) as exc:
        print(f"edgegrasp {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as stop:  # Ctrl-C or SIGTERM: a line, not a traceback (resumable jobs say so)
        print(f"edgegrasp {args.command}: interrupted", file=sys.stderr)
        return exit_code(stop)  # 130, or 143 for SIGTERM (edgegrasp.runtime.Interrupted)


if __name__ == "__main__":
    sys.exit(main())
