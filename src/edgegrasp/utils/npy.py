"""Reading one ``.npy`` array with a named error for every way the file can be bad.

``np.load`` raises ``ValueError``, ``OSError``, ``EOFError`` (an empty file), ``SyntaxError`` or
``tokenize.TokenError`` (a garbled header), ``UnicodeDecodeError``, ... and opens an ``.npz`` archive
saved under a ``.npy`` name without complaint; :func:`read_npy` turns each into the caller's error class
with the file named.
"""

from __future__ import annotations

import tokenize
from pathlib import Path

import numpy as np

from edgegrasp.errors import DatasetError, EdgeGraspError

NPY_READ_ERRORS = (ValueError, OSError, EOFError, SyntaxError, tokenize.TokenError, MemoryError)
"""What ``np.load(..., allow_pickle=False)`` raises on a corrupt, truncated or hostile file."""


def read_npy(path: str | Path, error: type[EdgeGraspError] = DatasetError, what: str = "a .npy array"
             ) -> np.ndarray:
    """The array in ``path`` (no pickles).

    Args:
        path: the file (it must exist; callers check and word "not found" themselves).
        error: the error class raised (``DatasetError``, ``InputError``, ``DumpError``, ...).
        what: what the file should hold, for the message (``"an (N, 17) grasp array"``).
    Raises:
        ``error``: unreadable, empty, truncated or garbled, or an ``.npz`` archive.
    """
    path = Path(path)
    try:
        array = np.load(path, allow_pickle=False)
    except NPY_READ_ERRORS as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise error(f"{path}: cannot be read as {what} ({type(exc).__name__}: {reason})") from exc
    if not isinstance(array, np.ndarray):  # np.load opens an .npz archive whatever the file's name
        keys = list(array.files)[:5]
        array.close()
        raise error(f"{path}: holds an .npz archive (arrays {keys}), not {what}; save it with np.save")
    return array
