"""Stopping a training run at a step boundary on Ctrl-C (SIGINT) or SIGTERM (a batch scheduler's stop).

While training steps run, the first signal only sets a flag: the step in progress finishes (optimiser
step, counters, scalars), the loop stops there and ``fit`` saves ``last.pt`` with the model, optimiser,
scheduler, AMP scaler, step counter and RNG states of that boundary, so that ``--resume`` continues
exactly as if nothing had happened. A second signal more than :data:`DUPLICATE_WINDOW_S` after the first
stops at once without saving (the previous checkpoint stays). Outside the steps (validation, which
starts after the epoch's checkpoints are written) a signal stops at once: nothing is lost.

The signal handling is :class:`edgegrasp.runtime.signals.StopSignals` (every job's); this module adds
what a stopped training run reports.
"""

from __future__ import annotations

from pathlib import Path

from edgegrasp.runtime.signals import DUPLICATE_WINDOW_S, STOP_SIGNALS, Interrupted, StopSignals, signal_name

__all__ = ["DUPLICATE_WINDOW_S", "STOP_SIGNALS", "StopSignals", "TrainingInterrupted", "signal_name"]


class TrainingInterrupted(Interrupted):
    """Training stopped on a signal (a ``KeyboardInterrupt``, so that callers catching Ctrl-C still do).

    Attributes:
        signal_number: the signal (``signal.SIGINT`` also for a ``KeyboardInterrupt`` from elsewhere).
        checkpoint: the checkpoint to resume from (``last.pt``), or None when there is none yet.
        step: the optimiser step that checkpoint holds (None without one).
        saved: whether ``checkpoint`` was written at the stop (False: stopped at once, it is older).
        exit_code: 128 + the signal number (130 Ctrl-C, 143 SIGTERM).
    """

    def __init__(self, signal_number: int, checkpoint: Path | None, step: int | None, saved: bool) -> None:
        self.checkpoint, self.step, self.saved = checkpoint, step, saved
        super().__init__(
            signal_number,
            f"training stopped by {signal_name(signal_number)}"
            + (f"; resume from {checkpoint} (step {step})" if checkpoint else "; no checkpoint yet"),
        )

    def __reduce__(self):
        return (type(self), (self.signal_number, self.checkpoint, self.step, self.saved))
