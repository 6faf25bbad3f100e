"""One call in a fresh ``spawn`` child process that a Ctrl-C or SIGTERM of this one stops gracefully.

The study runs each stage so (a long study holds no memory between stages, a crash costs one stage).
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable

from edgegrasp.runtime.items import SPAWN


def run_in_child(target: Callable, args: tuple = (), *, name: str | None = None, stop_timeout_s: float = 120.0
                 ) -> int:
    """``target(*args)`` in a ``spawn`` child process; its exit code, 128 + N when signal N ended it.

    On Ctrl-C (or SIGTERM, within :func:`~edgegrasp.runtime.signals.stop_on_signals`) in this process the
    child is sent SIGINT (a terminal's Ctrl-C reached it already: the same request) and given
    ``stop_timeout_s`` to stop by itself (training finishes its step and saves there) before it is
    killed; then the interrupt goes on up.
    """
    child = SPAWN.Process(target=target, args=args, name=name)
    child.start()
    try:
        child.join()
    except KeyboardInterrupt:
        if child.is_alive() and child.pid is not None:
            os.kill(child.pid, signal.SIGINT)
        child.join(stop_timeout_s)
        if child.is_alive():
            child.kill()
            child.join()
        raise
    code = child.exitcode
    assert code is not None  # joined
    return 128 - code if code < 0 else code
