"""The HTTP API of ``edgegrasp serve`` (FastAPI): ``POST /v1/grasps``, ``GET /v1/health``,
``GET /v1/model`` and the OpenAPI schema (``/openapi.json``, ``/docs``).

One :class:`GraspPredictor` (one model) answers every request, in one worker thread, so that requests do
not fight over the CPU cores; they wait in a bounded queue (:class:`RequestQueue`): a full queue answers
503 with ``Retry-After`` before the body is read, a request waiting or running longer than
``ServeLimits.request_timeout_s`` answers 504 (its slot stays taken until the model is done with it, so
the bound holds). The guard (:class:`Guard`, plain ASGI, in front of everything) checks the bearer token
with :func:`hmac.compare_digest`, refuses bodies over ``ServeLimits.max_body_bytes`` (413) and bodies that
stall (408). Every error is JSON ``{"error": NAME, "message": TEXT}``: the predictor's named errors
(:class:`InputError`, ``DatasetError``, ...) are 400 with the predictor's own message; nothing answers a
traceback, and no failed request stops the server.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import hmac
import json
import logging
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from typing import Annotated, Literal

import numpy as np
from fastapi import FastAPI, File, Form, Query, Request, UploadFile
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException

from edgegrasp import __version__
from edgegrasp.errors import EdgeGraspError, InputError
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import shipped_gripper_name
from edgegrasp.predict.config import grasp_settings
from edgegrasp.predict.outputs import overlay_png
from edgegrasp.predict.predictor import GraspPredictor, PredictionError
from edgegrasp.predict.robot_rules import RobotRules, predictor_changes, rules_applied
from edgegrasp.runtime.allocator import limit_malloc_arenas, release_freed_memory
from edgegrasp.serve.inputs import (
    NPZ_MEDIA_TYPE,
    Upload,
    decode_cloud,
    decode_color,
    decode_depth,
    decode_mask,
    parse_gripper,
    parse_intrinsics,
    parse_transform,
    parse_workspace,
    read_meta_upload,
    read_npz_body,
    reconcile_depth_scale,
)
from edgegrasp.serve.limits import ServeLimits

log = logging.getLogger(__name__)

API_PREFIX = "/v1"
OPEN_PATHS = frozenset({f"{API_PREFIX}/health"})
GRASP_PATHS = frozenset({f"{API_PREFIX}/grasps", f"{API_PREFIX}/grasps/npz"})
"""The routes that queue for the model (a full queue answers them 503 before their body is read)."""
"""Paths answered without the token (a liveness probe)."""
GRASP_COLUMNS = ("score", "width", "height", "depth", "r00", "r01", "r02", "r10", "r11", "r12", "r20", "r21",
                 "r22", "tx", "ty", "tz", "object_id")
"""graspnetAPI's 17 columns (R row-major)."""
NPY_MEDIA_TYPE = "application/x-npy"
TIMINGS_HEADER = "X-Edgegrasp-Timings"
FRAME_HEADER = "X-Edgegrasp-Frame"


class ServerBusy(HTTPException):
    def __init__(self, retry_after_s: int) -> None:
        super().__init__(503, "the request queue is full; retry later",
                         headers={"Retry-After": str(retry_after_s)})


SERVE_MALLOC_ARENAS = 2
"""glibc heaps ("arenas") of a server process. By default glibc opens up to 8 per core as threads allocate
(the request threads, the model's thread, the predictor's helper threads), and each keeps freed frame
buffers: over 500 served real frames the idle RSS then wandered by ~110 MB; with 2 heaps by ~35 MB
(docs/serve.md). ``MALLOC_ARENA_MAX`` in the environment wins (``runtime.allocator.limit_malloc_arenas``).
After each answer the freed memory goes back to the system (``runtime.allocator.release_freed_memory``:
glibc keeps freed blocks in its heaps, and a served real frame then left the RSS ~150 MB higher,
wandering by ±60 MB between requests; trimmed, it stays flat)."""


class AnswerTimeout(HTTPException):
    def __init__(self, seconds: float) -> None:
        super().__init__(504, f"no answer within {seconds:g} s (the server is busy or the frame is too "
                              "large)")


class RequestQueue:
    """At most ``max_pending`` jobs admitted; they run one at a time in one worker thread (the model's)."""

    def __init__(self, max_pending: int, timeout_s: float) -> None:
        if max_pending < 1:
            raise ValueError(f"max_pending must be ≥ 1, got {max_pending}")
        self.max_pending, self.timeout_s = max_pending, timeout_s
        self._executor = ThreadPoolExecutor(1, thread_name_prefix="edgegrasp-model")
        self._lock = threading.Lock()
        self.pending = 0

    def full(self) -> bool:
        return self.pending >= self.max_pending

    def _release(self, _future) -> None:
        with self._lock:
            self.pending -= 1
        try:  # after the job (its answer goes out meanwhile), before the next: hand freed memory back
            self._executor.submit(release_freed_memory)
        except RuntimeError:  # shut down
            pass

    async def run(self, job, retry_after_s: int):
        """``job()`` in the worker thread; :class:`ServerBusy` when full, 504 after the timeout."""
        with self._lock:
            if self.pending >= self.max_pending:
                raise ServerBusy(retry_after_s)
            self.pending += 1
        future = self._executor.submit(job)
        future.add_done_callback(self._release)  # when the model is done with it, not when we stop waiting
        try:
            return await asyncio.wait_for(asyncio.wrap_future(future), self.timeout_s)
        except asyncio.TimeoutError:  # a job not started yet is cancelled (and released) with the wait
            raise AnswerTimeout(self.timeout_s) from None

    def shutdown(self) -> None:
        self._executor.shutdown(wait=False, cancel_futures=True)


# ---------------------------------------------------------------------------------------------- guard
class BodyTooLarge(HTTPException):
    def __init__(self, limit: int) -> None:
        super().__init__(413, f"the request body is larger than {limit} bytes")


class BodyTimeout(HTTPException):
    def __init__(self, seconds: float) -> None:
        super().__init__(408, f"the request body stalled for more than {seconds:g} s")


def _error_body(name: str, message: str) -> bytes:
    return json.dumps({"error": name, "message": message}).encode()


async def _send_error(send, status: int, name: str, message: str, headers: dict[str, str] | None = None):
    body = _error_body(name, message)
    raw = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    raw += [(k.lower().encode(), v.encode()) for k, v in (headers or {}).items()]
    await send({"type": "http.response.start", "status": status, "headers": raw})
    await send({"type": "http.response.body", "body": body})


def token_matches(header: str | None, token: str) -> bool:
    """Whether an ``Authorization`` header carries ``Bearer <token>`` (constant-time comparison)."""
    scheme, _, given = (header or "").partition(" ")
    return scheme.lower() == "bearer" and hmac.compare_digest(given.strip().encode(), token.encode())


class Guard:
    """Plain ASGI middleware in front of the app: token, early 503, body-size limit, stalled bodies."""

    def __init__(self, app, token: str | None, limits: ServeLimits, queue: RequestQueue) -> None:
        self.app, self.token, self.limits, self.queue = app, token, limits, queue
        self.fastapi: FastAPI | None = None

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        if self.token and scope["path"] not in OPEN_PATHS and not token_matches(headers.get("authorization"),
                                                                                self.token):
            await _send_error(send, 401, "Unauthorized", "a valid 'Authorization: Bearer TOKEN' header is "
                              "required", {"WWW-Authenticate": "Bearer"})
            return
        limit = self.limits.max_body_bytes
        length = headers.get("content-length")
        if length is not None and (not length.isdigit() or int(length) > limit):
            await _send_error(send, 413, "BodyTooLarge", f"the request body is larger than {limit} bytes "
                              f"(Content-Length: {length})")
            return
        if scope["path"] in GRASP_PATHS and self.queue.full():  # before reading the body
            await _send_error(send, 503, "ServerBusy", "the request queue is full; retry later",
                              {"Retry-After": str(self.limits.retry_after_s)})
            return
        await self._call_limited(scope, receive, send, limit)

    async def _call_limited(self, scope, receive, send, limit: int) -> None:
        received, started = 0, False

        async def limited_receive():
            nonlocal received
            try:
                message = await asyncio.wait_for(receive(), self.limits.body_timeout_s)
            except asyncio.TimeoutError:
                raise BodyTimeout(self.limits.body_timeout_s) from None
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise BodyTooLarge(limit)
            return message

        async def tracked_send(message):
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, limited_receive, tracked_send)
        except HTTPException as exc:  # raised while reading outside a route (FastAPI answers inside ones)
            if started:
                raise
            await _send_error(send, exc.status_code, type(exc).__name__, str(exc.detail), exc.headers)


# ---------------------------------------------------------------------------------------------- answers
class GraspResponse(BaseModel):
    """The JSON answer of ``POST /v1/grasps``."""

    count: int
    frame: Literal["camera", "base"]
    columns: list[str]
    grasps: list[list[float]]
    timings: dict[str, float]
    model: str
    overlay_png: str | None = None
    """With ``?overlay=true``: the camera-frame grasps drawn on the colour image, a base64 PNG."""
    robot_rules: dict | None = None
    """With ``rules=recommended``: what the selection rules saw (``predict.robot_rules``: the settings, the
    table plane in the camera frame, each grasp's P(lifted) and cloud check); the grasps are in its order."""


class ErrorResponse(BaseModel):
    error: str
    message: str


@dataclass
class GraspRequest:
    """A request's fields, read from the form (bytes and text only), decoded in the worker thread."""

    uploads: dict[str, Upload]
    intrinsics: str | None = None
    depth_scale: float | None = None
    settings: dict = field(default_factory=dict)
    camera_to_base: str | None = None
    workspace: str | None = None
    overlay: bool = False
    rules: str = "none"


def _settings(given: dict) -> dict:
    """Per-request ``PredictorConfig`` changes, with the CLI's conventions (top_k 0 = all, a negative
    collision threshold = no filter)."""
    changes = {}
    if given.get("top_k") is not None:
        changes["top_k"] = None if given["top_k"] == 0 else given["top_k"]
    if given.get("collision_thresh") is not None:
        changes["collision_thresh"] = None if given["collision_thresh"] < 0 else given["collision_thresh"]
    if given.get("depth_preference") is not None:
        changes["depth_preference"] = given["depth_preference"]
    if given.get("gripper") is not None:
        changes["gripper"] = parse_gripper(given["gripper"])
    return changes


def answer(predictor: GraspPredictor, request: GraspRequest, limits: ServeLimits
           ) -> tuple[GraspSet, str, dict[str, float], bytes | None, dict | None]:
    """Grasps for one request (in the worker thread): decode, validate, predict (in the selection rules'
    order with ``rules=recommended``, and what they saw), transform; and the overlay PNG (the camera-frame
    grasps drawn on the colour image) where ``request.overlay``."""
    t0 = time.perf_counter()
    changes = _settings(request.settings)
    rules = RobotRules.recommended() if request.rules == "recommended" else None
    changes.update(predictor_changes(rules, predictor.config))  # as predict --rules recommended
    p = predictor.with_config(**changes) if changes else predictor
    frame = _frame(p, request, limits)
    t1 = time.perf_counter()
    grasps, seen = p.predict_frame(frame), None
    if rules is not None:
        grasps, seen = rules_applied(grasps, frame, rules, p.config)
    t2 = time.perf_counter()
    drawn = overlay_png(frame, grasps, p.config.gripper) if request.overlay else None
    frame_name = "camera"
    if request.camera_to_base is not None:
        grasps = grasps.transformed(parse_transform(request.camera_to_base, "camera_to_base"))
        frame_name = "base"
    t = p.last_timings
    timings = {"decode_s": t1 - t0, "prepare_s": t.prepare_s, "forward_s": t.forward_s,
               "postprocess_s": t.postprocess_s}
    if drawn is not None:
        timings["overlay_s"] = time.perf_counter() - t2
    return grasps, frame_name, timings, drawn, seen


def _frame(p: GraspPredictor, request: GraspRequest, limits: ServeLimits):
    up = request.uploads
    workspace = parse_workspace(request.workspace) if request.workspace is not None else None
    if "cloud" in up:
        return _cloud_frame(p, request, workspace, limits)
    for name in ("color", "depth"):
        if name not in up:
            raise _missing(name)
    rgb = decode_color(up["color"], limits.max_pixels)
    depth = decode_depth(up["depth"], limits.max_pixels)
    mask, target = _masks(up, limits)
    intrinsics, factor = _intrinsics(request, depth.shape)
    depth_scale = reconcile_depth_scale(request.depth_scale, factor)
    return p.make_frame(rgb, depth, intrinsics, mask=mask, workspace=workspace, depth_scale=depth_scale,
                        target=target)


def _masks(up: dict, limits: ServeLimits) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The uploaded workspace mask and target mask, each None when not sent."""
    return tuple(decode_mask(up[name], limits.max_pixels) if name in up else None  # type: ignore[return-value]
                 for name in ("mask", "target"))


def _cloud_frame(p: GraspPredictor, request: GraspRequest, workspace, limits: ServeLimits):
    """The frame of an organized point cloud (``cloud``; ``color`` optional; intrinsics optional:
    recovered from the grid)."""
    up = request.uploads
    for name, value in (("depth", "depth" in up), ("depth_scale", request.depth_scale is not None)):
        if value:
            raise InputError(f"{name} cannot be combined with cloud (its z is the depth, in metres)")
    points = decode_cloud(up["cloud"], limits.max_pixels)
    colors = decode_color(up["color"], limits.max_pixels) if "color" in up else None
    mask, target = _masks(up, limits)
    intrinsics = None
    if "meta" in up or request.intrinsics is not None:
        intrinsics, _factor = _intrinsics(request, points.shape)
    return p.make_cloud_frame(points, colors, mask=mask, intrinsics=intrinsics, workspace=workspace,
                              target=target)


def _missing(name: str) -> EdgeGraspError:
    return InputError(f"{name}: required (a multipart file field, or an array of that name in an .npz body)")


def _intrinsics(request: GraspRequest, shape: tuple[int, ...]):
    height, width = (int(shape[0]), int(shape[1])) if len(shape) >= 2 else (0, 0)
    if "meta" in request.uploads and request.intrinsics is not None:
        raise InputError("give intrinsics either as the 'intrinsics' JSON field or as a 'meta' .mat file, "
                         "not both")
    if "meta" in request.uploads:
        return read_meta_upload(request.uploads["meta"], max(width, 1), max(height, 1))
    if request.intrinsics is None:
        raise InputError('intrinsics: required: a JSON field {"fx", "fy", "cx", "cy"} or a meta.mat file '
                         "field 'meta'")
    return parse_intrinsics(request.intrinsics, max(width, 1), max(height, 1)), None


def grasps_json(grasps: GraspSet, frame: str, timings: dict[str, float], model: str,
                overlay: bytes | None = None, robot_rules: dict | None = None) -> bytes:
    array = grasps.to_array(np.float64)  # float64 JSON numbers round-trip exactly
    body = {"count": len(grasps), "frame": frame, "columns": list(GRASP_COLUMNS), "grasps": array.tolist(),
            "timings": timings, "model": model}
    if overlay is not None:
        body["overlay_png"] = base64.b64encode(overlay).decode("ascii")
    if robot_rules is not None:
        body["robot_rules"] = robot_rules
    return json.dumps(body).encode()


def grasps_npy(grasps: GraspSet) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, grasps.to_array())  # float32, as GraspSet.save_npy / graspnetAPI write it
    return buf.getvalue()


async def queued_answer(predictor: GraspPredictor, queue: RequestQueue, limits: ServeLimits, model_name: str,
                        request: GraspRequest, format: str, t0: float) -> Response:
    """``request``'s answer from the worker thread, through the bounded queue: JSON (or ``.npy`` with the
    timings in a header); an unexpected failure is logged and answered as a named 500."""
    started: list[float] = []

    def job():
        started.append(time.perf_counter())
        try:
            return answer(predictor, request, limits)
        except EdgeGraspError:
            raise
        except Exception as exc:  # a bug or an unforeseen input: logged here, a named 500 there
            log.exception("POST /v1/grasps failed")
            raise PredictionError(f"unexpected {type(exc).__name__} while answering the request "
                                  "(see the server log)") from exc

    if request.overlay and format == "npy":
        raise InputError("overlay: answered in the JSON format only (format=json)")
    result, frame_name, timings, drawn, seen = await queue.run(job, limits.retry_after_s)
    timings = {"queue_s": started[0] - t0, **timings, "total_s": time.perf_counter() - t0}
    if format == "npy":
        return Response(grasps_npy(result), media_type=NPY_MEDIA_TYPE,
                        headers={TIMINGS_HEADER: json.dumps(timings), FRAME_HEADER: frame_name})
    return Response(grasps_json(result, frame_name, timings, model_name, drawn, seen),
                    media_type="application/json")


def check_npz_content_type(header: str) -> None:
    """``POST /v1/grasps/npz`` takes ``application/x-npz`` (or ``application/octet-stream``) only."""
    kind = header.split(";")[0].strip().lower()
    if kind not in (NPZ_MEDIA_TYPE, "application/octet-stream"):
        raise InputError(f"body: Content-Type must be {NPZ_MEDIA_TYPE} (an np.savez archive), got "
                         f"{kind or 'none'!r}; multipart forms go to {API_PREFIX}/grasps")


# ---------------------------------------------------------------------------------------------- app
def model_info(predictor: GraspPredictor, sha256: str, limits: ServeLimits) -> dict:
    cfg = predictor.model.cfg
    settings = json.loads(json.dumps(grasp_settings(predictor.config), default=str))
    return {
        "name": f"{cfg.variant}_{cfg.size}",
        "variant": cfg.variant,
        "size": cfg.size,
        "checkpoint": predictor.checkpoint_path.name if predictor.checkpoint_path else None,
        "weights_sha256": sha256,
        "device": str(predictor.device),
        "settings": settings,
        "gripper": shipped_gripper_name(predictor.config.gripper),
        "limits": asdict(limits),
        "version": __version__,
        "worker_pid": os.getpid(),
    }


def _error_handlers(app: FastAPI) -> None:
    @app.exception_handler(EdgeGraspError)
    async def named_error(_request: Request, exc: EdgeGraspError):
        status = 500 if isinstance(exc, PredictionError) else 400
        return JSONResponse({"error": type(exc).__name__, "message": str(exc)}, status_code=status)

    @app.exception_handler(HTTPException)
    async def http_error(_request: Request, exc: HTTPException):
        name = type(exc).__name__ if type(exc) is not HTTPException else f"HTTP{exc.status_code}"
        return JSONResponse({"error": name, "message": str(exc.detail)}, status_code=exc.status_code,
                            headers=exc.headers)

    @app.exception_handler(RequestValidationError)
    async def validation_error(_request: Request, exc: RequestValidationError):
        parts = [f"{'.'.join(str(x) for x in e.get('loc', ()))}: {e.get('msg', '')}" for e in exc.errors()]
        return JSONResponse({"error": "RequestValidationError", "message": "; ".join(parts)},
                            status_code=422)


class FrameSettings(BaseModel):
    """A grasps request's settings, declared once for both routes: the form fields of the multipart
    ``POST /v1/grasps``, the query parameters of ``POST /v1/grasps/npz``."""

    intrinsics: str | None = Field(None, description='JSON {"fx", "fy", "cx", "cy"} or {"K": 3x3}')
    depth_scale: float | None = Field(None, description="raw depth units per metre (default 1000, or the "
                                      "meta.mat's factor_depth)")
    top_k: int | None = Field(None, description="grasps kept after NMS, 0 = all")
    collision_thresh: float | None = Field(None, description="collision filter threshold, < 0 = off")
    depth_preference: float | None = Field(None, description="in (0, 1]: see PredictorConfig")
    gripper: str | None = Field(None, description="a shipped gripper (franka_hand, robotiq_2f_85, "
                                "robotiq_2f_140, graspnet) or a JSON object of the six GripperSpec fields, "
                                "metres")
    camera_to_base: str | None = Field(None, description="JSON 4x4 rigid transform camera → base; the grasps "
                                       "are answered in the base frame")
    workspace: str | None = Field(None, description='JSON {"min": [x,y,z], "max": [x,y,z]} metres, optional '
                                  '"camera_to_box": 4x4')
    rules: Literal["none", "recommended"] = Field("none", description="recommended: the grasps in the order "
                                                  "simgrasp --rules recommended chooses them (predict "
                                                  "--rules recommended; robot_rules in the answer)")


class AnswerOptions(BaseModel):
    """How a grasps request is answered: query parameters of both routes."""

    format: Literal["json", "npy"] = Field("json", description="json, or npy: the (N, 17) float32 array, "
                                           f"timings in {TIMINGS_HEADER}")
    overlay: bool = Field(False, description="add overlay_png: the grasps drawn on the colour image, base64 "
                          "PNG (JSON only)")


class NpzParameters(AnswerOptions, FrameSettings):
    """The query parameters of ``POST /v1/grasps/npz``: the settings and the answer options."""


def _grasp_request(uploads: dict[str, Upload], settings: FrameSettings, options: AnswerOptions
                   ) -> GraspRequest:
    predictor_settings = {name: getattr(settings, name)
                          for name in ("top_k", "collision_thresh", "depth_preference", "gripper")}
    return GraspRequest(uploads, settings.intrinsics, settings.depth_scale, predictor_settings,
                        settings.camera_to_base, settings.workspace, options.overlay, settings.rules)


def _add_grasp_routes(app: FastAPI, answer_request, max_body_bytes: int, error_responses: dict) -> None:
    """``POST /v1/grasps`` (multipart) and ``POST /v1/grasps/npz`` (one ``.npz`` body of at most
    ``max_body_bytes``), both answered by ``await answer_request(request, format, t0)``."""

    @app.post(f"{API_PREFIX}/grasps", response_model=GraspResponse, responses=error_responses)
    async def grasps(
        settings: Annotated[FrameSettings, Form()],
        options: Annotated[AnswerOptions, Query()],
        color: Annotated[UploadFile | None, File(description="colour: PNG / JPEG, or (H, W, 3) uint8 "
                                                 ".npy")] = None,
        depth: Annotated[UploadFile | None, File(description="depth aligned to colour: 16-bit PNG or (H, W) "
                                                 ".npy, in depth_scale units per metre")] = None,
        cloud: Annotated[UploadFile | None, File(description="instead of depth: an organized (H, W, 3) point "
                                                 "cloud .npy, metres, camera frame (NaN = no reading); "
                                                 "color optional, intrinsics recovered when absent")] = None,
        meta: Annotated[UploadFile | None, File(description="GraspNet meta.mat (intrinsic_matrix, "
                                                "factor_depth)")] = None,
        mask: Annotated[UploadFile | None, File(description="workspace mask: image or .npy, nonzero = "
                                                "inside")] = None,
        target: Annotated[UploadFile | None, File(description="target mask: image or .npy, nonzero = the "
                                                  "object to grasp; only grasps on it are returned, "
                                                  "checked against the whole workspace")] = None,
    ):
        t0 = time.perf_counter()
        files = {"color": color, "depth": depth, "cloud": cloud, "meta": meta, "mask": mask, "target": target}
        uploads = {name: Upload(name, await f.read()) for name, f in files.items() if f is not None}
        return await answer_request(_grasp_request(uploads, settings, options), options.format, t0)

    @app.post(f"{API_PREFIX}/grasps/npz", response_model=GraspResponse, responses=error_responses,
              openapi_extra={"requestBody": {"required": True, "content": {NPZ_MEDIA_TYPE: {"schema": {
                  "type": "string", "format": "binary",
                  "description": "np.savez(color=, depth= | cloud=, mask=, target=, meta=): the multipart "
                                 "files' arrays in one archive (meta: a meta.mat's bytes as uint8)"}}}}})
    async def grasps_npz(http: Request, params: Annotated[NpzParameters, Query()]):
        """``POST /v1/grasps`` with one binary body: an ``.npz`` of the frame's arrays (no multipart
        encoding, no PNG decode on either side), the settings as query parameters of the same names."""
        t0 = time.perf_counter()
        check_npz_content_type(http.headers.get("content-type", ""))
        uploads = read_npz_body(await http.body(), max_body_bytes)
        return await answer_request(_grasp_request(uploads, params, params), params.format, t0)


def create_app(predictor: GraspPredictor, token: str | None = None, limits: ServeLimits | None = None
               ) -> Guard:
    """The ASGI app serving ``predictor``: the FastAPI app (``.fastapi``) behind :class:`Guard`'s checks
    (``.queue`` is its :class:`RequestQueue`)."""
    limits = limits or ServeLimits()
    limit_malloc_arenas(SERVE_MALLOC_ARENAS)  # before the queue's and the request handlers' threads exist
    queue = RequestQueue(limits.max_pending, limits.request_timeout_s)
    sha256 = predictor.weights_sha256()
    info = model_info(predictor, sha256, limits)

    @contextlib.asynccontextmanager
    async def lifespan(_app: FastAPI):
        yield
        queue.shutdown()

    app = FastAPI(title="edgegrasp", version=__version__, lifespan=lifespan,
                  description="7-DoF parallel-jaw grasps (graspnetAPI's 17 columns) for one RGB-D frame.")
    _error_handlers(app)
    error_responses = {code: {"model": ErrorResponse} for code in (400, 401, 408, 413, 422, 500, 503, 504)}

    @app.get(f"{API_PREFIX}/health")
    async def health() -> dict:
        return {"status": "ok", "pending": queue.pending, "max_pending": queue.max_pending}

    @app.get(f"{API_PREFIX}/model")
    async def model() -> dict:
        return info

    async def answer_request(request: GraspRequest, format: str, t0: float) -> Response:
        return await queued_answer(predictor, queue, limits, info["name"], request, format, t0)

    _add_grasp_routes(app, answer_request, limits.max_body_bytes, error_responses)
    guarded = Guard(app, token, limits, queue)
    guarded.fastapi = app
    return guarded
