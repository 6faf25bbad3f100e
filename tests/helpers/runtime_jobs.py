"""Module-level work items for tests/runtime (a spawn pool's workers import them by name)."""

from __future__ import annotations

import os
import time
from pathlib import Path


def square(x: int) -> int:
    return x * x

def pid_and_square(x: int) -> tuple[int, int]:
    return os.getpid(), x * x

def fail_at(bad: int, x: int) -> int:
    """``x``, or a ZeroDivisionError at item ``bad`` (items after it are slow, so that they are pending)."""
    if x == bad:
        raise ZeroDivisionError(f"boom at {x}")
    time.sleep(0.2)
    return x

def mark_and_fail_at(folder: str, bad: int, x: int) -> int:
    """:func:`fail_at` that first writes ``folder/<x>.started``: which items ran at all."""
    Path(folder, f"{x}.started").touch()
    return fail_at(bad, x)


def mark_and_wait(folder: str, x: int) -> int:
    """Write ``folder/<x>.pid`` (the worker's pid), then sleep long: an item that is in flight."""
    Path(folder, f"{x}.pid").write_text(str(os.getpid()))
    time.sleep(60)
    return x

class Offset:
    """A per-process function (built once per process): adds ``offset``, says which process it ran in."""

    built_in: list[int] = []

    def __init__(self, offset: int) -> None:
        self.offset = offset
        self.pid = os.getpid()

    def __call__(self, x: int) -> tuple[int, int]:
        return self.pid, x + self.offset


def failing_stage(stage, log) -> int:
    """A study launcher (``Launcher``) whose every stage fails with exit 1, writing one line to its log."""
    with open(log, "a") as out:
        out.write("this stage fails\n")
    return 1
