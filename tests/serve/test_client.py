"""``edgegrasp.client.GraspClient`` against a real uvicorn server in this process: the same grasps as
``GraspPredictor`` for the same frame (arrays, files, the real RealSense frame), the server's named errors
as the same classes, a token, a full queue, and raw sockets that send half a body or stall."""

from __future__ import annotations

import io
import socket
import threading

import numpy as np
import pytest
from live_server import live_server
from PIL import Image
from serve_helpers import FLOAT_TOL, small_frame

from edgegrasp.client import GraspClient, ServerBusyError, ServerError, ServerUnreachableError
from edgegrasp.data.images import write_depth, write_rgb
from edgegrasp.data.meta import write_meta
from edgegrasp.errors import InputError
from edgegrasp.grasp.gripper import GripperSpec, load_gripper
from edgegrasp.predict.config import EmptyWorkspaceError, WorkspaceBox
from edgegrasp.serve import app as serve_app
from edgegrasp.serve.app import create_app
from edgegrasp.serve.limits import ServeLimits

TOKEN = "client-test-token-0123456789"
T_BASE_CAM = np.array([[0.0, -1.0, 0.0, 0.4], [-1.0, 0.0, 0.0, 0.1], [0.0, 0.0, -1.0, 0.9], [0, 0, 0, 1.0]])


@pytest.fixture(scope="module")
def server(tiny_predictor):
    with live_server(create_app(tiny_predictor, limits=ServeLimits(body_timeout_s=1.0))) as (url, port):
        yield url, port


@pytest.fixture(scope="module")
def client(server):
    return GraspClient(server[0])


def _same(a, b, atol=FLOAT_TOL):
    assert len(a) == len(b) > 0
    np.testing.assert_allclose(a.to_array(np.float64), b.to_array(np.float64), rtol=0, atol=atol)


def test_client_grasps_equal_the_predictors(client, tiny_predictor):
    f = small_frame()
    expected = tiny_predictor.predict(f.rgb, f.depth_mm, f.intrinsics)
    _same(client.predict(f.rgb, f.depth_mm, f.intrinsics), expected)
    assert set(client.last_timings) >= {"queue_s", "forward_s", "total_s", "round_trip_s"}
    # settings, a mask, a workspace box, a base frame
    mask = np.zeros(f.depth_mm.shape, bool)
    mask[20:100, 30:140] = True
    box = WorkspaceBox((-0.2, -0.2, 0.1), (0.2, 0.2, 0.7))
    expected = tiny_predictor.with_config(top_k=5, depth_preference=0.9).predict(
        f.rgb, f.depth_mm, f.intrinsics, mask=mask, workspace=box)
    served = client.predict(f.rgb, f.depth_mm, f.intrinsics, mask=mask, workspace=box, top_k=5,
                            depth_preference=0.9)
    _same(served, expected)
    in_base = client.predict(f.rgb, f.depth_mm, f.intrinsics, mask=mask, workspace=box, top_k=5,
                             depth_preference=0.9, camera_to_base=T_BASE_CAM)
    assert client.last_frame == "base"
    _same(in_base, expected.transformed(T_BASE_CAM))


def test_client_rules_recommended_gives_the_rules_order_and_what_they_saw(client, tiny_predictor):
    from edgegrasp.grasp.selection import RECOMMENDED_RULES
    from edgegrasp.predict.robot_rules import RobotRules, rank_for_robot

    f = small_frame()
    p = tiny_predictor.with_config(lift_above_plane=RECOMMENDED_RULES["table_margin"])
    frame = p.make_frame(f.rgb, f.depth_mm, f.intrinsics)
    expected = rank_for_robot(p.predict_frame(frame), frame.point_cloud(), RobotRules.recommended(),
                              p.config.gripper, p.config.sampling_seed)
    _same(client.predict(f.rgb, f.depth_mm, f.intrinsics, rules="recommended"), expected.grasps)
    assert client.last_robot_rules["clear"] == expected.clear.tolist()
    client.predict(f.rgb, f.depth_mm, f.intrinsics)
    assert client.last_robot_rules is None


def test_client_sends_files_as_the_cli_takes_them(client, tiny_predictor, tmp_path):
    f = small_frame()
    write_rgb(tmp_path / "color.png", f.rgb)
    write_depth(tmp_path / "depth.png", f.depth_mm)
    write_meta(tmp_path / "meta.mat", {}, f.intrinsics.matrix)
    Image.fromarray(np.pad(np.ones((60, 100), np.uint8) * 255, ((30, 30), (30, 30)))).save(tmp_path / "m.png")
    f.intrinsics.to_json(tmp_path / "K.json")
    args = (tmp_path / "color.png", tmp_path / "depth.png")
    for intrinsics in (tmp_path / "meta.mat", tmp_path / "K.json", f.intrinsics.matrix):
        _same(client.predict(*args, intrinsics, mask=tmp_path / "m.png"),
              tiny_predictor.predict(*args, intrinsics, mask=tmp_path / "m.png"))


def test_npz_body_gives_the_same_grasps(server, tiny_predictor, tmp_path):
    """``body="npz"``: one binary body to ``POST /v1/grasps/npz``; arrays, image files (decoded here), a
    meta.mat (carried as bytes), a cloud, settings and the base frame all as the multipart path gives."""
    binary = GraspClient(server[0], body="npz")
    f = small_frame()
    expected = tiny_predictor.predict(f.rgb, f.depth_mm, f.intrinsics)
    _same(binary.predict(f.rgb, f.depth_mm, f.intrinsics), expected)
    write_rgb(tmp_path / "color.png", f.rgb)
    write_depth(tmp_path / "depth.png", f.depth_mm)
    write_meta(tmp_path / "meta.mat", {}, f.intrinsics.matrix, factor_depth=1000.0)
    args = (tmp_path / "color.png", tmp_path / "depth.png", tmp_path / "meta.mat")
    _same(binary.predict(*args), tiny_predictor.predict(*args))
    mask = np.zeros(f.depth_mm.shape, bool)
    mask[20:100, 30:140] = True
    expected = tiny_predictor.with_config(top_k=4, gripper="franka_hand").predict(
        f.rgb, f.depth_mm, f.intrinsics, mask=mask)
    _same(binary.predict(f.rgb, f.depth_mm, f.intrinsics, mask=mask, top_k=4, gripper="franka_hand"),
          expected)
    _same(binary.predict(f.rgb, f.depth_mm, f.intrinsics, mask=mask, top_k=4, gripper="franka_hand",
                         camera_to_base=T_BASE_CAM), expected.transformed(T_BASE_CAM))
    assert binary.last_frame == "base"
    target = np.zeros(f.depth_mm.shape, bool)
    target[40:80, 60:110] = True  # the box
    Image.fromarray(target.astype(np.uint8) * 255).save(tmp_path / "target.png")
    expected = tiny_predictor.predict(f.rgb, f.depth_mm, f.intrinsics, target=target)
    for c in (binary, GraspClient(server[0])):  # a target as an array or an image file, on either body
        _same(c.predict(f.rgb, f.depth_mm, f.intrinsics, target=target), expected)
        _same(c.predict(f.rgb, f.depth_mm, f.intrinsics, target=tmp_path / "target.png"), expected)
    from edgegrasp.geometry.camera import depth_to_metres, depth_to_points

    cloud = depth_to_points(depth_to_metres(f.depth_mm), f.intrinsics)
    _same(binary.predict_cloud(cloud, f.rgb, intrinsics=f.intrinsics),
          tiny_predictor.predict(f.rgb, f.depth_mm, f.intrinsics))
    with pytest.raises(InputError, match="NaN depth"):
        depth = f.depth_mm.astype(np.float32) / 1000
        depth[5, 5] = np.nan
        binary.predict(f.rgb, depth, f.intrinsics, depth_scale=1)
    for c in (binary, GraspClient(server[0])):  # overlay=True: the drawing, on either body
        c.predict(f.rgb, f.depth_mm, f.intrinsics, top_k=3, overlay=True)
        assert Image.open(io.BytesIO(c.last_overlay_png)).size == (f.rgb.shape[1], f.rgb.shape[0])
        c.predict(f.rgb, f.depth_mm, f.intrinsics, top_k=3)
        assert c.last_overlay_png is None
    with pytest.raises(InputError, match="body must be one of"):
        GraspClient(server[0], body="protobuf")


def test_client_gripper_by_name_spec_or_local_file(client, tiny_predictor, tmp_path):
    f = small_frame()
    args = (f.rgb, f.depth_mm, f.intrinsics)
    _same(client.predict(*args, gripper="robotiq_2f_85"),
          tiny_predictor.with_config(gripper="robotiq_2f_85").predict(*args))
    narrow = GripperSpec(**{**load_gripper("robotiq_2f_85").to_dict(), "max_width": 0.03})
    assert (tiny_predictor.with_config(top_k=None).predict(*args).widths > 0.03).any()
    expected = tiny_predictor.with_config(gripper=narrow).predict(*args)
    assert expected.widths.max() <= 0.03 + 1e-9
    _same(client.predict(*args, gripper=narrow), expected)
    path = tmp_path / "narrow.yaml"  # read here, on the client's machine; its numbers are sent
    path.write_text("".join(f"{k}: {v}\n" for k, v in narrow.to_dict().items()))
    _same(client.predict(*args, gripper=path), expected)
    with pytest.raises(InputError, match="neither a shipped gripper"):
        client.predict(*args, gripper=tmp_path / "missing.yaml")


def test_client_on_the_real_frame(client, tiny_predictor, realsense_example):
    files = [realsense_example / n for n in ("color.png", "depth.png", "meta.mat", "workspace_mask.png")]
    expected = tiny_predictor.predict(*files[:3], mask=files[3])
    _same(client.predict(*files[:3], mask=files[3]), expected)


def test_client_raises_the_servers_named_errors(client):
    f = small_frame()
    depth = f.depth_mm.astype(np.float32) / 1000
    depth[5, 5] = np.nan
    with pytest.raises(InputError, match="NaN depth"):
        client.predict(f.rgb, depth, f.intrinsics, depth_scale=1)
    with pytest.raises(InputError, match="align the depth"):
        client.predict(f.rgb, f.depth_mm[:, :50], f.intrinsics)
    with pytest.raises(EmptyWorkspaceError):
        client.predict(f.rgb, f.depth_mm, f.intrinsics, mask=np.zeros(f.depth_mm.shape, bool))
    with pytest.raises(InputError, match="unknown setting"):
        client.predict(f.rgb, f.depth_mm, f.intrinsics, top_n=3)
    assert client.health()["status"] == "ok"
    with pytest.raises(ServerUnreachableError):
        GraspClient("http://127.0.0.1:9", timeout_s=5).health()


def test_token_and_full_queue_through_the_client(tiny_predictor, monkeypatch):
    f = small_frame()
    release, entered = threading.Event(), threading.Event()
    real = serve_app.answer

    def slow(*args, **kwargs):
        entered.set()
        release.wait(60)
        return real(*args, **kwargs)

    app = create_app(tiny_predictor, token=TOKEN, limits=ServeLimits(max_pending=1, retry_after_s=1))
    with live_server(app) as (url, _port):
        with pytest.raises(ServerError, match="Unauthorized") as info:
            GraspClient(url).model()
        assert info.value.status == 401
        with pytest.raises(ServerError, match="Unauthorized"):
            GraspClient(url, token="wrong").predict(f.rgb, f.depth_mm, f.intrinsics)
        good = GraspClient(url, token=TOKEN, busy_retries=0)
        assert good.model()["name"] == "edgegrasp_tiny"
        monkeypatch.setattr(serve_app, "answer", slow)
        results = []
        worker = threading.Thread(target=lambda: results.append(good.predict(f.rgb, f.depth_mm,
                                                                             f.intrinsics)))
        worker.start()
        assert entered.wait(60)
        with pytest.raises(ServerBusyError) as busy:
            good.predict(f.rgb, f.depth_mm, f.intrinsics)
        assert busy.value.status == 503 and busy.value.retry_after_s == 1
        release.set()
        worker.join(60)
        assert len(results) == 1 and len(results[0]) > 0
        monkeypatch.undo()
        assert len(good.predict(f.rgb, f.depth_mm, f.intrinsics, top_k=2)) == 2


def _raw(port: int, data: bytes, read: bool = True) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
        s.sendall(data)
        if not read:
            return b""
        chunks = []
        while chunk := s.recv(65536):
            chunks.append(chunk)
        return b"".join(chunks)


def test_half_sent_and_stalled_uploads_cost_nothing(server, client):
    _url, port = server
    head = (b"POST /v1/grasps HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary=b\r\n"
            b"Content-Length: 100000\r\n\r\n")
    _raw(port, head + b"--b\r\nContent-Disposition: form-data; name=\"color\"", read=False)  # then hangs up
    assert client.health()["pending"] == 0
    answer = _raw(port, head + b"--b\r\n")  # then stalls: the server gives up after body_timeout_s
    assert answer.startswith(b"HTTP/1.1 408") and b"BodyTimeout" in answer
    answer = _raw(port, b"POST /v1/grasps HTTP/1.1\r\nHost: x\r\nContent-Length: 999999999999\r\n\r\n")
    assert answer.startswith(b"HTTP/1.1 413") and b"BodyTooLarge" in answer
    f = small_frame()
    assert len(client.predict(f.rgb, f.depth_mm, f.intrinsics, top_k=1)) == 1


def test_client_cloud_gives_the_grasps_of_its_depth(client, tiny_predictor):
    from edgegrasp.geometry.camera import depth_to_metres, depth_to_points

    f = small_frame()
    cloud = depth_to_points(depth_to_metres(f.depth_mm), f.intrinsics)
    expected = tiny_predictor.predict(f.rgb, f.depth_mm, f.intrinsics)
    _same(client.predict_cloud(cloud, f.rgb), expected, atol=1e-5)  # intrinsics recovered by the server
    _same(client.predict_cloud(cloud, f.rgb, intrinsics=f.intrinsics), expected)
    top4 = tiny_predictor.with_config(top_k=4).predict(f.rgb, f.depth_mm, f.intrinsics)
    _same(client.predict_cloud(cloud, f.rgb, top_k=4, camera_to_base=T_BASE_CAM),
          top4.transformed(T_BASE_CAM), atol=1e-5)
    with pytest.raises(InputError, match="another frame"):
        client.predict_cloud(cloud[..., ::-1], f.rgb)
