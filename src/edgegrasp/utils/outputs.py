"""Output paths checked before a job starts, and write failures turned into named errors.

A command that writes its results at the end (``eval``) or after loading a model (``predict``,
``demo``) checks its ``--out`` first, so that a file in the way, a path under a file or a read-only
folder is an :class:`~edgegrasp.errors.OutputError` (exit code 2) in a second, not a traceback after
the work. The checks create nothing: a run refused for a bad input leaves no empty folder behind.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

from edgegrasp.errors import OutputError

WRITE_ACCESS = os.W_OK | os.X_OK
"""What a folder must grant to create files in it."""


def _existing_ancestor(path: Path) -> Path:
    """``path`` itself or its nearest ancestor that exists (``/`` at the latest)."""
    for candidate in (path, *path.parents):
        if candidate.exists():
            return candidate
    return Path(path.anchor or ".")


def check_output_dir(path: str | Path, what: str = "output folder") -> Path:
    """Check that ``path`` is, or can be created as, a folder this process can write files in.

    Args:
        path: the folder.
        what: how messages call it (e.g. ``"--out"``).
    Returns:
        ``path`` as a ``Path``.
    Raises:
        OutputError: ``path`` is a file; a component above it is a file; or the folder (or the nearest
            existing one above it) is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{what} {path} is a file, not a folder; give a folder (it is created if needed)")
    base = _existing_ancestor(path.absolute())
    if not base.is_dir():
        raise OutputError(f"{what} {path} cannot be created: {base} is a file, not a folder")
    if not os.access(base, WRITE_ACCESS):
        where = "" if base == path.absolute() else f" (its nearest existing folder {base} is read-only)"
        raise OutputError(f"{what} {path} is not writable{where}: permission denied")
    return path


def check_output_file(path: str | Path, what: str = "output file") -> Path:
    """Check that a file can be written at ``path`` (it may exist and is then replaced).

    Raises:
        OutputError: ``path`` is a folder, or its folder cannot be created or written (see
            :func:`check_output_dir`).
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{what} {path} is a folder; give a file name")
    check_output_dir(path.parent, f"the folder of {what} {path}")
    return path


def describe_os_error(exc: OSError) -> str:
    """``"permission denied"``, ``"no space left on device"``, ...: the reason, without Python's repr."""
    if exc.errno is not None and exc.errno in errno.errorcode:
        return os.strerror(exc.errno).lower()
    return str(exc) or type(exc).__name__


@contextmanager
def output_errors(what: str | Path) -> Iterator[None]:
    """Turn an ``OSError`` raised while writing ``what`` into an :class:`OutputError` that names it."""
    try:
        yield
    except OutputError:
        raise
    except OSError as exc:
        target = exc.filename or what
        raise OutputError(f"cannot write {target}: {describe_os_error(exc)}") from exc


@contextmanager
def open_output_file(path: str | Path, mode: str = "wb", what: str = "output file") -> Iterator[IO]:
    """:func:`~edgegrasp.utils.atomic.atomic_write` with the target checked first and every write
    failure one :class:`OutputError` that names ``path`` (not the temporary file beside it).

    Raises:
        OutputError: ``path`` is a folder or under a file, its folder is read-only, or the write fails
            (disk full, ...); ``path`` is then left as it was.
    """
    from edgegrasp.utils.atomic import atomic_write

    path = check_output_file(path, what)
    try:
        with atomic_write(path, mode) as f:
            yield f
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError(f"cannot write {what} {path}: {describe_os_error(exc)}") from exc
