"""Atomic file writing: write a temp file in the target's directory, then ``os.replace`` it into place.

A reader never sees a half-written file, and an interrupted writer leaves the old file (or none) behind.
No fsync: this protects against killed processes (resumable jobs), not against power loss.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO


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
