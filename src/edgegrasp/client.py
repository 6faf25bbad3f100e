"""``GraspClient``: the grasps of an ``edgegrasp serve`` from Python, as :class:`GraspPredictor` gives them.

Only the standard library's ``urllib`` and numpy / Pillow: no torch, no FastAPI on the robot's side.

Example::

    from edgegrasp.client import GraspClient

    client = GraspClient("http://127.0.0.1:8765")              # token=... where the server has one
    grasps = client.predict("color.png", "depth.png", "meta.mat", mask="workspace_mask.png", top_k=10)

:meth:`GraspClient.predict` takes :meth:`GraspPredictor.predict`'s arguments (arrays or this machine's
files; the files' bytes are sent, never their paths) and the per-request settings as keywords, and returns
the same :class:`GraspSet`. The server's named errors come back as the same classes (``InputError``,
``EmptyWorkspaceError``, ...); a full queue as :class:`ServerBusyError` (after ``busy_retries`` waits of
its ``Retry-After``). ``GraspClient(url, body="npz")`` sends one binary ``.npz`` body to
``POST /v1/grasps/npz`` instead of a multipart form (image files are decoded here first).
"""

from __future__ import annotations

import base64
import io
import json
import time
import urllib.error
import urllib.parse
import urllib.request
import uuid
import zipfile
from pathlib import Path

import numpy as np

from edgegrasp.errors import ConfigError, DatasetError, EdgeGraspError, InputError
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.grasp.grasp_set import GRASP_ARRAY_LEN, GraspSet
from edgegrasp.grasp.gripper import SHIPPED_GRIPPERS, GripperSpec, resolve_gripper
from edgegrasp.predict.config import EmptyWorkspaceError, WorkspaceBox

DEFAULT_URL = "http://127.0.0.1:8765"
DEFAULT_TIMEOUT_S = 60.0
DEFAULT_BUSY_RETRIES = 2
"""Times a 503 (full queue) is retried after its ``Retry-After`` before :class:`ServerBusyError`."""
SETTINGS = ("top_k", "collision_thresh", "depth_preference", "rules")
"""Per-request predictor settings (``top_k=0``: all grasps; ``collision_thresh < 0``: no filter;
``rules="recommended"``: the grasps in the simulator's choice order, :attr:`GraspClient.last_robot_rules`)."""
NAMED_ERRORS: dict[str, type[EdgeGraspError]] = {
    "InputError": InputError, "ConfigError": ConfigError, "EmptyWorkspaceError": EmptyWorkspaceError,
    "DatasetError": DatasetError,
}
"""Server error names raised as the same class here (others: :class:`ServerError`)."""
BODY_KINDS = ("multipart", "npz")
"""How a prediction is sent: a multipart form (``POST /v1/grasps``) or one ``.npz`` body
(``POST /v1/grasps/npz``, settings as query parameters)."""


class ServerError(EdgeGraspError):
    """The server answered an error (``status``, ``name``: its HTTP status and error name)."""

    def __init__(self, message: str, status: int = 0, name: str = "", retry_after_s: float | None = None):
        super().__init__(message)
        self.status, self.name, self.retry_after_s = status, name, retry_after_s


class ServerBusyError(ServerError):
    """The server's queue was full (503) on every try."""


class ServerUnreachableError(ServerError, ConnectionError):
    """No server answered at the URL (not started, wrong port, firewall)."""


# ---------------------------------------------------------------------------------------------- encoding
def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(array), allow_pickle=False)
    return buf.getvalue()


def _file_or_npy(value: np.ndarray | str | Path, field: str) -> tuple[str, bytes]:
    """(file name, bytes): a local file's own bytes (PNG, JPEG, .npy), or an array as ``.npy``."""
    if isinstance(value, (str, Path)):
        path = Path(value)
        if not path.is_file():
            raise DatasetError(f"{field} file not found: {path}")
        return path.name, path.read_bytes()
    return f"{field}.npy", _npy(np.asarray(value))


def _intrinsics_fields(intrinsics: CameraIntrinsics | np.ndarray | str | Path,
                       files: dict, fields: dict) -> None:
    if isinstance(intrinsics, CameraIntrinsics):
        k = intrinsics
        fields["intrinsics"] = json.dumps({"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width,
                                           "height": k.height})
    elif isinstance(intrinsics, (str, Path)):
        path = Path(intrinsics)
        suffix = path.suffix.lower()
        if suffix == ".mat":  # sent as it is: the server reads its K and factor_depth
            files["meta"] = _file_or_npy(path, "meta")
        elif suffix == ".json":
            _intrinsics_fields(CameraIntrinsics.from_json(path), files, fields)
        elif suffix == ".npy":
            from edgegrasp.utils.npy import read_npy

            if not path.is_file():
                raise DatasetError(f"intrinsics file not found: {path}")
            fields["intrinsics"] = json.dumps({"K": np.asarray(read_npy(path), float).tolist()})
        else:
            raise InputError(f"{path}: unknown intrinsics format {suffix!r} (use .json, .mat or .npy)")
    else:
        k = np.asarray(intrinsics, dtype=np.float64)
        if k.shape != (3, 3):
            raise InputError(f"intrinsic matrix: expected shape (3, 3), got {k.shape}")
        fields["intrinsics"] = json.dumps({"K": k.tolist()})


def _workspace_json(box: WorkspaceBox) -> str:
    data = {"min": [float(v) for v in box.box_min], "max": [float(v) for v in box.box_max]}
    if box.camera_to_box is not None:
        data["camera_to_box"] = np.asarray(box.camera_to_box, float).tolist()
    return json.dumps(data)


def _gripper_field(gripper: GripperSpec | str | Path) -> str:
    """The ``gripper`` form field: a shipped name as it is; a spec, or a spec file on *this* machine (read
    here), as the JSON of its six fields (the server opens no file a client names)."""
    if isinstance(gripper, str) and gripper in SHIPPED_GRIPPERS:
        return gripper
    return json.dumps(resolve_gripper(gripper).to_dict())


def _settings_fields(settings: dict, fields: dict) -> None:
    extra = ("camera_to_base", "gripper")
    unknown = sorted(set(settings) - {*SETTINGS, *extra})
    if unknown:
        raise InputError(f"unknown setting(s) {unknown}; the server takes {[*SETTINGS, *extra]}")
    for name in SETTINGS:
        if settings.get(name) is not None:
            fields[name] = str(settings[name])
    if settings.get("camera_to_base") is not None:
        fields["camera_to_base"] = json.dumps(np.asarray(settings["camera_to_base"], float).tolist())
    if settings.get("gripper") is not None:
        fields["gripper"] = _gripper_field(settings["gripper"])


def _as_npy_member(name: str, data: bytes) -> bytes:
    """A multipart file's bytes as an ``.npz`` member: ``.npy`` as they are; an image file decoded here
    (colour → uint8 RGB, depth → its raw integers, mask and target → bool); ``meta`` (a ``.mat``) as uint8
    bytes."""
    from edgegrasp.data.images import depth_from_image, mask_from_image, open_image_bytes, rgb_from_image
    from edgegrasp.utils.npy import NPY_MAGIC

    if data[: len(NPY_MAGIC)] == NPY_MAGIC:
        return data
    if name == "meta":
        return _npy(np.frombuffer(data, np.uint8))
    image = open_image_bytes(data, name)
    decode = {"color": lambda im: rgb_from_image(im, name), "depth": lambda im: depth_from_image(im, name),
              "mask": mask_from_image, "target": mask_from_image}
    if name not in decode:
        raise InputError(f"{name}: an .npz body takes it as an .npy array only")
    return _npy(decode[name](image))


def encode_npz(files: dict[str, tuple[str, bytes]]) -> bytes:
    """An ``.npz`` body (what ``np.savez`` writes: one stored ``NAME.npy`` member per array)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as archive:
        for name, (_filename, data) in files.items():
            archive.writestr(f"{name}.npy", _as_npy_member(name, data))
    return buf.getvalue()


def encode_multipart(files: dict[str, tuple[str, bytes]], fields: dict[str, str]) -> tuple[bytes, str]:
    """A ``multipart/form-data`` body and its content type."""
    boundary = uuid.uuid4().hex
    parts = []
    for name, value in fields.items():
        parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"\r\n\r\n'.encode()
                     + value.encode() + b"\r\n")
    for name, (filename, data) in files.items():
        safe = filename.replace('"', "_").replace("\r", "_").replace("\n", "_")
        parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"; filename="{safe}"\r\n'
                     "Content-Type: application/octet-stream\r\n\r\n".encode() + data + b"\r\n")
    parts.append(f"--{boundary}--\r\n".encode())
    return b"".join(parts), f"multipart/form-data; boundary={boundary}"


# ---------------------------------------------------------------------------------------------- client
class GraspClient:
    """Grasps from an ``edgegrasp serve`` at ``url``.

    Args:
        url: the server, e.g. ``http://127.0.0.1:8765``.
        token: its bearer token (None where it has none).
        timeout_s: longest wait for one answer (the server has its own limit too).
        busy_retries: how often a 503 (full queue) is retried after its ``Retry-After``.
        body: ``"multipart"`` (a form to ``POST /v1/grasps``) or ``"npz"`` (one binary ``.npz`` body to
            ``POST /v1/grasps/npz``: no multipart encoding, image files decoded here).

    Attributes:
        last_timings: the server's stage timings of the last prediction, s (``queue_s``, ``decode_s``,
            ``prepare_s``, ``forward_s``, ``postprocess_s``, ``total_s``), and ``round_trip_s`` measured here.
        last_frame: ``"camera"``, or ``"base"`` when ``camera_to_base`` was given.
        last_overlay_png: with ``overlay=True``: the PNG bytes of the grasps drawn on the colour image
            (camera frame), as ``edgegrasp predict``'s overlay.png; else None.
    """

    def __init__(self, url: str = DEFAULT_URL, token: str | None = None, timeout_s: float = DEFAULT_TIMEOUT_S,
                 busy_retries: int = DEFAULT_BUSY_RETRIES, body: str = "multipart") -> None:
        if not url.startswith(("http://", "https://")):
            raise InputError(f"GraspClient: url must start with http:// or https://, got {url!r}")
        if body not in BODY_KINDS:
            raise InputError(f"GraspClient: body must be one of {list(BODY_KINDS)}, got {body!r}")
        self.body = body
        self.url, self.token = url.rstrip("/"), token
        self.timeout_s, self.busy_retries = timeout_s, busy_retries
        self.last_timings: dict[str, float] = {}
        self.last_frame = "camera"
        self.last_overlay_png: bytes | None = None
        self.last_robot_rules: dict | None = None
        """With ``rules="recommended"``: the answer's ``robot_rules`` (P(lifted), the check, the plane)."""

    # ------------------------------------------------------------------ transport
    def _request(self, method: str, path: str, body: bytes | None = None, content_type: str | None = None
                 ) -> tuple[bytes, dict]:
        headers = {"Accept": "application/json"}
        if self.token:
            headers["Authorization"] = f"Bearer {self.token}"
        if content_type:
            headers["Content-Type"] = content_type
        for attempt in range(self.busy_retries + 1):
            request = urllib.request.Request(self.url + path, data=body, headers=headers, method=method)
            try:
                with urllib.request.urlopen(request, timeout=self.timeout_s) as response:
                    return response.read(), dict(response.headers)
            except urllib.error.HTTPError as exc:
                error = _server_error(exc)
                if not isinstance(error, ServerBusyError) or attempt == self.busy_retries:
                    raise error from None
                time.sleep(error.retry_after_s or 1.0)
            except (urllib.error.URLError, ConnectionError, TimeoutError) as exc:
                reason = getattr(exc, "reason", exc)
                raise ServerUnreachableError(f"no answer from {self.url} ({reason})") from exc
        raise AssertionError("unreachable")

    def _get_json(self, path: str) -> dict:
        body, _ = self._request("GET", path)
        return json.loads(body)

    def health(self) -> dict:
        """``GET /v1/health``: ``{"status": "ok", "pending": N, "max_pending": M}``."""
        return self._get_json("/v1/health")

    def model(self) -> dict:
        """``GET /v1/model``: name, variant, size, weights_sha256, device, settings, limits."""
        return self._get_json("/v1/model")

    # ------------------------------------------------------------------ prediction
    def predict(self, rgb: np.ndarray | str | Path, depth: np.ndarray | str | Path,
                intrinsics: CameraIntrinsics | np.ndarray | str | Path,
                mask: np.ndarray | str | Path | None = None, workspace: WorkspaceBox | None = None,
                depth_scale: float | None = None, target: np.ndarray | str | Path | None = None,
                **settings) -> GraspSet:
        """Grasps for one frame: :meth:`GraspPredictor.predict`'s arguments (see ``FrameInputs``), and the
        settings ``top_k``, ``collision_thresh``, ``depth_preference``, ``rules`` (``"recommended"``: the
        grasps in the order ``predict --rules recommended`` gives, what the rules saw in
        :attr:`last_robot_rules`), ``camera_to_base`` (4×4: the grasps
        come back in the base frame), ``gripper`` (a shipped name, a :class:`GripperSpec` or a spec file
        on this machine: as :meth:`GraspPredictor.with_config`'s) and ``overlay`` (True: the drawing in
        :attr:`last_overlay_png`)."""
        files = {"color": _file_or_npy(rgb, "color"), "depth": _file_or_npy(depth, "depth")}
        fields: dict[str, str] = {}
        _intrinsics_fields(intrinsics, files, fields)
        return self._predict(files, fields, mask, workspace, depth_scale, settings, target)

    def predict_cloud(self, points: np.ndarray | str | Path, colors: np.ndarray | str | Path | None = None,
                      mask: np.ndarray | str | Path | None = None,
                      intrinsics: CameraIntrinsics | np.ndarray | str | Path | None = None,
                      workspace: WorkspaceBox | None = None, target: np.ndarray | str | Path | None = None,
                      **settings) -> GraspSet:
        """Grasps for an organized (H, W, 3) point cloud: :meth:`GraspPredictor.predict_cloud`'s arguments
        and the settings of :meth:`predict` (intrinsics None: the server recovers them from the grid)."""
        files = {"cloud": _file_or_npy(points, "cloud")}
        if colors is not None:
            files["color"] = _file_or_npy(colors, "color")
        fields: dict[str, str] = {}
        if intrinsics is not None:
            _intrinsics_fields(intrinsics, files, fields)
        return self._predict(files, fields, mask, workspace, None, settings, target)

    def _predict(self, files: dict, fields: dict, mask, workspace, depth_scale, settings: dict,
                 target=None) -> GraspSet:
        settings = dict(settings)
        query = "?overlay=true" if settings.pop("overlay", False) else ""
        for name, value in (("mask", mask), ("target", target)):
            if value is not None:
                files[name] = _file_or_npy(value, name)
        if workspace is not None:
            fields["workspace"] = _workspace_json(workspace)
        if depth_scale is not None:
            fields["depth_scale"] = repr(float(depth_scale))
        _settings_fields(settings, fields)
        t0 = time.perf_counter()
        if self.body == "npz":
            params = {**fields, **({"overlay": "true"} if query else {})}
            path = "/v1/grasps/npz?" + urllib.parse.urlencode(params)
            raw, _ = self._request("POST", path, encode_npz(files), "application/x-npz")
        else:
            body, content_type = encode_multipart(files, fields)
            raw, _ = self._request("POST", "/v1/grasps" + query, body, content_type)
        answer = json.loads(raw)
        self.last_timings = {**answer.get("timings", {}), "round_trip_s": time.perf_counter() - t0}
        self.last_frame = answer.get("frame", "camera")
        drawn = answer.get("overlay_png")
        self.last_overlay_png = base64.b64decode(drawn) if drawn else None
        self.last_robot_rules = answer.get("robot_rules")
        grasps = np.asarray(answer["grasps"], dtype=np.float64).reshape(-1, GRASP_ARRAY_LEN)
        return GraspSet.from_array(grasps)

    def __repr__(self) -> str:
        return f"GraspClient({self.url!r}{', token=***' if self.token else ''})"


def _server_error(exc: urllib.error.HTTPError) -> ServerError | EdgeGraspError:
    try:
        body = json.loads(exc.read() or b"{}")
    except ValueError:
        body = {}
    name, message = body.get("error", f"HTTP{exc.code}"), body.get("message", str(exc.reason))
    if exc.code < 500 and name in NAMED_ERRORS:
        return NAMED_ERRORS[name](message)
    retry = exc.headers.get("Retry-After") if exc.headers else None
    retry_s = float(retry) if retry and retry.replace(".", "", 1).isdigit() else None
    cls = ServerBusyError if exc.code == 503 else ServerError
    return cls(f"{name} (HTTP {exc.code}): {message}", exc.code, name, retry_s)


__all__ = ["GraspClient", "ServerBusyError", "ServerError", "ServerUnreachableError", "encode_multipart"]
