"""Ctrl-C (SIGINT) and SIGTERM (a batch scheduler's or a session's stop) as one named interruption.

Two ways to stop, one exception:

* :func:`stop_on_signals`: within the block SIGTERM raises :class:`Interrupted` in the main thread as
  Ctrl-C raises ``KeyboardInterrupt`` (Python's default SIGTERM ends the process without running any
  ``finally``, so workers, child processes and temporary files would be left behind). Work runners
  (:func:`edgegrasp.runtime.run_items`) and the study use it.
* :class:`StopSignals`: the first signal only sets a flag inside :meth:`StopSignals.deferred` blocks (a
  training step finishes and saves there), a second one stops at once.

:class:`Interrupted` is a ``KeyboardInterrupt`` (callers catching Ctrl-C still do) that knows its
signal, and its :attr:`~Interrupted.exit_code` is what a shell reports for a process ended by it.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

log = logging.getLogger(__name__)

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""Signals that stop a run."""
DUPLICATE_WINDOW_S = 1.0
"""A repeat signal this soon after the first is the same request (a terminal's Ctrl-C reaches every
process of its group, and ``torchrun`` forwards it to its workers); a later one stops at once."""


def signal_name(signal_number: int) -> str:
    """``SIGINT``, ``SIGTERM``, ... (``signal N`` for a number that names none)."""
    try:
        return signal.Signals(signal_number).name
    except ValueError:
        return f"signal {signal_number}"


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal (a ``KeyboardInterrupt``, so that callers catching Ctrl-C still do).

    Attributes:
        signal_number: the signal (``signal.SIGINT`` also for a ``KeyboardInterrupt`` from elsewhere).
    """

    def __init__(self, signal_number: int = signal.SIGINT, message: str | None = None) -> None:
        self.signal_number = int(signal_number)
        super().__init__(*((message,) if message else ()))

    def __reduce__(self):  # picklable across processes with its signal and message
        return (type(self), (self.signal_number, *self.args))

    @property
    def exit_code(self) -> int:
        """128 + the signal number, as a shell reports a process ended by it (130 Ctrl-C, 143 SIGTERM)."""
        return 128 + int(self.signal_number)

    @classmethod
    def from_keyboard_interrupt(cls, exc: KeyboardInterrupt) -> Interrupted:
        """``exc`` itself when it is one already, else an ``Interrupted`` by SIGINT (Ctrl-C)."""
        return exc if isinstance(exc, Interrupted) else cls(signal.SIGINT, *exc.args[:1])


def exit_code(exc: KeyboardInterrupt) -> int:
    """The exit code of a run stopped by ``exc``: its signal's (143 SIGTERM), 130 for a plain Ctrl-C."""
    return int(getattr(exc, "exit_code", 128 + signal.SIGINT))


_received: list[int] = []
"""Stop signals received inside :func:`stop_on_signals` blocks (the last one matters)."""


def signal_count() -> int:
    """How many stop signals :func:`stop_on_signals` blocks of this process have received."""
    return len(_received)


def last_signal() -> int | None:
    """The last stop signal received in a :func:`stop_on_signals` block of this process, or None."""
    return _received[-1] if _received else None


@contextmanager
def stop_on_signals(what: str | None = None) -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Interrupted` (message ``"<what> stopped by SIGTERM"``)
    as Ctrl-C raises ``KeyboardInterrupt``.

    Only in the main thread (Python delivers signals there only), and not inside a block that stops on
    SIGTERM already (an enclosing one, training's :class:`StopSignals`): that handler does its job. The
    previous handler comes back on exit.
    """
    if threading.current_thread() is not threading.main_thread() or _stops(signal.getsignal(signal.SIGTERM)):
        yield
        return

    def handler(signum: int, frame: object) -> None:
        _received.append(signum)
        raise Interrupted(signum, f"{what} stopped by {signal_name(signum)}" if what else None)

    _STOP_HANDLERS.add(handler)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
        _STOP_HANDLERS.discard(handler)


_STOP_HANDLERS: set = set()
"""The handlers of the :func:`stop_on_signals` blocks open now."""


def _stops(handler: object) -> bool:
    """Whether ``handler`` stops a run already: an enclosing :func:`stop_on_signals` block's, or a
    :class:`StopSignals`' (training, whose stop must record its signal)."""
    return handler in _STOP_HANDLERS or isinstance(getattr(handler, "__self__", None), StopSignals)


def ignore_sigint() -> None:
    """Worker process initialiser: Ctrl-C is the main process's to handle (it stops the workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT within the block (main thread only): processes started here inherit it ignored
    through exec, so that a Ctrl-C while they start cannot print a traceback in them either."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class StopSignals:
    """Context manager: SIGINT and SIGTERM handlers that request a stop.

    Inside :meth:`deferred` blocks the first signal only sets the flag (:attr:`requested`): the work in
    progress finishes and the caller stops at its next boundary. A second signal more than
    :data:`DUPLICATE_WINDOW_S` after the first, or a first one outside such a block, raises
    :class:`Interrupted` at once. Handlers are installed only in the main thread; the previous handlers
    come back on exit.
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
            raise Interrupted(signum)
        if now - self._first_at <= DUPLICATE_WINDOW_S:
            return
        log.warning("%s again: stopping at once, without saving", signal_name(signum))
        raise Interrupted(signum)
