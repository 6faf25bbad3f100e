"""``edgegrasp serve``'s API (FastAPI's TestClient, in-process): the same grasps as GraspPredictor, the
predictor's named errors as 4xx JSON, the guard (token, body limit, pixel limit), the bounded queue
(503 + Retry-After), the timeout (504), an unexpected failure (500 JSON), and the server answering the
next request after each."""

from __future__ import annotations

import io
import json
import struct
import threading
import time
import zipfile
import zlib

import numpy as np
import pytest
from fastapi.testclient import TestClient
from serve_helpers import (
    FLOAT_TOL,
    frame_data,
    frame_files,
    npy_bytes,
    png_bytes,
    small_frame,
)

from edgegrasp.cli.main import main
from edgegrasp.cli.serve import TOKEN_ENV, is_loopback, resolve_token
from edgegrasp.data.meta import write_meta
from edgegrasp.errors import InputError
from edgegrasp.grasp.gripper import GripperSpec, load_gripper
from edgegrasp.serve import app as serve_app
from edgegrasp.serve.app import GRASP_COLUMNS, create_app
from edgegrasp.serve.limits import ServeLimits

TOKEN = "test-token-0123456789abcdef"
T_BASE_CAM = np.array([[0.0, -1.0, 0.0, 0.4], [-1.0, 0.0, 0.0, 0.1], [0.0, 0.0, -1.0, 0.9], [0, 0, 0, 1.0]])


@pytest.fixture(scope="module")
def client(tiny_predictor):
    with TestClient(create_app(tiny_predictor)) as c:
        yield c


@pytest.fixture(scope="module")
def frame():
    return small_frame()


def _post(client, files, data, params=None, headers=None):
    return client.post("/v1/grasps", files=files, data=data, params=params, headers=headers)


def _served(response) -> np.ndarray:
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["columns"] == list(GRASP_COLUMNS) and body["count"] == len(body["grasps"])
    return np.asarray(body["grasps"], dtype=np.float64).reshape(-1, 17)


def _still_answers(client, frame) -> None:
    assert client.get("/v1/health").json()["status"] == "ok"
    assert _served(_post(client, frame_files(frame), frame_data(frame, top_k=3))).shape == (3, 17)


def test_health_model_and_schema(client, tiny_predictor):
    assert client.get("/v1/health").json() == {"status": "ok", "pending": 0, "max_pending": 4}
    info = client.get("/v1/model").json()
    assert info["name"] == "edgegrasp_tiny" and info["variant"] == "edgegrasp" and info["size"] == "tiny"
    assert info["weights_sha256"] == tiny_predictor.weights_sha256()
    assert info["settings"]["top_k"] == tiny_predictor.config.top_k
    assert "/" not in info["checkpoint"]  # the file's name, not where it lies on the server
    schema = client.get("/openapi.json").json()
    assert {"/v1/grasps", "/v1/health", "/v1/model"} <= set(schema["paths"])


def test_grasps_equal_the_predictors(client, tiny_predictor, frame, tmp_path):
    expected = tiny_predictor.predict(frame.rgb, frame.depth_mm, frame.intrinsics).to_array(np.float64)
    assert len(expected) > 0
    served = _served(_post(client, frame_files(frame), frame_data(frame)))
    np.testing.assert_allclose(served, expected, rtol=0, atol=FLOAT_TOL)
    body = _post(client, frame_files(frame), frame_data(frame)).json()
    assert set(body["timings"]) == {"queue_s", "decode_s", "prepare_s", "forward_s", "postprocess_s",
                                    "total_s"}
    # the same frame with a GraspNet meta.mat for intrinsics and depth scale, and the depth as .npy
    meta = write_meta(tmp_path / "meta.mat", {}, frame.intrinsics.matrix, factor_depth=1000.0).read_bytes()
    files = {"color": frame_files(frame)["color"], "depth": ("depth.npy", npy_bytes(frame.depth_mm)),
             "meta": ("meta.mat", meta)}
    np.testing.assert_allclose(_served(_post(client, files, {})), expected, rtol=0, atol=FLOAT_TOL)
    # metres as float32 .npy with depth_scale=1
    files = {"color": frame_files(frame)["color"],
             "depth": ("d.npy", npy_bytes(frame.depth_mm.astype(np.float32) / 1000))}
    np.testing.assert_allclose(_served(_post(client, files, frame_data(frame, depth_scale=1))), expected,
                               rtol=0, atol=1e-5)


def _corner(shape) -> np.ndarray:
    target = np.zeros(shape, bool)
    target[:3, :3] = True
    return target


def test_a_target_mask_gives_the_predictors_grasps_on_it(client, tiny_predictor, frame):
    from serve_helpers import BOX_COLS, BOX_ROWS

    target = np.zeros(frame.depth_mm.shape, bool)
    target[BOX_ROWS, BOX_COLS] = True
    expected = tiny_predictor.predict(frame.rgb, frame.depth_mm, frame.intrinsics, target=target)
    assert len(expected) > 0
    files = {**frame_files(frame), "target": ("t.png", png_bytes(target.astype(np.uint8) * 255))}
    served = _served(_post(client, files, frame_data(frame)))
    np.testing.assert_allclose(served, expected.to_array(np.float64), rtol=0, atol=FLOAT_TOL)
    on_box = _served(_post(client, files, frame_data(frame, top_k=1000)))
    everything = _served(_post(client, frame_files(frame), frame_data(frame, top_k=1000)))
    assert len(everything) > len(on_box) > 0


def test_rules_recommended_answers_the_grasps_in_predict_s_rules_order(client, tiny_predictor, frame):
    """``rules=recommended``: the same grasps and order as ``rank_for_robot`` on the predictor's (with the
    table lift), and the answer says what the rules saw."""
    from edgegrasp.grasp.selection import RECOMMENDED_RULES
    from edgegrasp.predict.robot_rules import RobotRules, rank_for_robot

    p = tiny_predictor.with_config(lift_above_plane=RECOMMENDED_RULES["table_margin"])
    made = p.make_frame(frame.rgb, frame.depth_mm, frame.intrinsics)
    ranked = rank_for_robot(p.predict_frame(made), made.point_cloud(), RobotRules.recommended(),
                            p.config.gripper, p.config.sampling_seed)
    response = _post(client, frame_files(frame), frame_data(frame, rules="recommended"))
    served = _served(response)
    np.testing.assert_allclose(served, ranked.grasps.to_array(np.float64), rtol=0, atol=FLOAT_TOL)
    seen = response.json()["robot_rules"]
    assert len(served) > 0 and seen["clear"] == ranked.clear.tolist() and len(seen["p_lifted"]) == len(served)
    assert seen["settings"]["max_approach_deg"] == RECOMMENDED_RULES["max_approach_deg"]
    assert "robot_rules" not in _post(client, frame_files(frame), frame_data(frame)).json()
    assert _post(client, frame_files(frame), frame_data(frame, rules="best")).status_code == 422


def test_npy_format_is_graspnetapis_array(client, tiny_predictor, frame):
    r = _post(client, frame_files(frame), frame_data(frame), params={"format": "npy"})
    assert r.status_code == 200 and r.headers["content-type"] == "application/x-npy"
    array = np.load(io.BytesIO(r.content), allow_pickle=False)
    assert array.dtype == np.float32 and array.shape[1] == 17
    expected = tiny_predictor.predict(frame.rgb, frame.depth_mm, frame.intrinsics).to_array()
    np.testing.assert_array_equal(array, expected)
    assert "total_s" in json.loads(r.headers["x-edgegrasp-timings"])
    assert r.headers["x-edgegrasp-frame"] == "camera"


def test_overlay_png_is_the_camera_frame_drawing(client, tiny_predictor, frame):
    """``?overlay=true``: the answer's base64 PNG is what ``predict`` writes as overlay.png for the same
    grasps, in the camera frame even when the grasps are answered in the base frame."""
    import base64

    from PIL import Image

    from edgegrasp.predict.outputs import overlay_png

    p = tiny_predictor.with_config(top_k=5)
    grasps = p.predict(frame.rgb, frame.depth_mm, frame.intrinsics)
    drawn = np.asarray(Image.open(io.BytesIO(overlay_png(p.make_frame(frame.rgb, frame.depth_mm,
                                                                      frame.intrinsics), grasps))))
    assert (drawn != frame.rgb).any()  # the grasps changed pixels
    for extra in ({}, {"camera_to_base": json.dumps(T_BASE_CAM.tolist())}):
        r = _post(client, frame_files(frame), frame_data(frame, top_k=5, **extra), params={"overlay": "true"})
        body = r.json()
        assert r.status_code == 200 and "overlay_s" in body["timings"], r.text
        served = np.asarray(Image.open(io.BytesIO(base64.b64decode(body["overlay_png"]))))
        assert served.shape == frame.rgb.shape
        np.testing.assert_array_equal(served, drawn)
    assert "overlay_png" not in _post(client, frame_files(frame), frame_data(frame)).json()
    r = _post(client, frame_files(frame), frame_data(frame), params={"overlay": "true", "format": "npy"})
    assert r.status_code == 400 and "JSON format only" in r.json()["message"]


def test_per_request_settings_and_base_frame(client, tiny_predictor, frame):
    p = tiny_predictor.with_config(top_k=7, depth_preference=1.0)
    expected = p.predict(frame.rgb, frame.depth_mm, frame.intrinsics)
    served = _served(_post(client, frame_files(frame), frame_data(frame, top_k=7, depth_preference=1.0)))
    np.testing.assert_allclose(served, expected.to_array(np.float64), rtol=0, atol=FLOAT_TOL)
    data = frame_data(frame, top_k=7, depth_preference=1.0, camera_to_base=json.dumps(T_BASE_CAM.tolist()))
    r = _post(client, frame_files(frame), data)
    np.testing.assert_allclose(_served(r), expected.transformed(T_BASE_CAM).to_array(np.float64), rtol=0,
                               atol=FLOAT_TOL)
    assert r.json()["frame"] == "base"
    assert len(_served(_post(client, frame_files(frame), frame_data(frame, top_k=0)))) >= 7  # 0 = all


def _nan_depth(frame):
    d = frame.depth_mm.astype(np.float32) / 1000
    d[3, 4] = np.nan
    return {"depth": ("d.npy", npy_bytes(d))}, {"depth_scale": "1"}


def _bomb_png(width: int = 100_000, height: int = 100_000) -> bytes:
    """A PNG header announcing width x height pixels (no pixel data): decoding it would take 10 GB."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    idat = zlib.compress(b"\x00" * 1000)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def _pickled_npy():
    buf = io.BytesIO()
    np.save(buf, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    return buf.getvalue()


NEGATIVE_FX = json.dumps({"fx": -1, "fy": 1, "cx": 1, "cy": 1})
BAD_REQUESTS = {
    # name: (files to replace, fields to add / replace, expected status, error name, message part)
    "nan depth": (_nan_depth, 400, "InputError", "NaN depth"),
    "half-size depth": (lambda f: ({"depth": ("d.png", png_bytes(f.depth_mm[::2, ::2]))}, {}), 400,
                        "InputError", "align the depth to the colour image"),
    "metres read as millimetres": (
        lambda f: ({"depth": ("d.npy", npy_bytes(f.depth_mm.astype(np.float32) / 1000))},
                   {"depth_scale": "1000"}),
        400, "InputError", "depth_scale=1"),
    "millimetres as metres": (lambda f: ({}, {"depth_scale": "1"}), 400, "InputError",
                              "millimetres given as metres"),
    "8-bit depth png": (lambda f: ({"depth": ("d.png", png_bytes((f.depth_mm // 4).astype(np.uint8)))}, {}),
                        400, "InputError", "16-bit"),
    "garbage colour": (lambda f: ({"color": ("c.png", b"not an image")}, {}), 400, "InputError",
                       "color: cannot be read as an image"),
    "image bomb": (lambda f: ({"color": ("c.png", _bomb_png())}, {}), 400, "InputError", "pixels"),
    "truncated npy": (lambda f: ({"depth": ("d.npy", npy_bytes(f.depth_mm)[:-10])}, {}), 400, "InputError",
                      "truncated"),
    "pickled npy": (lambda f: ({"depth": ("d.npy", _pickled_npy())}, {}), 400, "InputError", "dtype object"),
    "3-channel depth": (lambda f: ({"depth": ("d.npy", npy_bytes(np.stack([f.depth_mm] * 3, -1)))}, {}), 400,
                        "InputError", "single-channel"),
    "no colour": (lambda f: ({"color": None}, {}), 400, "InputError", "color: required"),
    "no intrinsics": (lambda f: ({}, {"intrinsics": None}), 400, "InputError", "intrinsics: required"),
    "bad intrinsics json": (lambda f: ({}, {"intrinsics": "{fx: 1"}), 400, "InputError", "not valid JSON"),
    "intrinsics of another size": (
        lambda f: ({}, {"intrinsics": json.dumps({"fx": 150, "fy": 150, "cx": 79.5, "cy": 59.5, "width": 640,
                                                  "height": 480})}),
        400, "InputError", "intrinsics are for 640x480"),
    "negative focal length": (lambda f: ({}, {"intrinsics": NEGATIVE_FX}),
                              400, "InputError", "positive focal length"),
    "not a rigid transform": (lambda f: ({}, {"camera_to_base": json.dumps(np.ones((4, 4)).tolist())}), 400,
                              "InputError", "not a rigid transform"),
    "mask of another shape": (lambda f: ({"mask": ("m.npy", npy_bytes(np.ones((5, 5), bool)))}, {}), 400,
                              "InputError", "workspace mask has shape"),
    "empty mask": (lambda f: ({"mask": ("m.npy", npy_bytes(np.zeros(f.depth_mm.shape, bool)))}, {}), 400,
                   "EmptyWorkspaceError", "empty"),
    "target of another shape": (lambda f: ({"target": ("t.npy", npy_bytes(np.ones((5, 5), bool)))}, {}), 400,
                                "InputError", "target mask has shape"),
    "target off the depth": (lambda f: ({"target": ("t.npy", npy_bytes(_corner(f.depth_mm.shape)))},
                                        {"workspace": json.dumps({"min": [-0.05, -0.05, 0.1],
                                                                  "max": [0.05, 0.05, 0.7]})}),
                             400, "EmptyWorkspaceError", "target mask has no pixel"),
    "depth preference out of range": (lambda f: ({}, {"depth_preference": "1.5"}), 400, "InputError",
                                      "depth_preference"),
    "nan collision threshold": (lambda f: ({}, {"collision_thresh": "nan"}), 400, "InputError",
                                "collision_thresh"),
    "cloud and depth": (lambda f: ({"cloud": ("c.npy", npy_bytes(np.zeros((120, 160, 3), np.float32)))}, {}),
                        400, "InputError", "depth cannot be combined with cloud"),
    "cloud not npy": (lambda f: ({"depth": None, "cloud": ("c.png", png_bytes(f.rgb))}, {}), 400,
                      "InputError", "expected an .npy file"),
    "unorganized cloud": (lambda f: ({"depth": None, "cloud": ("c.npy", npy_bytes(np.ones((500, 3))))}, {}),
                          400, "InputError", "organized"),
    "top_k not a number": (lambda f: ({}, {"top_k": "many"}), 422, "RequestValidationError", "top_k"),
    "unknown format": (lambda f: ({}, {"__params": {"format": "xml"}}), 422, "RequestValidationError",
                       "format"),
}


@pytest.mark.parametrize("name", list(BAD_REQUESTS))
def test_bad_input_answers_its_named_error_and_the_server_goes_on(client, frame, name):
    make, status, error, message = BAD_REQUESTS[name]
    new_files, new_data = make(frame)
    files = {**frame_files(frame), **new_files}
    data = {**frame_data(frame), **new_data}
    params = data.pop("__params", None)
    r = _post(client, {k: v for k, v in files.items() if v is not None},
              {k: v for k, v in data.items() if v is not None}, params=params)
    assert r.status_code == status, r.text
    body = r.json()
    assert body["error"] == error and message in body["message"], body
    assert "Traceback" not in r.text
    _still_answers(client, frame)


def test_wrong_content_types_and_malformed_bodies(client, frame):
    r = client.post("/v1/grasps", content=b'{"color": "x"}', headers={"content-type": "application/json"})
    assert r.status_code in (400, 422) and "error" in r.json()
    boundary = "xyz"
    broken = (f"--{boundary}\r\nContent-Disposition: form-data; name=\"color\"; filename=\"c.png\"\r\n\r\n"
              "abc").encode()  # no closing boundary: a truncated upload
    r = client.post("/v1/grasps", content=broken,
                    headers={"content-type": f"multipart/form-data; boundary={boundary}"})
    assert 400 <= r.status_code < 500 and "error" in r.json()
    r = client.post("/v1/grasps", content=b"\x00" * 100, headers={"content-type": "multipart/form-data"})
    assert 400 <= r.status_code < 500 and "error" in r.json()
    _still_answers(client, frame)


def test_per_request_gripper_by_name_or_numbers_never_a_path(client, tiny_predictor, frame, tmp_path):
    assert client.get("/v1/model").json()["gripper"] == "graspnet"
    everything = tiny_predictor.with_config(top_k=None)
    args = (frame.rgb, frame.depth_mm, frame.intrinsics)
    franka = everything.with_config(gripper="franka_hand").predict(*args)
    served = _served(_post(client, frame_files(frame), frame_data(frame, top_k=0, gripper="franka_hand")))
    np.testing.assert_allclose(served, franka.to_array(np.float64), rtol=0, atol=FLOAT_TOL)
    assert len(served) and served[:, 1].max() <= 0.08 + 1e-9
    # a gripper of one's own, as numbers: narrower than some of the untrained model's widths
    own = {**load_gripper("franka_hand").to_dict(), "max_width": 0.03}
    assert (everything.predict(*args).widths > 0.03).any()
    expected = everything.with_config(gripper=GripperSpec(**own)).predict(*args)
    served = _served(_post(client, frame_files(frame), frame_data(frame, top_k=0, gripper=json.dumps(own))))
    np.testing.assert_allclose(served, expected.to_array(np.float64), rtol=0, atol=FLOAT_TOL)
    assert len(served) and served[:, 1].max() <= 0.03 + 1e-9
    spec = tmp_path / "spec.yaml"  # a valid spec file on the server's disk: not opened
    spec.write_text("".join(f"{k}: {v}\n" for k, v in own.items()))
    # a bad spec's numbers are a ConfigError (an InputError); the other refusals are InputErrors
    for value, message, name in ((str(spec), "opens no spec file a client names", "InputError"),
                                 (json.dumps({**own, "max_width": 80}), "in metres", "ConfigError"),
                                 (json.dumps({"max_width": 0.08}), "missing", "ConfigError"),
                                 ("{not json", "gripper: not valid JSON", "InputError")):
        r = _post(client, frame_files(frame), frame_data(frame, gripper=value))
        assert r.status_code == 400 and r.json()["error"] == name, r.text
        assert message in r.json()["message"]
    _still_answers(client, frame)


def test_limits_on_body_and_pixels(tiny_predictor, frame):
    files, data = frame_files(frame), frame_data(frame)
    with TestClient(create_app(tiny_predictor, limits=ServeLimits(max_body_bytes=4000))) as c:
        r = _post(c, files, data)
        assert r.status_code == 413 and r.json()["error"] == "BodyTooLarge"
        assert c.get("/v1/health").status_code == 200
    with TestClient(create_app(tiny_predictor, limits=ServeLimits(max_pixels=100 * 100))) as c:
        r = _post(c, files, data)
        assert r.status_code == 400 and "more than the 10000 pixels" in r.json()["message"]
        # .npy arrays too: each field in turn is the large one, the others small enough to pass decoding
        small = {"color": np.zeros((8, 8, 3), np.uint8), "depth": np.ones((8, 8), np.uint16)}
        large = {"color": frame.rgb, "depth": frame.depth_mm, "cloud": np.zeros((120, 160, 3), np.float32)}
        for field, array in large.items():
            as_npy = {name: (f"{name}.npy", npy_bytes(small[name])) for name in ("color", "depth")}
            as_npy = {k: v for k, v in as_npy.items() if not (field == "cloud" and k == "depth")}
            as_npy[field] = (f"{field}.npy", npy_bytes(array))
            r = _post(c, as_npy, data)
            assert r.status_code == 400, r.text
            assert f"{field}: a 160x120 array has more than the 10000 pixels" in r.json()["message"]


def test_token_missing_or_wrong_is_refused(tiny_predictor, frame):
    with TestClient(create_app(tiny_predictor, token=TOKEN)) as c:
        assert c.get("/v1/health").status_code == 200  # the liveness probe is open
        for headers in ({}, {"Authorization": "Bearer wrong"}, {"Authorization": f"Basic {TOKEN}"},
                        {"Authorization": TOKEN}):
            for r in (c.get("/v1/model", headers=headers),
                      _post(c, frame_files(frame), frame_data(frame), headers=headers),
                      c.get("/openapi.json", headers=headers)):
                assert r.status_code == 401 and r.json()["error"] == "Unauthorized"
                assert r.headers["www-authenticate"] == "Bearer"
        good = {"Authorization": f"Bearer {TOKEN}"}
        assert c.get("/v1/model", headers=good).status_code == 200
        assert _served(_post(c, frame_files(frame), frame_data(frame), headers=good)).shape[1] == 17


class _Blocked:
    """``serve.app.answer`` held until released (the model busy with a long frame)."""

    def __init__(self, monkeypatch):
        self.release, self.entered = threading.Event(), threading.Semaphore(0)
        real = serve_app.answer

        def slow(*args, **kwargs):
            self.entered.release()
            self.release.wait(60)
            return real(*args, **kwargs)

        monkeypatch.setattr(serve_app, "answer", slow)


def test_full_queue_answers_503_with_retry_after(tiny_predictor, frame, monkeypatch):
    blocked = _Blocked(monkeypatch)
    with TestClient(create_app(tiny_predictor, limits=ServeLimits(max_pending=2))) as c:
        results: list = [None] * 20

        def call(i):
            results[i] = _post(c, frame_files(frame), frame_data(frame, top_k=2))

        first = [threading.Thread(target=call, args=(i,)) for i in range(2)]
        for t in first:
            t.start()
        assert blocked.entered.acquire(timeout=60)  # one runs ...
        deadline = time.monotonic() + 60  # ... and one waits (its upload read under load): the queue is full
        while c.get("/v1/health").json()["pending"] < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        rest = [threading.Thread(target=call, args=(i,)) for i in range(2, 20)]
        for t in rest:
            t.start()
        for t in rest:
            t.join(60)
        for r in results[2:]:
            assert r.status_code == 503 and r.json()["error"] == "ServerBusy"
            assert r.headers["retry-after"] == "1"
        assert c.get("/v1/health").json()["pending"] == 2
        blocked.release.set()
        for t in first:
            t.join(60)
        assert [r.status_code for r in results[:2]] == [200, 200]
        assert c.get("/v1/health").json()["pending"] == 0
        _still_answers(c, frame)


def test_a_request_past_its_timeout_answers_504(tiny_predictor, frame, monkeypatch):
    blocked = _Blocked(monkeypatch)
    with TestClient(create_app(tiny_predictor, limits=ServeLimits(request_timeout_s=0.3))) as c:
        r = _post(c, frame_files(frame), frame_data(frame))
        assert r.status_code == 504 and r.json()["error"] == "AnswerTimeout"
        assert c.get("/v1/health").json()["pending"] == 1  # the model still works on it: its slot is held
        blocked.release.set()
        c.app.queue.timeout_s = 60.0  # the next request on this busy machine takes longer than 0.3 s
        _still_answers(c, frame)
        assert c.get("/v1/health").json()["pending"] == 0


def test_an_unexpected_failure_is_a_named_500_and_the_server_goes_on(tiny_predictor, frame, monkeypatch):
    def boom(*_args, **_kwargs):
        raise RuntimeError("boom at /secret/path")

    with TestClient(create_app(tiny_predictor)) as c:
        monkeypatch.setattr(serve_app, "answer", boom)
        r = _post(c, frame_files(frame), frame_data(frame))
        assert r.status_code == 500 and r.json()["error"] == "PredictionError"
        assert "Traceback" not in r.text and "/secret/path" not in r.text
        monkeypatch.undo()
        _still_answers(c, frame)


# ---------------------------------------------------------------------------------------------- the command
def test_loopback_needs_no_token_any_other_address_does(monkeypatch):
    monkeypatch.delenv(TOKEN_ENV, raising=False)
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5") and not is_loopback("robot.local")
    assert resolve_token("127.0.0.1", None) is None
    with pytest.raises(InputError, match="token is required"):
        resolve_token("0.0.0.0", None)
    with pytest.raises(InputError, match="at least 16 characters"):
        resolve_token("0.0.0.0", "short")
    assert resolve_token("0.0.0.0", TOKEN) == TOKEN
    monkeypatch.setenv(TOKEN_ENV, TOKEN)
    assert resolve_token("192.168.1.5", None) == TOKEN


def test_serve_refuses_a_public_address_without_a_token_before_loading(monkeypatch, capsys):
    monkeypatch.delenv(TOKEN_ENV, raising=False)
    assert main(["serve", "--host", "0.0.0.0", "--checkpoint", "/nonexistent.pt"]) == 2
    assert "token is required" in capsys.readouterr().err


def _npz(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def test_npz_body_and_its_refusals(client, tiny_predictor, frame):
    """``POST /v1/grasps/npz``: the frame's arrays in one ``np.savez`` body (compressed too), settings as
    query parameters; a body that is not an .npz, an unknown array, a compressed bomb and a wrong content
    type each get a named 400, and the server answers the next request."""
    url = "/v1/grasps/npz"
    k = json.dumps({"K": frame.intrinsics.matrix.tolist()})
    expected = tiny_predictor.with_config(top_k=3).predict(frame.rgb, frame.depth_mm, frame.intrinsics)
    for body in (_npz(color=frame.rgb, depth=frame.depth_mm),
                 _compressed(color=frame.rgb, depth=frame.depth_mm)):
        r = client.post(url, content=body, params={"intrinsics": k, "top_k": 3},
                        headers={"content-type": "application/x-npz"})
        np.testing.assert_allclose(_served(r), expected.to_array(np.float64), rtol=0, atol=FLOAT_TOL)
    bomb = io.BytesIO()  # 64 MiB of zeros that deflate to ~64 KiB: over a 1 MiB limit once inflated
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("depth.npy", npy_bytes(np.zeros((4096, 4096), np.float32)))
    small = TestClient(create_app(tiny_predictor, limits=ServeLimits(max_body_bytes=1 << 20)))
    cases = ((client, b"not a zip", "application/x-npz", "not an .npz archive"),
             (client, _npz(color=frame.rgb, depth=frame.depth_mm, extra=np.ones(3)), "application/x-npz",
              "unknown array 'extra.npy'"),
             (client, _npz(color=frame.rgb), "application/x-npz", "depth: required"),
             (client, _npz(color=frame.rgb, depth=frame.depth_mm), "text/plain", "Content-Type must be"),
             (small, bomb.getvalue(), "application/x-npz", "more than 1048576 bytes uncompressed"))
    for c, body, kind, message in cases:
        r = c.post(url, content=body, params={"intrinsics": k}, headers={"content-type": kind})
        assert r.status_code == 400 and r.json()["error"] == "InputError", r.text
        assert message in r.json()["message"], r.text
    _still_answers(client, frame)


def _compressed(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def test_the_server_caps_glibcs_heaps_unless_the_user_did(monkeypatch):
    """``limit_malloc_arenas``: glibc's ``mallopt`` takes the cap (its idle RSS otherwise wanders by ~110 MB
    over 500 frames, docs/serve.md); a ``MALLOC_ARENA_MAX`` of the user's is left alone."""
    import platform

    from edgegrasp.runtime.allocator import limit_malloc_arenas
    from edgegrasp.serve.app import SERVE_MALLOC_ARENAS

    monkeypatch.setenv("MALLOC_ARENA_MAX", "4")
    assert limit_malloc_arenas(SERVE_MALLOC_ARENAS) is False
    monkeypatch.delenv("MALLOC_ARENA_MAX")
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        pytest.skip("glibc's mallopt only")
    assert SERVE_MALLOC_ARENAS >= 1 and limit_malloc_arenas(SERVE_MALLOC_ARENAS) is True
