"""Every bad input of GraspPredictor / ``edgegrasp predict`` gives a named error or an empty GraspSet."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
import torch
from PIL import Image
from product_helpers import SMALL_H, SMALL_W, close_seed_gates, fallback_model

from edgegrasp.cli.main import main
from edgegrasp.errors import DatasetError, InputError
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.predictor import (
    CheckpointNotShippedError,
    EmptyWorkspaceError,
    GraspPredictor,
    WorkspaceBox,
    default_checkpoint_path,
    resolve_checkpoint,
    resolve_device,
)


def test_missing_and_unreadable_files(predictor, small_frame, tmp_path):
    missing = tmp_path / "nope.png"
    with pytest.raises(DatasetError, match="nope.png"):
        predictor.predict(missing, small_frame.depth_mm, small_frame.intrinsics)
    garbage = tmp_path / "garbage.png"
    garbage.write_text("not an image")
    with pytest.raises(DatasetError, match="garbage.png"):
        predictor.predict(small_frame.rgb, garbage, small_frame.intrinsics)
    with pytest.raises(DatasetError, match="K.json"):
        predictor.predict(small_frame.rgb, small_frame.depth_mm, tmp_path / "K.json")
    corrupt = tmp_path / "meta.mat"
    corrupt.write_bytes(b"MATLAB 5.0 MAT-file, then garbage" * 8)
    with pytest.raises(DatasetError, match="meta.mat"):
        predictor.predict(small_frame.rgb, small_frame.depth_mm, corrupt)


def test_rgb_and_depth_of_different_sizes(predictor, small_frame):
    with pytest.raises(InputError, match=f"{SMALL_W}x{SMALL_H}.*{SMALL_W // 2}x{SMALL_H // 2}"):
        predictor.predict(small_frame.rgb, small_frame.depth_mm[::2, ::2], small_frame.intrinsics)


def test_depth_units_swapped(predictor, small_frame):
    metres = small_frame.depth_mm.astype(np.float32) / 1000.0
    with pytest.raises(InputError, match="depth_scale=1"):  # metres read as millimetres
        predictor.predict(small_frame.rgb, metres, small_frame.intrinsics, depth_scale=1000)
    with pytest.raises(InputError, match="millimetres given as metres"):
        predictor.predict(small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics, depth_scale=1)


@pytest.mark.parametrize("bad, message", [(np.nan, "NaN"), (-0.5, "negative")])
def test_nan_or_negative_depth(predictor, small_frame, bad, message):
    depth = small_frame.depth_mm.astype(np.float32) / 1000.0
    depth[3, 4] = bad
    with pytest.raises(InputError, match=message):
        predictor.predict(small_frame.rgb, depth, small_frame.intrinsics, depth_scale=1)


def test_intrinsics_that_do_not_match_the_image(predictor, small_frame, tmp_path):
    k = small_frame.intrinsics
    other_size = tmp_path / "K.json"
    fields = {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": 640, "height": 480}
    other_size.write_text(json.dumps(fields))
    with pytest.raises(InputError, match="640x480"):
        predictor.predict(small_frame.rgb, small_frame.depth_mm, other_size)
    realsense_k = np.array([[631.5, 0, 638.4], [0, 631.2, 366.5], [0, 0, 1]])  # a 1280x720 camera
    with pytest.raises(InputError, match="principal point"):
        predictor.predict(small_frame.rgb, small_frame.depth_mm, realsense_k)


def test_empty_workspaces(predictor, small_frame):
    args = (small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics)
    with pytest.raises(EmptyWorkspaceError, match="empty"):
        predictor.predict(*args, mask=np.zeros((SMALL_H, SMALL_W), bool))
    no_depth = small_frame.depth_mm.copy()
    no_depth[:10] = 0
    only_top_rows = np.zeros((SMALL_H, SMALL_W), bool)
    only_top_rows[:10] = True
    with pytest.raises(EmptyWorkspaceError, match="no pixel with a depth reading"):
        predictor.predict(small_frame.rgb, no_depth, small_frame.intrinsics, mask=only_top_rows)
    with pytest.raises(EmptyWorkspaceError):
        predictor.predict(*args, workspace=WorkspaceBox((1.0, 1.0, 1.0), (2.0, 2.0, 2.0)))
    with pytest.raises(EmptyWorkspaceError, match="all zero"):
        predictor.predict(small_frame.rgb, np.zeros_like(small_frame.depth_mm), small_frame.intrinsics)
    with pytest.raises(EmptyWorkspaceError, match="below box_max"):
        WorkspaceBox((0.0, 0.0, 0.5), (0.1, 0.1, 0.5))
    with pytest.raises(InputError, match="shape"):
        predictor.predict(*args, mask=np.ones((SMALL_H, SMALL_W + 1), bool))


def test_workspace_box_keeps_only_its_points(small_frame):
    box = WorkspaceBox((-1.0, -1.0, 0.50), (1.0, 1.0, 0.57))  # the box top (0.54 m), not the table (0.60 m)
    mask = box.mask(small_frame.depth_mm / 1000.0, small_frame.intrinsics)
    expected = small_frame.depth_mm == 540
    np.testing.assert_array_equal(mask, expected)


def test_no_graspable_point_gives_an_empty_set_and_a_message(small_frame, caplog):
    torch.manual_seed(0)
    predictor = GraspPredictor(close_seed_gates(fallback_model()))
    with caplog.at_level(logging.WARNING, logger="edgegrasp.predictor"):
        grasps = predictor.predict(small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics)
    assert len(grasps) == 0
    assert "no graspable point" in caplog.text


def test_checkpoint_errors(tmp_path):
    if not default_checkpoint_path().is_file():
        with pytest.raises(CheckpointNotShippedError, match="not shipped"):
            resolve_checkpoint(None)
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        GraspPredictor.from_checkpoint(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00garbage" * 10)
    with pytest.raises(InputError, match="bad.pt.*cannot be loaded"):
        GraspPredictor.from_checkpoint(bad)


def test_devices():
    assert resolve_device("cpu").type == "cpu"
    assert resolve_device("auto").type in ("cpu", "cuda")
    with pytest.raises(InputError, match="unknown device"):
        resolve_device("tpu-9")
    if not torch.cuda.is_available():
        with pytest.raises(InputError, match="no usable CUDA"):
            resolve_device("cuda")


def test_cli_reports_bad_input_without_a_traceback(model_under_test, small_frame, tmp_path, capsys):
    rgb, depth = tmp_path / "c.png", tmp_path / "d.png"
    Image.fromarray(small_frame.rgb).save(rgb)
    Image.fromarray(small_frame.depth_mm[::2, ::2]).save(depth)
    k = tmp_path / "K.json"
    small_frame.intrinsics.to_json(k)
    code = main(["predict", "--rgb", str(rgb), "--depth", str(depth), "--intrinsics", str(k),
                 *model_under_test.cli_args(), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    assert "edgegrasp predict: error:" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_intrinsics_objects_are_checked_too(predictor, small_frame):
    shifted = CameraIntrinsics(150.0, 150.0, 150.0, 59.5, SMALL_W, SMALL_H)  # cx at the right border
    with pytest.raises(InputError, match="principal point"):
        predictor.predict(small_frame.rgb, small_frame.depth_mm, shifted)
