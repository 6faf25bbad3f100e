"""Reading a MATLAB ``.mat`` file (``scipy.io.loadmat``) with a named error for every way it can be bad.

scipy's MAT 5 reader trusts the byte counts in the file: a corrupt count (one flipped bit in a
``meta.mat``) makes its C code read past the data and crash the process with a segmentation fault,
which no ``except`` catches. :func:`load_mat` therefore walks the file's element tags first (sizes
only, no values) and refuses a file whose elements do not nest inside each other and the file; then it
lets scipy parse it, turning whatever scipy raises into the caller's error class with the file named.
"""

from __future__ import annotations

import io
import struct
import zlib
from pathlib import Path

import numpy as np
import scipy.io

from edgegrasp.errors import DatasetError, EdgeGraspError

MAT5_HEADER_BYTES = 128
"""Text, subsystem offset, version and endian indicator of a MAT 5 file."""
MAT5_ENDIAN = {b"IM": "<", b"MI": ">"}
"""Endian indicator (bytes 126–127) as read → struct byte order."""
MI_MATRIX = 14
"""Data type of an array element (its body is a list of sub-elements)."""
MI_COMPRESSED = 15
"""Data type of a zlib-compressed element (its inflated body is one element)."""
MI_UINT32 = 6
"""Data type of an array's flags sub-element."""
MI_TYPES = frozenset({1, 2, 3, 4, 5, 6, 7, 9, 12, 13, 14, 15, 16, 17, 18})
"""The MAT 5 data types (miINT8 … miUTF32); scipy's C reader indexes tables by them unchecked."""
MX_CLASSES = range(1, 18)
"""The MAT 5 array classes (mxCELL … mxOPAQUE), the low byte of an array's first flags word."""
MX_CHAR, MX_SPARSE = 4, 5
"""Array classes with a fixed layout besides the numeric ones."""
MX_NUMERIC = range(6, 16)
"""mxDOUBLE … mxUINT64: flags, dimensions, name, real part [, imaginary part]."""
COMPLEX_FLAG = 0x800
"""Bit of the first flags word that announces an imaginary part."""
MI_INT32 = 5
"""Data type of the dimensions sub-element."""
MI_ITEM_BYTES = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 9: 8, 12: 8, 13: 8, 16: 1, 17: 2, 18: 4}
"""Bytes per value of each numeric / text data type."""
PLAIN_SUBELEMENTS = 4
"""Sub-elements of a real numeric or char array: flags, dimensions, name, data."""
SPARSE_SUBELEMENTS = 6
"""Sub-elements of a real sparse array: flags, dimensions, name, row indices, column starts, data."""
ARRAY_FLAGS_BYTES = 8
"""Size of the array flags sub-element."""
TAG_BYTES = 8
"""A full element tag: type and byte count."""
SMALL_DATA_BYTES = 4
"""Largest payload of a small data element (type and size packed in the first 4 tag bytes)."""
MAX_NESTING = 32
"""Cells and structs nest arrays; deeper than this is taken to be corruption."""
MAX_INFLATED_BYTES = 1 << 30
"""A compressed element inflating beyond this (1 GiB) is refused (a GraspNet meta file is a few kB)."""


def _fail(error: type[EdgeGraspError], path: Path | str, where: int, text: str) -> EdgeGraspError:
    return error(f"{path}: corrupt .mat file (element at byte {where}: {text})")


def _inflate(data: bytes, where: int, path: Path | str, error: type[EdgeGraspError]) -> bytes:
    inflater = zlib.decompressobj()
    try:
        inner = inflater.decompress(data, MAX_INFLATED_BYTES)
    except zlib.error as exc:
        raise _fail(error, path, where, f"compressed data that does not inflate ({exc})") from exc
    if inflater.unconsumed_tail:
        raise _fail(error, path, where, f"inflates beyond {MAX_INFLATED_BYTES} bytes")
    return inner


def _check_tag(data: bytes, order: str, pos: int, end: int, path: Path | str, error: type[EdgeGraspError],
               flags_expected: bool | None) -> tuple[int, int, int, int]:
    """Check the element whose tag is at ``pos``; return (type, bytes, payload offset, end of body).

    ``flags_expected``: True for an array's first sub-element, False for the others, None at top level.
    """
    kind, nbytes = struct.unpack(order + "II", data[pos:pos + TAG_BYTES])
    small = kind >> 16
    kind = kind & 0xFFFF if small else kind
    if kind not in MI_TYPES:
        raise _fail(error, path, pos, f"unknown data type {kind}")
    if small:  # small data element: size in the upper half, type in the lower, payload in the tag
        if small > SMALL_DATA_BYTES or flags_expected:
            raise _fail(error, path, pos, f"a small element of {small} bytes where it cannot be")
        return kind, small, pos + 4, pos + TAG_BYTES
    body, body_end = pos + TAG_BYTES, pos + TAG_BYTES + nbytes
    if body_end > end:
        raise _fail(error, path, pos, f"claims {nbytes} bytes, {end - body} are left")
    if flags_expected:
        mx_class = data[body] if order == "<" else data[body + 3]  # low byte of the first flags word
        if kind != MI_UINT32 or nbytes != ARRAY_FLAGS_BYTES or mx_class not in MX_CLASSES:
            raise _fail(error, path, pos, f"array flags of type {kind}, {nbytes} bytes, class {mx_class}")
    if kind == MI_COMPRESSED and flags_expected is not None:
        raise _fail(error, path, pos, "a compressed element inside an array")
    return kind, nbytes, body, body_end


def _expected_parts(mx_class: int, imaginary: bool) -> int | None:
    """Sub-elements an array of this class has (None: cells, structs, objects, whose parts vary)."""
    if mx_class in MX_NUMERIC or mx_class == MX_CHAR:
        return PLAIN_SUBELEMENTS + (imaginary and mx_class != MX_CHAR)
    if mx_class == MX_SPARSE:
        return SPARSE_SUBELEMENTS + imaginary
    return None


def _check_array(subs: list[tuple[int, int, int]], data: bytes, order: str, where: int, path: Path | str,
                 error: type[EdgeGraspError]) -> None:
    """Check an array's sub-elements ``(type, bytes, payload offset)`` against its class and dimensions:
    scipy's C reader takes the complex flag and the dimensions on trust too."""
    if not subs:
        return  # an empty array element
    flags = struct.unpack(order + "I", data[subs[0][2]:subs[0][2] + 4])[0]
    mx_class = flags & 0xFF
    expected = _expected_parts(mx_class, bool(flags & COMPLEX_FLAG))
    if expected is None:
        return  # their parts are arrays, checked on their own
    if len(subs) != expected:
        raise _fail(error, path, where, f"an array of class {mx_class} in {len(subs)} parts, not {expected}")
    kind, nbytes, body = subs[1]
    if kind != MI_INT32 or nbytes < 2 * 4 or nbytes % 4:
        raise _fail(error, path, where, "array dimensions that are not two or more int32")
    dims = struct.unpack(f"{order}{nbytes // 4}i", data[body:body + nbytes])
    if min(dims) < 0:
        raise _fail(error, path, where, f"negative array dimensions {list(dims)}")
    count = int(np.prod(np.array(dims, dtype=np.int64)))
    for kind, nbytes, _ in subs[3:] if mx_class in MX_NUMERIC else ():  # UTF-8 text varies in length
        if nbytes != count * MI_ITEM_BYTES.get(kind, 0):
            raise _fail(error, path, where, f"{nbytes} data bytes of type {kind} for dimensions {list(dims)}")


def _check_elements(data: bytes, start: int, end: int, order: str, path: Path | str,
                    error: type[EdgeGraspError], depth: int, in_array: bool) -> None:
    """Check that the elements in ``data[start:end]`` each fit in it; recurse into arrays."""
    if depth > MAX_NESTING:
        raise _fail(error, path, start, f"arrays nested deeper than {MAX_NESTING}")
    pos = start
    subs: list[tuple[int, int, int]] = []
    while pos < end:
        if end - pos < TAG_BYTES:
            if in_array:
                raise _fail(error, path, pos, f"{end - pos} stray bytes where a tag should be")
            return  # trailing bytes after the last variable: scipy stops there too
        flags_expected = not subs if in_array else None
        kind, nbytes, body, body_end = _check_tag(data, order, pos, end, path, error, flags_expected)
        subs.append((kind, nbytes, body))
        padded = min(body_end + (-(body_end - pos) % TAG_BYTES), end)
        if kind == MI_MATRIX:
            _check_elements(data, body, body_end, order, path, error, depth + 1, in_array=True)
        elif kind == MI_COMPRESSED:  # not padded; its inflated body is one top-level element
            inner = _inflate(data[body:body_end], pos, path, error)
            _check_elements(inner, 0, len(inner), order, path, error, depth + 1, in_array=False)
            padded = body_end
        pos = padded
    if in_array:
        _check_array(subs, data, order, start, path, error)


def check_mat5(data: bytes, path: Path | str, error: type[EdgeGraspError] = DatasetError) -> None:
    """Refuse a MAT 5 file whose element sizes are inconsistent (other versions are left to scipy).

    Raises:
        ``error``: a tag's byte count runs past its parent or the file, or an array lacks its flags.
    """
    order = MAT5_ENDIAN.get(data[126:128]) if len(data) >= MAT5_HEADER_BYTES else None
    if order is None:
        return  # MAT 4 (or not a MAT file at all): scipy reads or refuses it
    _check_elements(data, MAT5_HEADER_BYTES, len(data), order, path, error, depth=0, in_array=False)


def load_mat(path: str | Path, keys: list[str] | None = None, error: type[EdgeGraspError] = DatasetError
             ) -> dict:
    """``scipy.io.loadmat`` of ``path`` (only ``keys`` when given), checked first (see the module).

    Raises:
        ``error``: unreadable, corrupt or not a ``.mat`` file (the path is named).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise error(f"{path}: cannot be read ({exc.strerror or exc})") from exc
    return load_mat_bytes(data, str(path), keys, error)


def load_mat_bytes(data: bytes, name: str, keys: list[str] | None = None,
                   error: type[EdgeGraspError] = DatasetError) -> dict:
    """:func:`load_mat` of a file's bytes (an upload); ``name`` is what messages call it."""
    check_mat5(data, name, error)
    try:
        return scipy.io.loadmat(io.BytesIO(data), variable_names=keys)  # the bytes checked, not a re-read
    except Exception as exc:  # scipy raises ValueError, TypeError, MatReadError, ... on a corrupt file
        raise error(f"{name}: cannot be read as a .mat file ({type(exc).__name__}: {exc})") from exc
