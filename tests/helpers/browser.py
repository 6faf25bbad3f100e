"""A real headless Chromium (Debian's ``chromium`` package) for the viewer's tests, offline.

Every run blocks all host names (``--host-resolver-rules``), so a page that fetched anything would fail to
load it; WebGL runs on SwiftShader (CPU), as on a machine without a GPU.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

CHROMIUM_ENV = "EDGEGRASP_CHROMIUM"
"""Environment variable naming the Chromium binary (default: ``chromium`` or ``chromium-browser`` on PATH)."""
RUN_TIMEOUT_S = 120.0
"""Longest one headless run may take (a busy 2-core machine: 3-10 s)."""
VIRTUAL_TIME_MS = 5000
"""Virtual time the page gets before the DOM is dumped or the screenshot taken."""


def chromium_binary() -> str | None:
    env = os.environ.get(CHROMIUM_ENV)
    if env:
        return env if Path(env).is_file() else None
    return shutil.which("chromium") or shutil.which("chromium-browser")


def chromium_missing() -> str | None:
    """Why the browser tests cannot run (a skip reason), or None."""
    if chromium_binary() is None:
        return (f"no headless Chromium (apt-get install chromium, or set {CHROMIUM_ENV}): the viewer's "
                "in-browser tests need a real browser")
    return None


def _run(url: str, *extra: str) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory(prefix="edgegrasp-chromium-") as profile:
        cmd = [chromium_binary(), "--headless", "--no-sandbox", "--no-first-run", "--disable-extensions",
               "--use-angle=swiftshader", "--enable-unsafe-swiftshader", f"--user-data-dir={profile}",
               "--host-resolver-rules=MAP * ~NOTFOUND", f"--virtual-time-budget={VIRTUAL_TIME_MS}", *extra,
               url]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=RUN_TIMEOUT_S, check=False)


def dump_dom(page: Path, fragment: str = "") -> str:
    """The page's DOM after its scripts ran (``--dump-dom``)."""
    done = _run(page.resolve().as_uri() + fragment, "--dump-dom")
    if done.returncode != 0 or "<html" not in done.stdout:
        raise AssertionError(f"chromium --dump-dom failed ({done.returncode}): {done.stderr[-2000:]}")
    return done.stdout


def screenshot(page: Path, png: Path, width: int = 1000, height: int = 700) -> Path:
    """A ``width`` x ``height`` screenshot of the page."""
    done = _run(page.resolve().as_uri(), f"--screenshot={png}", f"--window-size={width},{height}")
    if done.returncode != 0 or not png.is_file():
        raise AssertionError(f"chromium --screenshot failed ({done.returncode}): {done.stderr[-2000:]}")
    return png
