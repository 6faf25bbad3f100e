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


NPY_MAGIC = b"\x93NUMPY"
"""The first bytes of every ``.npy`` file."""


def decode_npy(data: bytes, name: str, error: type[EdgeGraspError] = DatasetError,
               what: str = "a .npy array") -> np.ndarray:
    """The array in the bytes of an ``.npy`` file (an upload), read without trusting its header: no
    pickles, no object or structured dtypes, and the header's shape must match the bytes that follow
    (``np.load`` of a stream would allocate whatever size a hostile header claims first).

    Raises:
        ``error``: not an ``.npy`` file, a garbled header, a dtype that is not plain numbers / bool, or a
            shape the data does not fill (``name`` is named).
    """
    import io

    stream = io.BytesIO(data)
    try:
        version = np.lib.format.read_magic(stream)
        read_header = {(1, 0): np.lib.format.read_array_header_1_0,
                       (2, 0): np.lib.format.read_array_header_2_0}.get(version)
        if read_header is None:
            raise ValueError(f"unsupported .npy version {version}")
        shape, fortran, dtype = read_header(stream)
    except NPY_READ_ERRORS as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise error(f"{name}: cannot be read as {what} ({type(exc).__name__}: {reason})") from exc
    if dtype.hasobject or dtype.fields is not None or dtype.kind not in "biuf":
        raise error(f"{name}: holds dtype {dtype}, not {what} of plain numbers")
    count = int(np.prod(shape, dtype=np.int64)) if shape else 1
    body = memoryview(data)[stream.tell():]
    if count < 0 or len(body) != count * dtype.itemsize:
        raise error(f"{name}: the header announces shape {shape} of {dtype} ({count * dtype.itemsize} "
                    f"bytes) but {len(body)} bytes follow; truncated or not {what}")
    array = np.frombuffer(body, dtype=dtype, count=count)
    return array.reshape(shape, order="F" if fortran else "C").copy()
