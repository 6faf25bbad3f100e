"""``edgegrasp predict --watch``: frame folders answered once each, partial ones ignored, Ctrl-C stops."""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from edgegrasp.cli.main import main
from edgegrasp.predict.outputs import PredictionFiles
from edgegrasp.predict.watch import (
    DONE_FILE,
    ERROR_FILE,
    READY_MARKER,
    FrameResult,
    WatchDefaults,
    ready_frames,
    watch_folder,
)

ANSWER_TIMEOUT_S = 120.0
"""Longest wait for one frame's outputs (a busy 2-core machine; a frame takes ~1 s)."""
STARTUP_TIMEOUT_S = 300.0
"""Longest wait for the watcher process to load torch and the model and answer its first frame."""
POLL_S = 0.02
"""The watchers' poll interval in these tests, s."""


def _write_frame(folder: Path, frame, ready: bool = True) -> Path:
    """color.png + depth.png (uint16 mm) + K.json, and the READY marker last."""
    folder.mkdir(parents=True)
    Image.fromarray(frame.rgb).save(folder / "color.png")
    Image.fromarray(frame.depth_mm).save(folder / "depth.png")
    frame.intrinsics.to_json(folder / "K.json")
    if ready:
        (folder / READY_MARKER).touch()
    return folder


def _drop_frame(watch_dir: Path, name: str, frame) -> Path:
    """Fill a hidden folder and rename it into place (the atomic way a camera loop should do it)."""
    hidden = _write_frame(watch_dir / f".{name}", frame)
    return hidden.rename(watch_dir / name)


def test_watcher_answers_each_complete_frame_once_and_stops(predictor, small_frame, tmp_path):
    watch_dir, out = tmp_path / "frames", tmp_path / "out"
    watch_dir.mkdir()
    answers: queue.Queue[FrameResult] = queue.Queue()
    stop = threading.Event()
    results: list[FrameResult] = []
    thread = threading.Thread(
        target=lambda: results.extend(
            watch_folder(predictor, watch_dir, out, stop=stop, poll_s=POLL_S, on_result=answers.put)
        ),
        daemon=True,
    )
    thread.start()
    try:
        _write_frame(watch_dir / "partial", small_frame, ready=False)  # still being written: no marker
        _drop_frame(watch_dir, "frame_0001", small_frame)
        first = answers.get(timeout=ANSWER_TIMEOUT_S)
        assert first.frame == "frame_0001" and first.error is None
        assert first.latency_s >= first.predict_s > 0
        files = PredictionFiles.in_folder(out / "frame_0001")
        assert all(p.is_file() for p in files.all())
        assert np.load(files.grasps_npy).shape == (first.num_grasps, 17)
        _drop_frame(watch_dir, "frame_0002", small_frame)
        second = answers.get(timeout=ANSWER_TIMEOUT_S)
        assert second.frame == "frame_0002"
        time.sleep(10 * POLL_S)  # a few more polls: nothing is answered twice, the partial frame never
        assert answers.empty()
        assert not (out / "partial").exists()
    finally:
        stop.set()
        thread.join(timeout=ANSWER_TIMEOUT_S)
    assert not thread.is_alive()
    assert [r.frame for r in results] == ["frame_0001", "frame_0002"]


def test_bad_frame_gets_an_error_file_and_done_frames_are_skipped(predictor, small_frame, tmp_path):
    watch_dir, out = tmp_path / "frames", tmp_path / "out"
    bad = _write_frame(watch_dir / "a_bad", small_frame)
    (bad / "depth.png").unlink()
    _write_frame(watch_dir / "b_good", small_frame)
    results = watch_folder(predictor, watch_dir, out, max_frames=2, poll_s=POLL_S)
    assert [r.frame for r in results] == ["a_bad", "b_good"]
    assert results[0].error is not None and "depth image" in results[0].error
    assert "depth image" in (out / "a_bad" / ERROR_FILE).read_text()
    assert results[1].error is None and (out / "b_good" / DONE_FILE).is_file()
    # a restarted watcher skips b_good (its outputs exist) and tries a_bad again
    again = watch_folder(predictor, watch_dir, out, max_frames=1, poll_s=POLL_S)
    assert [r.frame for r in again] == ["a_bad"]


def test_a_fixed_frame_that_succeeds_removes_its_old_error_file(predictor, small_frame, tmp_path):
    watch_dir, out = tmp_path / "frames", tmp_path / "out"
    bad = _write_frame(watch_dir / "f", small_frame)
    (bad / "depth.png").rename(tmp_path / "depth.png")
    assert watch_folder(predictor, watch_dir, out, max_frames=1, poll_s=POLL_S)[0].error is not None
    assert (out / "f" / ERROR_FILE).is_file()
    (tmp_path / "depth.png").rename(bad / "depth.png")  # fixed and dropped again
    (fixed,) = watch_folder(predictor, watch_dir, out, max_frames=1, poll_s=POLL_S)
    assert fixed.error is None and (out / "f" / DONE_FILE).is_file()
    assert not (out / "f" / ERROR_FILE).exists()  # was left beside the new grasps.npy


def test_a_frame_whose_output_name_is_a_file_gets_an_error_and_the_watcher_goes_on(
    predictor, small_frame, tmp_path, capsys
):
    from edgegrasp.predict.watch import format_result

    watch_dir, out = tmp_path / "frames", tmp_path / "out"
    _write_frame(watch_dir / "a_blocked", small_frame)
    _write_frame(watch_dir / "b_good", small_frame)
    out.mkdir()
    (out / "a_blocked").write_text("a file where the frame's outputs go")
    results = watch_folder(predictor, watch_dir, out, max_frames=2, poll_s=POLL_S)  # FileExistsError before
    assert [r.frame for r in results] == ["a_blocked", "b_good"]
    blocked, good = results
    assert "is a file" in blocked.error and str(out / "a_blocked") in blocked.error
    assert blocked.error_file is None and "no error.txt written" in format_result(blocked)
    assert (out / "a_blocked").read_text() == "a file where the frame's outputs go"
    assert good.error is None and (out / "b_good" / DONE_FILE).is_file()


def test_frames_may_take_the_watchers_default_intrinsics(predictor, small_frame, tmp_path):
    watch_dir, out = tmp_path / "frames", tmp_path / "out"
    folder = _write_frame(watch_dir / "f", small_frame)
    (folder / "K.json").rename(tmp_path / "K.json")
    assert ready_frames(watch_dir) == [folder]
    with_default = watch_folder(
        predictor, watch_dir, out, WatchDefaults(intrinsics=tmp_path / "K.json"), max_frames=1, poll_s=POLL_S
    )
    assert with_default[0].error is None


def test_a_frame_s_target_mask_limits_its_grasps_to_the_target(predictor, small_frame, tmp_path):
    """``target_mask.png`` in a frame folder: the frame's grasps are the predictor's with that target."""
    from product_helpers import BOX_COLS, BOX_ROWS

    from edgegrasp.predict.watch import TARGET_NAME

    watch_dir, out = tmp_path / "frames", tmp_path / "out"
    folder = _write_frame(watch_dir / "f", small_frame)
    target = np.zeros(small_frame.depth_mm.shape, np.uint8)
    target[BOX_ROWS, BOX_COLS] = 255
    Image.fromarray(target).save(folder / TARGET_NAME)
    (result,) = watch_folder(predictor, watch_dir, out, max_frames=1, poll_s=POLL_S)
    assert result.error is None
    expected = predictor.predict(small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics, target=target)
    written = np.load(PredictionFiles.in_folder(out / "f").grasps_npy)
    np.testing.assert_allclose(written, expected.to_array(np.float64), rtol=0, atol=1e-5)


def test_watched_frames_take_the_robot_rules(predictor, small_frame, tmp_path):
    """``rules``: each frame's grasps in ``rank_for_robot``'s order, what the rules saw in grasps.json."""
    import json

    from edgegrasp.predict.robot_rules import RobotRules, rank_for_robot

    watch_dir, out = tmp_path / "frames", tmp_path / "out"
    _write_frame(watch_dir / "f", small_frame)
    rules = RobotRules(max_approach_deg=20.0, collision_clearance=0.005)
    (result,) = watch_folder(predictor, watch_dir, out, max_frames=1, poll_s=POLL_S, rules=rules)
    assert result.error is None
    frame = predictor.make_frame(small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics)
    expected = rank_for_robot(predictor.predict_frame(frame), frame.point_cloud(), rules,
                              predictor.config.gripper, predictor.config.sampling_seed)
    written = np.load(PredictionFiles.in_folder(out / "f").grasps_npy)
    np.testing.assert_allclose(written, expected.grasps.to_array(np.float64), rtol=0, atol=1e-5)
    record = json.loads(PredictionFiles.in_folder(out / "f").grasps_json.read_text())["robot_rules"]
    assert record["clear"] == expected.clear.tolist() and record["settings"]["max_approach_deg"] == 20.0


@pytest.mark.parametrize(
    ("extra", "message"),
    [(["--rgb", "c.png"], "cannot be combined with --watch"), ([], "not a folder")],
)
def test_watch_argument_errors(tmp_path, capsys, extra, message):
    code = main(["predict", "--watch", str(tmp_path / "missing"), *extra, "--out", str(tmp_path / "o")])
    assert code == 2 and message in capsys.readouterr().err


def test_predict_without_watch_needs_its_images(tmp_path, capsys):
    assert main(["predict", "--out", str(tmp_path / "o")]) == 2
    assert "--rgb, --depth, --intrinsics required" in capsys.readouterr().err


def test_watch_cli_answers_a_frame_and_stops_on_ctrl_c(model_under_test, small_frame, tmp_path):
    watch_dir, out = tmp_path / "frames", tmp_path / "out"
    watch_dir.mkdir()
    cmd = [
        sys.executable,
        "-m",
        "edgegrasp.cli.main",
        "predict",
        "--watch",
        str(watch_dir),
        "--out",
        str(out),
        "--poll",
        str(POLL_S),
        "--threads",
        "1",
        *model_under_test.cli_args(),
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    # SIGINT's default handler: a background job of a non-interactive shell inherits it ignored
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout], daemon=True).start()
    try:
        _drop_frame(watch_dir, "frame_0001", small_frame)
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        seen = []
        while not any("frame_0001:" in line for line in seen):
            seen.append(lines.get(timeout=max(deadline - time.monotonic(), 0.1)))
        assert "grasps, latency" in seen[-1], seen
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=ANSWER_TIMEOUT_S) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    time.sleep(0.2)  # the reader thread drains the last lines
    rest = []
    while not lines.empty():
        rest.append(lines.get())
    assert any("stopped (Ctrl-C) after 1 frame(s)" in line for line in rest), seen + rest
    assert (out / "frame_0001" / DONE_FILE).is_file()
