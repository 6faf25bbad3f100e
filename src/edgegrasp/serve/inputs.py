"""What a ``POST /v1/grasps`` carries, decoded from bytes: images (PNG / JPEG, Pillow with its
decompression-bomb guard and a pixel limit), ``.npy`` arrays (header checked against the bytes, no
pickles), intrinsics (JSON or a GraspNet ``meta.mat``), a 4×4 transform and a workspace box.

Nothing here opens a file: a client names no path on the server. Every bad value is an
:class:`~edgegrasp.errors.InputError` naming the form field, with the predictor's own wording where the
predictor checks it (NaN depth, sizes, units: :meth:`GraspPredictor.make_frame`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from edgegrasp.data.images import depth_from_image, mask_from_image, open_image_bytes, rgb_from_image
from edgegrasp.data.meta import DEPTH_SCALE_RTOL, check_rigid
from edgegrasp.errors import EdgeGraspError, InputError
from edgegrasp.geometry.camera import CameraIntrinsics, json_pixels
from edgegrasp.grasp.gripper import SHIPPED_GRIPPERS, GripperSpec, load_gripper
from edgegrasp.predict.config import WorkspaceBox
from edgegrasp.utils.matfile import load_mat_bytes
from edgegrasp.utils.npy import NPY_MAGIC, decode_npy

MAX_JSON_CHARS = 65536
"""Longest JSON form field (intrinsics, transform, box) accepted."""


@dataclass(frozen=True)
class Upload:
    """One uploaded file: its form field and its bytes (the client's file name is never used)."""

    field: str
    data: bytes

    @property
    def is_npy(self) -> bool:
        return self.data[: len(NPY_MAGIC)] == NPY_MAGIC


def _npy(upload: Upload, what: str, max_pixels: int) -> np.ndarray:
    """The upload's array; one whose first two axes (the image grid) hold more than ``max_pixels`` is
    refused as an image of that size would be (the frame's float64 point maps grow with it)."""
    array = decode_npy(upload.data, upload.field, InputError, what)
    if array.ndim >= 2 and array.shape[0] * array.shape[1] > max_pixels:
        raise InputError(f"{upload.field}: a {array.shape[1]}x{array.shape[0]} array has more than the "
                         f"{max_pixels} pixels this server accepts")
    return array


def decode_color(upload: Upload, max_pixels: int) -> np.ndarray:
    """(H, W, 3) uint8 colour from a PNG / JPEG or an ``.npy`` (checked by the predictor)."""
    if upload.is_npy:
        return _npy(upload, "an (H, W, 3) uint8 colour array", max_pixels)
    return rgb_from_image(open_image_bytes(upload.data, upload.field, max_pixels), upload.field)


def decode_depth(upload: Upload, max_pixels: int) -> np.ndarray:
    """(H, W) raw depth from a 16-bit PNG or an ``.npy`` (any numeric dtype; units checked later)."""
    if upload.is_npy:
        return _npy(upload, "an (H, W) depth array", max_pixels)
    return depth_from_image(open_image_bytes(upload.data, upload.field, max_pixels), upload.field)


def decode_mask(upload: Upload, max_pixels: int) -> np.ndarray:
    """(H, W) workspace or target mask from an image (nonzero = inside) or an ``.npy`` of bool / integers."""
    if upload.is_npy:
        return _npy(upload, "an (H, W) mask array", max_pixels)
    return mask_from_image(open_image_bytes(upload.data, upload.field, max_pixels))


def decode_cloud(upload: Upload, max_pixels: int) -> np.ndarray:
    """(H, W, 3) organized point cloud, metres, from an ``.npy``."""
    if not upload.is_npy:
        raise InputError(f"{upload.field}: expected an .npy file holding an (H, W, 3) organized point cloud")
    return _npy(upload, "an (H, W, 3) organized point cloud", max_pixels)


def parse_json(text: str, field: str) -> object:
    if len(text) > MAX_JSON_CHARS:
        raise InputError(f"{field}: longer than {MAX_JSON_CHARS} characters")
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise InputError(f"{field}: not valid JSON ({exc})") from exc


def parse_gripper(text: str) -> GripperSpec:
    """The request's ``gripper`` field: a shipped gripper's name (``franka_hand``) or a JSON object of the
    six :class:`GripperSpec` fields, metres. Never a path: the server opens no file a client names."""
    text = text.strip()
    if text.startswith("{"):
        return GripperSpec.from_dict(parse_json(text, "gripper"), source="gripper")
    if text in SHIPPED_GRIPPERS:
        return load_gripper(text)
    shown = text if len(text) <= 80 else text[:77] + "..."
    raise InputError(f"gripper: {shown!r} is not a shipped gripper {list(SHIPPED_GRIPPERS)} nor a JSON "
                     "object of the six GripperSpec fields (a server opens no spec file a client names)")


def _number(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise InputError(f"intrinsics: field {name!r} must be a finite number, got {value!r}")
    return float(value)


def parse_intrinsics(text: str, width: int, height: int) -> CameraIntrinsics:
    """``{"fx", "fy", "cx", "cy"}`` or ``{"K": 3x3}``, with optional ``width`` / ``height`` (default: the
    image's; given, they must match it: the predictor checks)."""
    data = parse_json(text, "intrinsics")
    if not isinstance(data, dict):
        raise InputError('intrinsics: expected a JSON object {"fx", "fy", "cx", "cy"} or {"K": 3x3}')
    size = (json_pixels(data.get("width", width), "width", where="intrinsics: "),
            json_pixels(data.get("height", height), "height", where="intrinsics: "))
    if "K" in data:
        try:
            k = np.asarray(data["K"], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"intrinsics: 'K' is not a 3x3 matrix of numbers ({exc})") from exc
        return CameraIntrinsics.from_matrix(k, *size)
    missing = [k for k in ("fx", "fy", "cx", "cy") if k not in data]
    if missing:
        raise InputError(f"intrinsics: missing field(s) {missing}; expected fx, fy, cx, cy (or K)")
    return CameraIntrinsics(*(_number(data[k], k) for k in ("fx", "fy", "cx", "cy")), *size)


def read_meta_upload(upload: Upload, width: int, height: int) -> tuple[CameraIntrinsics, float | None]:
    """Intrinsics and ``factor_depth`` (None where absent) of an uploaded GraspNet ``meta.mat``."""
    meta = load_mat_bytes(upload.data, upload.field, ["intrinsic_matrix", "factor_depth"], InputError)
    if "intrinsic_matrix" not in meta:
        raise InputError(f"{upload.field}: no 'intrinsic_matrix' key")
    try:
        k = CameraIntrinsics.from_matrix(meta["intrinsic_matrix"], width, height)
    except InputError as exc:
        raise InputError(f"{upload.field}: key 'intrinsic_matrix': {exc}") from exc
    if "factor_depth" not in meta:
        return k, None
    factor = np.asarray(meta["factor_depth"]).reshape(-1)
    if factor.shape != (1,) or not np.issubdtype(factor.dtype, np.number) or not factor[0] > 0:
        raise InputError(f"{upload.field}: key 'factor_depth' must be one positive number (depth units "
                         f"per metre), got {factor.tolist()}")
    return k, float(factor[0])


def reconcile_depth_scale(given: float | None, factor: float | None) -> float | None:
    """The depth scale of a request: the one given, else the ``meta.mat``'s ``factor_depth`` (None =
    the predictor's default); both given, they must agree (as ``edgegrasp predict``)."""
    if given is None or factor is None:
        return factor if given is None else given
    if abs(given - factor) > DEPTH_SCALE_RTOL * factor:
        raise InputError(f"depth_scale {given:g} differs from factor_depth {factor:g} in meta; give no depth "
                         "scale to use the meta file's, or the matching one")
    return given


def parse_transform(text: str, field: str) -> np.ndarray:
    """A (4, 4) rigid transform from JSON (a nested list)."""
    data = parse_json(text, field)
    try:
        t = np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{field}: expected a 4x4 matrix of numbers ({exc})") from exc
    return check_rigid(t, field)


def parse_workspace(text: str) -> WorkspaceBox:
    """``{"min": [x, y, z], "max": [x, y, z], "camera_to_box": 4x4 (optional)}``, metres."""
    data = parse_json(text, "workspace")
    if not isinstance(data, dict) or "min" not in data or "max" not in data:
        raise InputError('workspace: expected {"min": [x, y, z], "max": [x, y, z]} (metres), optionally '
                         'with "camera_to_box": 4x4')
    transform = data.get("camera_to_box")
    try:
        return WorkspaceBox(tuple(data["min"]), tuple(data["max"]),
                            None if transform is None else np.asarray(transform, dtype=np.float64))
    except EdgeGraspError:
        raise
    except (TypeError, ValueError) as exc:
        raise InputError(f"workspace: corners must be 3 numbers each ({exc})") from exc


NPZ_MEDIA_TYPE = "application/x-npz"
"""``POST /v1/grasps/npz``'s body: one ``.npz`` archive of the frame's arrays."""
NPZ_MEMBERS = ("color", "depth", "cloud", "mask", "target", "meta")
"""Arrays an ``.npz`` body may hold: ``color``, ``depth`` or ``cloud``, ``mask``, ``target`` as the multipart
files' ``.npy`` forms; ``meta``: a GraspNet ``meta.mat``'s bytes as a 1-D uint8 array."""


def read_npz_body(data: bytes, max_bytes: int) -> dict[str, Upload]:
    """The uploads of an ``.npz`` body (``np.savez`` or ``np.savez_compressed``), each member's ``.npy``
    bytes as the matching multipart file would carry them.

    A zip names each member's uncompressed size, and a hostile one lies: every member is read through a
    bound of ``max_bytes`` in all (the body limit), so a compressed bomb stops there.

    Raises:
        InputError: not a zip archive, an unknown or repeated member, a member that is not ``.npy``, or
            more than ``max_bytes`` once uncompressed.
    """
    import io
    import zipfile

    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise InputError(f"body: not an .npz archive ({exc}); send np.savez's bytes with Content-Type "
                         f"{NPZ_MEDIA_TYPE}") from exc
    uploads: dict[str, Upload] = {}
    left = max_bytes
    with archive:
        for info in archive.infolist():
            name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            if name not in NPZ_MEMBERS:
                raise InputError(f"body: unknown array {info.filename!r} in the .npz (it takes "
                                 f"{list(NPZ_MEMBERS)})")
            if name in uploads:
                raise InputError(f"body: array {name!r} appears twice in the .npz")
            try:
                with archive.open(info) as member:
                    raw = member.read(left + 1)
            except (zipfile.BadZipFile, OSError, ValueError, EOFError, NotImplementedError) as exc:
                raise InputError(f"body: array {name!r} cannot be read from the .npz ({exc})") from exc
            if len(raw) > left:
                raise InputError(f"body: the .npz's arrays hold more than {max_bytes} bytes uncompressed")
            left -= len(raw)
            if raw[: len(NPY_MAGIC)] != NPY_MAGIC:
                raise InputError(f"body: member {info.filename!r} is not an .npy array")
            uploads[name] = Upload(name, raw)
    if "meta" in uploads:  # the .mat file's own bytes, carried as a uint8 array
        meta = decode_npy(uploads["meta"].data, "meta", InputError, "a meta.mat's bytes as a 1-D uint8 array")
        if meta.dtype != np.uint8 or meta.ndim != 1:
            raise InputError(f"meta: expected a meta.mat's bytes as a 1-D uint8 array, got {meta.dtype} "
                             f"{meta.shape}")
        uploads["meta"] = Upload("meta", meta.tobytes())
    return uploads
