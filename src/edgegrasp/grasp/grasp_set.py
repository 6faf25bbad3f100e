"""``GraspSet``: the one grasp container inside edgegrasp.

The 17-column graspnetAPI array ``[score, width, height, depth, R (9, row-major), t (3), object_id]``
is the exchange format at the edges (``from_array`` / ``to_array`` / ``save_npy`` / ``load_npy``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from edgegrasp.errors import DatasetError, InputError
from edgegrasp.utils.npy import read_npy
from edgegrasp.utils.outputs import open_output_file

GRASP_ARRAY_LEN = 17
"""Columns of graspnetAPI's GraspGroup array."""
WIDTH_COLUMN = 1
"""Column of the opening width in that array."""
ORTHONORMAL_TOL = 1e-3
"""Largest accepted |RᵀR − I| entry and |det R − 1|; float32 dumps sit near 1e-6."""
OBJECT_ID_LIMIT = np.iinfo(np.int32).max
"""Largest accepted |object id| (GraspNet's are 0–87, −1 for predictions); beyond it a corrupt value."""
RIGID_BOTTOM_ROW = np.array([0.0, 0.0, 0.0, 1.0])
"""Last row of a homogeneous rigid transform."""


@dataclass(frozen=True, eq=False)
class GraspSet:
    """N parallel-jaw grasps, all in one frame (normally the camera frame), metres.

    Attributes:
        scores: (N,) float64, higher is better.
        widths: (N,) float64 opening width, m, ≥ 0.
        heights: (N,) float64 finger height, m (GraspNet: 0.02).
        depths: (N,) float64 approach depth, m (fingertips sit at ``t + depth * R[:, 0]``).
        rotations: (N, 3, 3) float64; columns are the gripper's approach (x), closing (y) and
            height (z) axes.
        translations: (N, 3) float64 grasp centres, m.
        object_ids: (N,) int64; −1 for predictions.
    """

    scores: np.ndarray
    widths: np.ndarray
    heights: np.ndarray
    depths: np.ndarray
    rotations: np.ndarray
    translations: np.ndarray
    object_ids: np.ndarray

    def __post_init__(self) -> None:
        n = np.asarray(self.scores).reshape(-1).shape[0]
        specs = {
            "scores": ((n,), np.float64),
            "widths": ((n,), np.float64),
            "heights": ((n,), np.float64),
            "depths": ((n,), np.float64),
            "rotations": ((n, 3, 3), np.float64),
            "translations": ((n, 3), np.float64),
            "object_ids": ((n,), np.int64),
        }
        for name, (shape, dtype) in specs.items():
            value = np.asarray(getattr(self, name))
            if value.shape != shape:
                raise InputError(f"GraspSet.{name}: expected shape {shape}, got {value.shape}")
            if name == "object_ids":
                if (not np.all(np.isfinite(value)) or np.any(value != np.round(value))
                        or np.any(np.abs(value) > OBJECT_ID_LIMIT)):
                    raise InputError("GraspSet.object_ids: must be finite integers of magnitude ≤ "
                                     f"{OBJECT_ID_LIMIT}")
                value = np.round(value).astype(np.int64)
            else:
                # always a private copy: a view would let the caller change a "frozen" set, and
                # setflags below would otherwise make the caller's own array read-only
                value = np.array(value, dtype=dtype, copy=True)
                bad = ~np.isfinite(value)
                if bad.any():
                    rows = np.unique(np.nonzero(bad.reshape(n, -1))[0])[:5].tolist()
                    raise InputError(f"GraspSet.{name}: NaN or inf at grasp(s) {rows}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if n and (self.widths < 0).any():
            rows = np.nonzero(self.widths < 0)[0][:5].tolist()
            raise InputError(f"GraspSet.widths: negative width at grasp(s) {rows}")
        if n:
            r = self.rotations
            err = np.abs(np.einsum("nji,njk->nik", r, r) - np.eye(3)).max(axis=(1, 2))
            det_err = np.abs(np.linalg.det(r) - 1.0)
            bad = (err > ORTHONORMAL_TOL) | (det_err > ORTHONORMAL_TOL)
            if bad.any():
                rows = np.nonzero(bad)[0][:5].tolist()
                raise InputError(
                    f"GraspSet.rotations: not a proper orthonormal rotation at grasp(s) {rows} "
                    f"(max |RᵀR−I| = {err[bad].max():.3g}, tolerance {ORTHONORMAL_TOL})"
                )

    # ------------------------------------------------------------------ construction
    @classmethod
    def empty(cls) -> GraspSet:
        return cls.from_array(np.zeros((0, GRASP_ARRAY_LEN)))

    @classmethod
    def from_array(cls, array: np.ndarray, clip_negative_widths: bool = False) -> GraspSet:
        """From graspnetAPI's (N, 17) array ``[score, width, height, depth, R row-major (9), t (3), id]``.

        ``clip_negative_widths`` sets negative widths to 0 instead of refusing them (as graspnetAPI's
        evaluator does with a dump).
        """
        a = np.asarray(array)
        if a.ndim != 2 or a.shape[1] != GRASP_ARRAY_LEN:
            raise InputError(
                f"grasp array: expected shape (N, {GRASP_ARRAY_LEN}) "
                f"[score, width, height, depth, R(9), t(3), object_id], got {a.shape}"
            )
        if not np.issubdtype(a.dtype, np.number) or np.iscomplexobj(a):
            raise InputError(f"grasp array: expected a real numeric dtype, got {a.dtype}")
        with np.errstate(invalid="ignore"):  # a signalling NaN (random bytes) warns; it is refused below
            a = a.astype(np.float64)
        if clip_negative_widths:
            a[:, WIDTH_COLUMN] = np.maximum(a[:, WIDTH_COLUMN], 0.0)  # NaN stays NaN (and is refused)
        return cls(
            scores=a[:, 0],
            widths=a[:, 1],
            heights=a[:, 2],
            depths=a[:, 3],
            rotations=a[:, 4:13].reshape(-1, 3, 3),
            translations=a[:, 13:16],
            object_ids=a[:, 16],
        )

    @classmethod
    def load_npy(cls, path: str | Path, error: type[InputError] = InputError,
                 clip_negative_widths: bool = False) -> GraspSet:
        """Read an (N, 17) ``.npy`` written by :meth:`save_npy` or graspnetAPI.

        Args:
            path: the file.
            error: the class of the error for a bad file (``eval``'s ``DumpError``, ...).
            clip_negative_widths: set negative widths to 0 instead of refusing them (graspnetAPI's
                evaluator does so with a dump).
        Raises:
            DatasetError: no file at ``path`` (a ``FileNotFoundError``).
            ``error``: empty, truncated or not a ``.npy`` file, an ``.npz`` archive, or not valid grasps:
                wrong shape or dtype, NaN / inf, a rotation that is not one (the message names the file).
        """
        path = Path(path)
        if not path.is_file():
            raise DatasetError(f"grasp file not found: {path}")
        array = read_npy(path, error, f"a plain numeric (N, {GRASP_ARRAY_LEN}) .npy array")
        try:
            return cls.from_array(array, clip_negative_widths)
        except InputError as exc:
            raise error(f"{path}: {exc}") from exc

    @classmethod
    def concatenate(cls, sets: Sequence[GraspSet]) -> GraspSet:
        if not sets:
            return cls.empty()
        return cls.from_array(np.concatenate([s.to_array(np.float64) for s in sets], axis=0))

    # ------------------------------------------------------------------ export
    def to_array(self, dtype: type = np.float32) -> np.ndarray:
        """(N, 17) graspnetAPI array; float32 like graspnetAPI's own dumps."""
        n = len(self)
        out = np.empty((n, GRASP_ARRAY_LEN), dtype=np.float64)
        out[:, 0] = self.scores
        out[:, 1] = self.widths
        out[:, 2] = self.heights
        out[:, 3] = self.depths
        out[:, 4:13] = self.rotations.reshape(n, 9)
        out[:, 13:16] = self.translations
        out[:, 16] = self.object_ids
        return out.astype(dtype)

    def save_npy(self, path: str | Path) -> Path:
        """Write the (N, 17) float32 array atomically (a temp file renamed into place).

        Raises:
            OutputError: ``path`` is a folder or under a file, or cannot be written (it is left as it was).
        """
        path = Path(path)
        with open_output_file(path, "wb", "GraspSet.save_npy path") as f:
            np.save(f, self.to_array())
        return path

    # ------------------------------------------------------------------ selection
    def __len__(self) -> int:
        return int(self.scores.shape[0])

    def __getitem__(self, index: int | slice | np.ndarray | Sequence[int]) -> GraspSet:
        """Boolean mask, integer index array, slice or a single int (kept as a set of one)."""
        if isinstance(index, (int, np.integer)):
            index = np.array([index])
        idx = np.asarray(index) if not isinstance(index, slice) else index
        if isinstance(idx, np.ndarray) and idx.size == 0 and idx.dtype != bool:
            idx = idx.astype(np.intp)  # ``[]`` arrives as float64, which numpy refuses as an index
        if isinstance(idx, np.ndarray) and idx.dtype == bool and idx.shape != (len(self),):
            raise InputError(f"GraspSet: boolean mask of shape {idx.shape} for {len(self)} grasps")
        return GraspSet(
            scores=self.scores[idx],
            widths=self.widths[idx],
            heights=self.heights[idx],
            depths=self.depths[idx],
            rotations=self.rotations[idx],
            translations=self.translations[idx],
            object_ids=self.object_ids[idx],
        )

    def sort_by_score(self, descending: bool = True) -> GraspSet:
        order = np.argsort(-self.scores if descending else self.scores, kind="stable")
        return self[order]

    def top_k(self, k: int) -> GraspSet:
        """The ``k`` best grasps, sorted by descending score."""
        if k < 0:
            raise InputError(f"GraspSet.top_k: k must be ≥ 0, got {k}")
        return self.sort_by_score()[:k]

    # ------------------------------------------------------------------ derived geometry
    @property
    def approaches(self) -> np.ndarray:
        """(N, 3) approach axes (rotation column x)."""
        return self.rotations[:, :, 0]

    @property
    def closing_axes(self) -> np.ndarray:
        """(N, 3) closing axes (rotation column y)."""
        return self.rotations[:, :, 1]

    def transformed(self, transform: np.ndarray) -> GraspSet:
        """Apply a 4×4 rigid transform (e.g. camera → robot base): R' = T_R R, t' = T_R t + T_t."""
        t = np.asarray(transform, dtype=np.float64)
        if t.shape != (4, 4):
            raise InputError(f"GraspSet.transformed: expected a 4x4 transform, got {t.shape}")
        if not np.isfinite(t).all():
            raise InputError("GraspSet.transformed: the transform holds NaN or inf")
        rot, trans = t[:3, :3], t[:3, 3]
        if np.abs(t[3] - RIGID_BOTTOM_ROW).max() > ORTHONORMAL_TOL:
            raise InputError("GraspSet.transformed: the bottom row must be [0, 0, 0, 1] (a rigid "
                             f"transform), got {t[3].tolist()}")
        if (np.abs(rot.T @ rot - np.eye(3)).max() > ORTHONORMAL_TOL
                or abs(np.linalg.det(rot) - 1.0) > ORTHONORMAL_TOL):
            raise InputError("GraspSet.transformed: the rotation block is not a proper orthonormal rotation "
                             f"{rot.tolist()}")
        return GraspSet(
            scores=self.scores,
            widths=self.widths,
            heights=self.heights,
            depths=self.depths,
            rotations=np.einsum("ij,njk->nik", rot, self.rotations),
            translations=self.translations @ rot.T + trans,
            object_ids=self.object_ids,
        )

    def __repr__(self) -> str:
        best = f", best score {self.scores.max():.3f}" if len(self) else ""
        return f"GraspSet({len(self)} grasps{best})"
