"""Stopping a training run at a step boundary on Ctrl-C (SIGINT) or SIGTERM (a batch scheduler's stop).

While training steps run, the first signal only sets a flag: the step in progress finishes (optimiser
step, counters, scalars), the loop stops there and ``fit`` saves ``last.pt`` with the model, optimiser,
scheduler, AMP scaler, step counter and RNG states of that boundary, so that ``--resume`` continues
exactly as if nothing had happened. A second signal more than :data:`DUPLICATE_WINDOW_S` after the first
stops at once without saving (the previous checkpoint stays). Outside the steps (validation, which
starts after the epoch's checkpoints are written) a signal stops at once: nothing is lost.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

log = logging.getLogger(__name__)

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""Signals that stop training at the next step boundary."""
DUPLICATE_WINDOW_S = 1.0
"""A repeat signal this soon after the first is the same request (a terminal's Ctrl-C reaches every
process of its group, and ``torchrun`` forwards it to its workers); a later one stops at once."""


class TrainingInterrupted(KeyboardInterrupt):
    """Training stopped on a signal (a ``KeyboardInterrupt``, so that callers catching Ctrl-C still do).

    Attributes:
        signal_number: the signal (``signal.SIGINT`` also for a ``KeyboardInterrupt`` from elsewhere).
        checkpoint: the checkpoint to resume from (``last.pt``), or None when there is none yet.
        step: the optimiser step that checkpoint holds (None without one).
        saved: whether ``checkpoint`` was written at the stop (False: stopped at once, it is older).
    """

    def __init__(self, signal_number: int, checkpoint: Path | None, step: int | None, saved: bool) -> None:
        self.signal_number, self.checkpoint, self.step, self.saved = signal_number, checkpoint, step, saved
        super().__init__(
            f"training stopped by {signal_name(signal_number)}"
            + (f"; resume from {checkpoint} (step {step})" if checkpoint else "; no checkpoint yet")
        )

    @property
    def exit_code(self) -> int:
        """128 + the signal number, as a shell reports a process ended by it (130 Ctrl-C, 143 SIGTERM)."""
        return 128 + int(self.signal_number)


def signal_name(signal_number: int) -> str:
    try:
        return signal.Signals(signal_number).name
    except ValueError:
        return f"signal {signal_number}"


class StopSignals:
    """Context manager: SIGINT and SIGTERM handlers that request a stop (see the module docstring).

    Handlers are installed only in the main thread (Python delivers signals there only); the previous
    handlers come back on exit.
    """

    def __init__(self) -> None:
        self.signal_number: int | None = None
        self._first_at = 0.0
        self._deferring = False
        self._previous: dict[int, object] = {}

    @property
    def requested(self) -> bool:
        """Whether a stop was requested (by a signal since entering)."""
        return self.signal_number is not None

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for signum in STOP_SIGNALS:
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    @contextmanager
    def deferred(self) -> Iterator[None]:
        """Within this block a (first) signal only sets the flag; outside it, it stops at once."""
        before, self._deferring = self._deferring, True
        try:
            yield
        finally:
            self._deferring = before

    def _handle(self, signum: int, frame) -> None:
        now = time.monotonic()
        if self.signal_number is None:
            self.signal_number, self._first_at = signum, now
            if self._deferring:
                log.warning(
                    "%s: stopping after this step and saving a checkpoint (a second signal stops at once "
                    "without saving)",
                    signal_name(signum),
                )
                return
            raise KeyboardInterrupt
        if now - self._first_at <= DUPLICATE_WINDOW_S:
            return
        log.warning("%s again: stopping at once, without saving", signal_name(signum))
        raise KeyboardInterrupt
