"""``models/NNN/textured.sdf``: SDFGen / dex-net text format of a signed distance grid.

Line 1 ``nx ny nz``; line 2 the grid origin (minimum corner) ``ox oy oz`` in metres, model frame;
line 3 the voxel size in metres; then ``nx·ny·nz`` values, one per line, x fastest, then y, then z.
Negative inside. Grid point (i, j, k) sits at ``origin + voxel_size · (i, j, k)``.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from edgegrasp.errors import DatasetError, InputError
from edgegrasp.utils.atomic import write_bytes_atomic

SDF_VALUE_FORMAT = "%.9g"
"""Text format of one SDF value (metres): 9 significant digits keep float32 exactly."""


@dataclass(frozen=True)
class SdfGrid:
    """Signed distance grid.

    Attributes:
        values: (nx, ny, nz) float64 signed distance, metres, negative inside.
        origin: (3,) float64 position of grid point (0, 0, 0), metres, model frame.
        voxel_size: grid spacing, metres.
    """

    values: np.ndarray
    origin: np.ndarray
    voxel_size: float

    def __post_init__(self) -> None:
        v = np.asarray(self.values, dtype=np.float64)
        o = np.asarray(self.origin, dtype=np.float64).reshape(-1)
        if v.ndim != 3 or min(v.shape) < 1:
            raise InputError(f"SDF grid must be a non-empty (nx, ny, nz) array, got shape {v.shape}")
        if not np.isfinite(v).all():
            raise InputError("SDF grid contains NaN or inf")
        if o.shape != (3,) or not np.isfinite(o).all():
            raise InputError(f"SDF origin must be 3 finite numbers, got {o.tolist()}")
        if not (np.isfinite(self.voxel_size) and self.voxel_size > 0):
            raise InputError(f"SDF voxel_size must be a positive length in metres, got {self.voxel_size}")
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "origin", o)
        object.__setattr__(self, "voxel_size", float(self.voxel_size))


def write_sdf(path: str | Path, grid: SdfGrid) -> Path:
    """Write ``grid`` in SDFGen text format, atomically."""
    nx, ny, nz = grid.values.shape
    buf = io.BytesIO()
    header = f"{nx} {ny} {nz}\n" + " ".join(SDF_VALUE_FORMAT % c for c in grid.origin) + "\n"
    buf.write((header + SDF_VALUE_FORMAT % grid.voxel_size + "\n").encode())
    # (nz, ny, nx) C order = x fastest, then y, then z
    np.savetxt(buf, grid.values.transpose(2, 1, 0).reshape(-1), fmt=SDF_VALUE_FORMAT)
    return write_bytes_atomic(path, buf.getvalue())


def read_sdf(path: str | Path) -> SdfGrid:
    """Read an SDFGen text file; raises ``DatasetError`` naming the file when it is missing or malformed."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"SDF file not found: {path}")
    lines = path.read_text().split("\n", 3)
    try:
        dims = tuple(int(x) for x in lines[0].split())
        origin = np.array([float(x) for x in lines[1].split()])
        voxel = float(lines[2])
        values = np.array(lines[3].split(), dtype=np.float64) if len(lines) > 3 else np.zeros(0)
    except (ValueError, IndexError) as exc:
        raise DatasetError(f"{path}: not an SDFGen text file (dims, origin, voxel lines) ({exc})") from exc
    if len(dims) != 3 or values.size != int(np.prod(dims)):
        raise DatasetError(f"{path}: header says dims {dims} but the file holds {values.size} values")
    try:
        return SdfGrid(values.reshape(dims[::-1]).transpose(2, 1, 0), origin, voxel)
    except InputError as exc:
        raise DatasetError(f"{path}: {exc}") from exc
