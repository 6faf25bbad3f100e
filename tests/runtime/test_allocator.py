"""The malloc thresholds: raised once on glibc, left alone when turned off."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from edgegrasp.runtime import allocator

PROBE = "from edgegrasp.runtime.allocator import keep_freed_memory as k; print(k(), k())"


def _probe(**env) -> str:
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, check=True,
                         env={**os.environ, **env})
    return out.stdout.strip()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt is Linux's")
def test_raised_once_on_glibc_and_off_by_the_variable():
    glibc = os.confstr("CS_GNU_LIBC_VERSION") if hasattr(os, "confstr") else None
    expected = "True True" if glibc else "False False"
    assert _probe() == expected  # the second call answers from the first
    assert _probe(**{allocator.OFF_VARIABLE: "0"}) == "False False"

