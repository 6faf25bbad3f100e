"""Atomic file writing: write a temp file in the target's directory, then ``os.replace`` it into place.

A reader never sees a half-written file, and an interrupted writer leaves the old file (or none) behind.
No fsync: this protects against killed processes (resumable jobs), not against power loss. The file gets
the mode a plain ``open`` would give it (0666 less the umask), not ``mkstemp``'s private 0600, so that
datasets and results stay readable for the other users the umask allows.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

NEW_FILE_MODE = 0o666
"""Mode of a new file before the umask, as ``open(path, "w")`` creates it."""
PROC_STATUS = Path("/proc/self/status")
"""Linux: holds this process's umask (read without changing it, unlike ``os.umask``)."""


def current_umask() -> int:
    """This process's umask (from ``/proc/self/status`` where Linux has it, else by setting it back)."""
    try:
        for line in PROC_STATUS.read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextmanager
def atomic_write(path: str | Path, mode: str = "wb") -> Iterator[IO]:
    """Open a temp file next to ``path`` for writing; on success rename it onto ``path``.

    Parent directories are created as needed. On an exception the temp file is removed and ``path``
    is left untouched.

    Args:
        path: final file path.
        mode: ``"wb"`` (binary) or ``"w"`` (text, UTF-8).
    Yields:
        The open temp file object.
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_write: mode must be 'wb' or 'w', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, NEW_FILE_MODE & ~current_umask())  # mkstemp makes it 0600
        with os.fdopen(fd, mode, **({"encoding": "utf-8"} if mode == "w" else {})) as f:
            yield f
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns ``path`` as a ``Path``."""
    with atomic_write(path, "wb") as f:
        f.write(data)
    return Path(path)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically; returns ``path`` as a ``Path``."""
    with atomic_write(path, "w") as f:
        f.write(text)
    return Path(path)
