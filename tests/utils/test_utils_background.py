"""BackgroundCall: value, exception and the inline path."""

from __future__ import annotations

import threading

import pytest

from edgegrasp.utils.background import BackgroundCall


def test_value_comes_back_from_another_thread():
    job = BackgroundCall(lambda a, b: (a + b, threading.current_thread()), 2, 3)
    value, thread = job.result()
    assert value == 5 and thread is not threading.current_thread()
    assert job.result()[0] == 5  # result() may be asked again


@pytest.mark.parametrize("inline", [False, True])
def test_exception_is_raised_in_the_caller(inline):
    def fail():
        raise ValueError("bad frame")

    job = BackgroundCall(fail, inline=inline)
    with pytest.raises(ValueError, match="bad frame"):
        job.result()
    with pytest.raises(ValueError, match="bad frame"):  # asked again: the same error, not a None value
        job.result()


def test_inline_runs_in_the_calling_thread():
    job = BackgroundCall(threading.current_thread, inline=True)
    assert job.result() is threading.current_thread()


def test_wait_neither_returns_nor_raises():
    def fail():
        raise ValueError("bad frame")

    job = BackgroundCall(fail)
    assert job.wait() is None
    with pytest.raises(ValueError, match="bad frame"):  # the error is kept for result()
        job.result()
