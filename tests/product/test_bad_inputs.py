"""Every bad input of GraspPredictor / ``edgegrasp predict`` gives a named error or an empty GraspSet."""

from __future__ import annotations

import io
import json
import logging
import os
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image
from product_helpers import SMALL_H, SMALL_W, TABLE_MM

from edgegrasp.cli.main import main
from edgegrasp.errors import DatasetError, InputError
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.predict.checkpoint import (
    CheckpointNotShippedError,
    default_checkpoint_path,
    resolve_checkpoint,
    resolve_device,
)
from edgegrasp.predict.config import EmptyWorkspaceError, WorkspaceBox
from edgegrasp.predict.predictor import GraspPredictor
from helpers.models import close_seed_gates, fallback_model
from helpers.outputs import read_only_folder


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
    # both images missing: the colour image is named, as when they were read one after the other
    # (the colour image is decoded in a second thread beside the depth image)
    for p in (predictor, predictor.with_config(parallel_numpy=False)):
        with pytest.raises(DatasetError, match="nope.png"):
            p.predict(missing, tmp_path / "no_depth.png", small_frame.intrinsics)
        with pytest.raises(DatasetError, match="no_depth.png"):
            p.predict(small_frame.rgb, tmp_path / "no_depth.png", small_frame.intrinsics)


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
    with caplog.at_level(logging.WARNING, logger="edgegrasp.predict.predictor"):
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


# ---------------------------------------------------------------------------------------------- issue 11
def _write_meta(path, k, factor_depth):
    from edgegrasp.data.meta import write_meta

    return write_meta(path, {}, k.matrix, factor_depth=factor_depth)


def test_factor_depth_of_a_meta_mat_is_used(predictor, small_frame, tmp_path):
    meta = _write_meta(tmp_path / "meta.mat", small_frame.intrinsics, 4000.0)
    raw = (small_frame.depth_mm.astype(np.uint32) * 4).astype(np.uint16)  # 4000 units per metre
    frame = predictor.make_frame(small_frame.rgb, raw, meta)
    assert float(np.median(frame.depth)) == pytest.approx(TABLE_MM / 1000.0)
    assert predictor.make_frame(small_frame.rgb, raw, meta, depth_scale=4000).depth.max() == frame.depth.max()
    with pytest.raises(InputError, match="depth_scale 1000 differs from factor_depth 4000 in .*meta.mat"):
        predictor.make_frame(small_frame.rgb, raw, meta, depth_scale=1000)
    from edgegrasp.data.graspnet import read_frame

    rgb_path, depth_path = tmp_path / "c.png", tmp_path / "d.png"
    Image.fromarray(small_frame.rgb).save(rgb_path)
    Image.fromarray(raw).save(depth_path)
    assert float(np.median(read_frame(rgb_path, depth_path, meta).depth)) == pytest.approx(TABLE_MM / 1000.0)


def test_predict_cli_takes_the_depth_scale_from_meta_mat(model_under_test, small_frame, tmp_path, capsys):
    meta = _write_meta(tmp_path / "meta.mat", small_frame.intrinsics, 4000.0)
    rgb, depth = tmp_path / "c.png", tmp_path / "d.png"
    Image.fromarray(small_frame.rgb).save(rgb)
    Image.fromarray((small_frame.depth_mm.astype(np.uint32) * 4).astype(np.uint16)).save(depth)
    argv = ["predict", "--rgb", str(rgb), "--depth", str(depth), "--intrinsics", str(meta),
            *model_under_test.cli_args(), "--out", str(tmp_path / "out")]
    assert main(argv) == 0
    record = json.loads((tmp_path / "out" / "grasps.json").read_text())
    assert record["depth_scale"] == 4000.0
    z = [g["translation"][2] for g in record["grasps"]]
    assert not z or float(np.median(z)) < 1.0  # grasps at the table's 0.6 m, not at 2.4 m
    capsys.readouterr()
    assert main([*argv, "--depth-scale", "1000"]) == 2
    err = capsys.readouterr().err
    assert "differs from factor_depth 4000" in err and "Traceback" not in err


def test_png_with_a_corrupt_chunk_is_a_named_error(predictor, small_frame, tmp_path, capsys):
    noise = np.random.default_rng(0).integers(0, 255, (200, 200, 3), dtype=np.uint8)  # > 64 kB: two IDATs
    buffer = io.BytesIO()
    Image.fromarray(noise).save(buffer, format="PNG")
    data = bytearray(buffer.getvalue())
    second = data.find(b"IDAT", data.find(b"IDAT") + 4)
    assert second > 0
    data[second:second + 4] = b"\x00\x01\x02\x03"  # Pillow: SyntaxError("broken PNG file (chunk ...)")
    bad = tmp_path / "broken.png"
    bad.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="broken.png"):
        predictor.predict(bad, small_frame.depth_mm, small_frame.intrinsics)
    with pytest.raises(DatasetError, match="broken.png"):
        predictor.predict(small_frame.rgb, bad, small_frame.intrinsics)
    from edgegrasp.data.images import image_size

    bad_header = tmp_path / "header.png"
    bad_header.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)
    with pytest.raises(DatasetError, match="header.png"):
        image_size(bad_header)


@pytest.mark.parametrize("fx", [1e-6, 1.88, 6.3])
def test_absurd_focal_length_is_an_error(predictor, small_frame, fx):
    k = CameraIntrinsics(fx, fx, small_frame.intrinsics.cx, small_frame.intrinsics.cy, SMALL_W, SMALL_H)
    with pytest.raises(InputError, match="field of view"):
        predictor.predict(small_frame.rgb, small_frame.depth_mm, k)


def test_implausible_focal_length_is_a_warning(predictor, small_frame, caplog):
    k = CameraIntrinsics(25.0, 25.0, small_frame.intrinsics.cx, small_frame.intrinsics.cy, SMALL_W, SMALL_H)
    assert 120 < k.field_of_view_deg()[0] < 160
    with caplog.at_level(logging.WARNING):
        predictor.make_frame(small_frame.rgb, small_frame.depth_mm, k)
    assert caplog.text.count("field of view") == 1


@pytest.mark.parametrize("scale", ["1000", b"1000", True, [1000], 1000j])
def test_a_depth_scale_that_is_not_a_number_is_a_named_error(predictor, small_frame, scale):
    with pytest.raises(InputError, match=r"depth_scale must be a positive number .*got"):
        predictor.predict(small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics, depth_scale=scale)


def test_a_depth_scale_that_puts_the_scene_out_of_range_is_a_warning(predictor, small_frame, caplog):
    # millimetres read as centimetres: the 60 cm table at 6 m, still "possible" (< 20 m): a warning
    # that names the unit to use, as a focal length x10 warns
    with caplog.at_level(logging.WARNING):
        predictor.make_frame(small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics, depth_scale=100)
    assert caplog.text.count("outside the 0.2–3 m of a tabletop depth camera") == 1
    assert "use depth_scale=1000" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        predictor.make_frame(small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics, depth_scale=1000)
    assert "tabletop depth camera" not in caplog.text


def _out_path(tmp_path, where, monkeypatch):
    blocker = tmp_path / "blocker"
    blocker.write_text("a file")
    if where == "file":
        return blocker
    if where == "under a file":
        return blocker / "out"
    return read_only_folder(tmp_path / "locked", monkeypatch) / "out"


@pytest.mark.parametrize("command", ["predict", "demo"])
@pytest.mark.parametrize("where", ["file", "under a file", "read-only"])
def test_bad_out_folder_is_a_named_error_before_the_model_loads(model_under_test, small_frame, tmp_path,
                                                                capsys, monkeypatch, command, where):
    out = _out_path(tmp_path, where, monkeypatch)

    def must_not_load(args):
        raise AssertionError("the model was loaded before --out was checked")

    monkeypatch.setattr(f"edgegrasp.cli.{command}.predictor_from_args", must_not_load)
    rgb, depth, k = tmp_path / "c.png", tmp_path / "d.png", tmp_path / "K.json"
    Image.fromarray(small_frame.rgb).save(rgb)
    Image.fromarray(small_frame.depth_mm).save(depth)
    small_frame.intrinsics.to_json(k)
    inputs = ["--rgb", str(rgb), "--depth", str(depth), "--intrinsics", str(k)]
    try:
        code = main([command, *(inputs if command == "predict" else []), *model_under_test.cli_args(),
                     "--out", str(out)])
    finally:
        if (tmp_path / "locked").exists():
            (tmp_path / "locked").chmod(0o755)
    err = capsys.readouterr().err
    assert code == 2 and f"edgegrasp {command}: error: --out" in err and "Traceback" not in err


def test_outputs_are_replaced_as_a_set_or_not_at_all(predictor, small_frame, tmp_path, monkeypatch):
    from edgegrasp.errors import OutputError
    from edgegrasp.predict import outputs as prediction_outputs

    frame = predictor.make_frame(small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics)
    grasps = predictor.predict_frame(frame)
    out = tmp_path / "out"
    files = prediction_outputs.write_prediction(out, frame, grasps, {"run": 1})
    before = {p.name: p.read_bytes() for p in files.all()}

    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(prediction_outputs, "export_scene", disk_full)  # the last of the four files
    with pytest.raises(OutputError, match="no space left on device"):
        prediction_outputs.write_prediction(out, frame, grasps[:1], {"run": 2})
    assert {p.name: p.read_bytes() for p in files.all()} == before  # the previous run's set, untouched
    assert sorted(p.name for p in out.iterdir()) == sorted(before)  # no staging folder left
    with pytest.raises(OutputError):
        prediction_outputs.write_prediction(tmp_path / "new", frame, grasps, {"run": 3})
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("step", range(8))
def test_a_failure_at_any_write_or_swap_leaves_the_previous_set_whole(predictor, small_frame, tmp_path,
                                                                      monkeypatch, step):
    """Issue 25: one file that could not be replaced left grasps.npy / grasps.json new and overlay.png /
    scene.glb old. Steps 0-3 fail the staged write of each file, 4-7 the swap of each into place."""
    from edgegrasp.errors import OutputError
    from edgegrasp.predict import outputs as po

    frame = predictor.make_frame(small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics)
    grasps = predictor.predict_frame(frame)
    out = tmp_path / "out"
    po.write_prediction(out, frame, grasps, {"run": 1})
    (out / "notes.txt").write_text("the user's own file")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    names = [po.GRASPS_NPY, po.GRASPS_JSON, po.OVERLAY_PNG, po.SCENE_GLB]
    real_replace = os.replace

    def failing_replace(source, target, *args, **kwargs):
        target = Path(target)
        staged = step < 4 and target.parent.name.startswith(po.STAGING_PREFIX) and target.name == names[step]
        swapped = step >= 4 and target.parent == out and target.name == names[step - 4]
        if staged or swapped:
            raise PermissionError(13, "Permission denied", str(target))
        return real_replace(source, target, *args, **kwargs)

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OutputError, match="permission denied"):
        po.write_prediction(out, frame, grasps[:1], {"run": 2})
    monkeypatch.setattr(os, "replace", real_replace)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # whole, and no staging folder left


def test_output_files_respect_the_umask(predictor, small_frame, tmp_path):
    from edgegrasp.predict.outputs import write_prediction

    frame = predictor.make_frame(small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics)
    old = os.umask(0o022)
    try:
        files = write_prediction(tmp_path / "out", frame, predictor.predict_frame(frame))
    finally:
        os.umask(old)
    assert {oct(p.stat().st_mode & 0o777) for p in files.all()} == {oct(0o644)}


def test_npz_or_empty_files_under_npy_names_are_named(predictor, small_frame, tmp_path):
    archive = tmp_path / "depth.npy"
    with archive.open("wb") as f:
        np.savez(f, depth=small_frame.depth_mm)
    with pytest.raises(DatasetError, match="depth.npy: holds an .npz archive"):
        predictor.predict(small_frame.rgb, archive, small_frame.intrinsics)
    empty = tmp_path / "empty.npy"
    empty.write_bytes(b"")
    with pytest.raises(DatasetError, match="empty.npy"):
        predictor.predict(small_frame.rgb, empty, small_frame.intrinsics)
    camk = tmp_path / "camK.npy"
    with camk.open("wb") as f:
        np.savez(f, k=small_frame.intrinsics.matrix)
    with pytest.raises(DatasetError, match="camK.npy: holds an .npz archive"):
        predictor.predict(small_frame.rgb, small_frame.depth_mm, camk)
    from edgegrasp.data.graspnet import read_frame

    rgb = tmp_path / "c.png"
    Image.fromarray(small_frame.rgb).save(rgb)
    small_frame.intrinsics.to_json(tmp_path / "K.json")
    for bad in (archive, empty):
        with pytest.raises(DatasetError, match=bad.name):
            read_frame(rgb, bad, tmp_path / "K.json")


def test_predict_and_make_frame_take_the_arguments_of_frame_inputs(predictor, small_frame):
    import inspect
    from dataclasses import fields

    from edgegrasp.predict.inputs import FrameInputs
    from edgegrasp.predict.predictor import GraspPredictor

    names = [f.name for f in fields(FrameInputs)]
    for method in (GraspPredictor.predict, GraspPredictor.make_frame):
        assert list(inspect.signature(method).parameters) == ["self", *names]
    frame = predictor.make_frame(depth=small_frame.depth_mm, rgb=small_frame.rgb,
                                 intrinsics=small_frame.intrinsics, depth_scale=1000)
    assert frame.depth.shape == small_frame.depth_mm.shape
    with pytest.raises(TypeError, match="rgb"):
        predictor.predict(depth=small_frame.depth_mm, intrinsics=small_frame.intrinsics)



@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.filterwarnings("error::numpy.exceptions.ComplexWarning")
def test_complex_or_signalling_nan_depth_npy_is_named_without_a_warning(predictor, small_frame, tmp_path):
    path = tmp_path / "depth.npy"
    np.save(path, small_frame.depth_mm.astype(np.complex64))  # issue 11 (13): accepted with a ComplexWarning
    with pytest.raises(InputError, match="depth.npy: expected a real numeric depth image"):
        predictor.make_frame(small_frame.rgb, path, small_frame.intrinsics)
    metres = small_frame.depth_mm.astype(np.float32) / 1000
    metres.view(np.uint32)[3, 4] = 0x7FA00000  # a signalling NaN, as random bytes make them
    np.save(path, metres)
    with pytest.raises(InputError, match=r"depth.npy: contains NaN depth \(1 pixels\)"):
        predictor.make_frame(small_frame.rgb, path, small_frame.intrinsics, depth_scale=1)
