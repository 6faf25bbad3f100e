"""A read-only folder for output-path tests, also where the tests run as root."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

READ_ONLY_MODE = 0o555
"""r-x for everyone: files cannot be created inside."""


def read_only_folder(path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Create ``path`` as a read-only folder and return it.

    Root ignores the mode bits, so there ``os.access`` is patched to report the folder not writable (the
    checks of ``edgegrasp.utils.outputs`` ask it). Give the mode back (``path.chmod(0o755)``) before the
    test's temporary folder is removed if the test writes nothing there.
    """
    path.mkdir()
    path.chmod(READ_ONLY_MODE)
    if os.access(path, os.W_OK):
        real_access = os.access
        monkeypatch.setattr(os, "access", lambda p, mode: str(p) != str(path) and real_access(p, mode))
    return path
