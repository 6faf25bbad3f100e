"""Run one function in a second thread while the caller goes on (numpy, PIL and torch release the GIL in
their heavy loops, so on a multi-core CPU the two overlap).

A plain thread per call rather than a pool: nothing to shut down, and nothing left half-alive in a process
forked from this one (a ``ThreadPoolExecutor`` created before ``fork`` never runs work in the child).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Generic, TypeVar

_T = TypeVar("_T")


class BackgroundCall(Generic[_T]):
    """``fn(*args)``, started now in a daemon thread (or run at once when ``inline``).

    :meth:`result` waits for it and returns its value, or raises its exception in the caller's thread.
    """

    def __init__(self, fn: Callable[..., _T], *args, inline: bool = False) -> None:
        self._value: _T | None = None
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None
        if inline:
            self._run(fn, args)
        else:
            self._thread = threading.Thread(target=self._run, args=(fn, args), daemon=True,
                                            name=f"edgegrasp-{getattr(fn, '__name__', 'call')}")
            self._thread.start()

    def _run(self, fn: Callable[..., _T], args: tuple) -> None:
        try:
            self._value = fn(*args)
        except BaseException as exc:  # handed to the caller by result()
            self._error = exc

    def wait(self) -> None:
        """Wait for the call to end, without its value or exception (cleanup after another error)."""
        if self._thread is not None:
            self._thread.join()

    def result(self) -> _T:
        """The call's return value (waits for it); re-raises the call's exception."""
        self.wait()
        if self._error is not None:
            raise self._error
        return self._value  # type: ignore[return-value]
