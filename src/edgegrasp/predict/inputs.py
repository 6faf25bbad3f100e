"""One camera frame as a caller gives it (files or arrays) → the checked pieces of an ``RGBDFrame``.

The loaders here turn each argument of :meth:`GraspPredictor.predict` / :meth:`GraspPredictor.make_frame`
into an array or ``CameraIntrinsics`` and raise a named :class:`~edgegrasp.errors.InputError` /
``DatasetError`` for every bad one (missing or unreadable file, wrong shape or dtype, intrinsics of another
image size or principal point, an empty mask). :class:`FrameInputs` writes the signature of
those two methods once; :data:`takes_frame_inputs` gives it to them.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Concatenate, ParamSpec, TypeVar

import numpy as np

from edgegrasp.data.images import read_depth, read_mask, read_rgb
from edgegrasp.errors import DatasetError, EdgeGraspError, InputError
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.predict.config import EmptyWorkspaceError, WorkspaceBox
from edgegrasp.utils.npy import read_npy

if TYPE_CHECKING:
    from edgegrasp.predict.predictor import GraspPredictor


def load_rgb(rgb: np.ndarray | str | Path) -> np.ndarray:
    if isinstance(rgb, (str, Path)):
        return read_rgb(rgb)
    a = np.asarray(rgb)
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
        raise InputError(f"rgb: expected an (H, W, 3) uint8 colour image, got shape {a.shape} "
                         f"dtype {a.dtype}")
    return a


def load_depth_raw(depth: np.ndarray | str | Path) -> tuple[np.ndarray, str]:
    """Raw depth (any numeric dtype, ``depth_scale`` units per metre) and a name for messages."""
    if isinstance(depth, (str, Path)):
        path = Path(depth)
        if path.suffix.lower() == ".npy":
            if not path.is_file():
                raise DatasetError(f"depth file not found: {path}")
            return read_npy(path, DatasetError, "a (H, W) .npy depth array"), str(path)
        return read_depth(path), str(path)
    return np.asarray(depth), "depth"


def load_intrinsics(intrinsics: CameraIntrinsics | np.ndarray | str | Path, width: int, height: int
                     ) -> CameraIntrinsics:
    if isinstance(intrinsics, CameraIntrinsics):
        return intrinsics
    if isinstance(intrinsics, (str, Path)):
        path = Path(intrinsics)
        if not path.is_file():
            raise DatasetError(f"intrinsics file not found: {path}")
        try:
            return CameraIntrinsics.load(path, width=width, height=height)
        except EdgeGraspError:
            raise
        except Exception as exc:  # scipy / numpy parsers raise anything on a corrupt file: name the file
            raise DatasetError(f"{path}: cannot be read as intrinsics ({type(exc).__name__}: {exc})") from exc
    return CameraIntrinsics.from_matrix(np.asarray(intrinsics), width, height)


def check_intrinsics(intrinsics: CameraIntrinsics, shape: tuple[int, int], tolerance: float | None,
                     what: str = "image", warn: bool = True) -> None:
    """Raise :class:`InputError` when ``intrinsics`` cannot belong to an image of ``shape`` (H, W).

    Checks the size recorded in the intrinsics, the field of view (an error outside 2°–160°, a logged
    warning outside 20°–120° when ``warn``: ``CameraIntrinsics.check_field_of_view``) and (unless
    ``tolerance`` is None) that the principal point lies within ``tolerance`` × width / height of the
    image centre.
    """
    intrinsics.check_image(shape, what)
    intrinsics.check_field_of_view(f"intrinsics of the {what}", warn=warn)
    if tolerance is None:
        return
    h, w = shape
    off_x, off_y = abs(intrinsics.cx - (w - 1) / 2) / w, abs(intrinsics.cy - (h - 1) / 2) / h
    if off_x > tolerance or off_y > tolerance:
        raise InputError(
            f"intrinsics do not match the {w}x{h} {what}: principal point ({intrinsics.cx:.1f}, "
            f"{intrinsics.cy:.1f}) is far from the image centre ({(w - 1) / 2:.1f}, {(h - 1) / 2:.1f}); "
            "were they calibrated for another resolution? (scale them with CameraIntrinsics.scaled)"
        )


def load_mask(mask: np.ndarray | str | Path | None, shape: tuple[int, int],
              what: str = "workspace mask") -> np.ndarray | None:
    """(H, W) bool from a mask array or image file (nonzero = inside); None stays None.

    Raises:
        InputError: another shape than the depth image's, a float array.
        EmptyWorkspaceError: no nonzero pixel.
    """
    if mask is None:
        return None
    m = read_mask(mask) if isinstance(mask, (str, Path)) else np.asarray(mask)
    name = str(mask) if isinstance(mask, (str, Path)) else what.split()[0]
    if m.shape != shape:
        raise InputError(f"{name}: {what} has shape {m.shape} but the depth image is "
                         f"(H, W) = {shape}")
    if not (m.dtype == bool or np.issubdtype(m.dtype, np.integer)):
        raise InputError(f"{name}: {what} must be boolean or integer (nonzero = inside), "
                         f"got {m.dtype}")
    m = m != 0
    if not m.any():
        raise EmptyWorkspaceError(f"{name}: the {what} is empty (no nonzero pixel)")
    return m


@dataclass(frozen=True)
class FrameInputs:
    """One frame as a caller gives it: the arguments of :meth:`GraspPredictor.predict` and
    :meth:`GraspPredictor.make_frame`, in this order (both take them through :func:`takes_frame_inputs`).

    Attributes:
        rgb: (H, W, 3) uint8 colour image, or its file.
        depth: (H, W) raw depth in ``depth_scale`` units per metre (uint16 mm by default; float metres
            with ``depth_scale=1``), 0 = no reading; or a 16-bit PNG / ``.npy`` file. It must be aligned
            to the colour image.
        intrinsics: ``CameraIntrinsics``, a 3×3 K of this image, or a ``.json`` / GraspNet ``meta.mat``
            / ``camK.npy`` file.
        mask: optional (H, W) workspace mask (nonzero = inside), or its image file.
        workspace: optional box the grasped points must lie in (combined with ``mask``).
        depth_scale: raw depth units per metre; None = the ``factor_depth`` of a ``meta.mat`` given as
            ``intrinsics``, else 1000 (millimetres). Given with a ``meta.mat``, it must match its
            ``factor_depth``.
        target: optional (H, W) mask of the object(s) to grasp (nonzero = wanted; a detector's instance
            mask, or a label image compared with an id), or its image file: only grasps on it are
            returned, best first, while the network and the collision filter still see the whole
            workspace, neighbours included (``RGBDFrame.target``).
    """

    rgb: np.ndarray | str | Path
    depth: np.ndarray | str | Path
    intrinsics: CameraIntrinsics | np.ndarray | str | Path
    mask: np.ndarray | str | Path | None = None
    workspace: WorkspaceBox | None = None
    depth_scale: float | None = None
    target: np.ndarray | str | Path | None = None


def field_values(inputs: FrameInputs) -> tuple:
    """The fields of ``inputs`` in order, not copied (``dataclasses.astuple`` deep-copies arrays)."""
    return tuple(getattr(inputs, f.name) for f in fields(inputs))


_Args = ParamSpec("_Args")
_Result = TypeVar("_Result")


def _with_arguments_of(source: Callable[_Args, FrameInputs]) -> Callable[
    [Callable[[GraspPredictor, FrameInputs], _Result]], Callable[Concatenate[GraspPredictor, _Args], _Result]
]:
    """A decorator giving ``method(self, inputs)`` the arguments of ``source`` (for type checkers and
    ``inspect.signature`` / ``help`` too): the wrapper builds ``inputs = source(*args, **kwargs)``."""

    def decorate(method: Callable[[GraspPredictor, FrameInputs], _Result]
                 ) -> Callable[Concatenate[GraspPredictor, _Args], _Result]:
        @functools.wraps(method)
        def wrapper(self: GraspPredictor, *args: _Args.args, **kwargs: _Args.kwargs) -> _Result:
            return method(self, source(*args, **kwargs))

        own = inspect.signature(method)
        self_param = next(iter(own.parameters.values()))
        params = list(inspect.signature(source).parameters.values())
        wrapper.__signature__ = own.replace(parameters=[self_param, *params])  # type: ignore[attr-defined]
        return wrapper

    return decorate


takes_frame_inputs = _with_arguments_of(FrameInputs)
"""``method(self, inputs: FrameInputs)`` → ``method(self, rgb, depth, intrinsics, mask=None,
workspace=None, depth_scale=None, target=None)``: the signature is written once, in :class:`FrameInputs`."""


__all__ = [
    "FrameInputs",
    "check_intrinsics",
    "field_values",
    "load_depth_raw",
    "load_intrinsics",
    "load_mask",
    "load_rgb",
    "takes_frame_inputs",
]
