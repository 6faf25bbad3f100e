"""Dump folders: malformed files give named errors, missing frames score zero, reports, the CLI."""

from __future__ import annotations

import json
import logging
import shutil

import numpy as np
import pytest

from edgegrasp.cli.eval import parse_scene_ids
from edgegrasp.cli.main import main
from edgegrasp.data.graspnet import GraspNetDataset, dump_path
from edgegrasp.errors import DatasetError, InputError
from edgegrasp.eval.runner import DumpError, EvalSettings, MissingFramesError, evaluate_dump, load_dump
from helpers.eval_primitives import SCENE, cylinder_offset_grasp, empty_grasp, good_box_grasp, to_camera
from helpers.outputs import read_only_folder


def write_dump(root, ann, array):
    path = dump_path(root, SCENE, "realsense", ann)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, array)
    return path


def good_rows(scene, ann):
    rows = np.stack([good_box_grasp(1.0), empty_grasp(0.9), cylinder_offset_grasp(0.0, 0.8)])
    return to_camera(rows, scene.table_to_camera(ann)).astype(np.float32)


def test_load_dump_named_errors(tmp_path):
    ok = np.r_[[1.0, 0.05, 0.02, 0.02], np.eye(3).ravel(), [0, 0, 0.5], [-1]][None]
    cases = {
        "wrong columns": (np.zeros((3, 16)), "(N, 17)"),
        "one-dimensional": (np.zeros(17), "(N, 17)"),
        "NaN": (np.where(np.arange(17) == 14, np.nan, ok), "NaN"),
        "not orthonormal": (np.where(np.arange(17) == 4, 2.0, ok), "orthonormal"),
        "strings": (np.array([["a"] * 17]), "numeric"),
    }
    for name, (array, words) in cases.items():
        path = tmp_path / f"{name}.npy"
        np.save(path, array)
        with pytest.raises(DumpError, match=words) as info:
            load_dump(path)
        assert str(path) in str(info.value), name
        assert isinstance(info.value, InputError)
    garbage = tmp_path / "garbage.npy"
    garbage.write_bytes(b"not a numpy file")
    with pytest.raises(DumpError, match="garbage.npy"):
        load_dump(garbage)
    with pytest.raises(FileNotFoundError):
        load_dump(tmp_path / "absent.npy")


def test_load_dump_clips_negative_width_like_graspnetapi(tmp_path):
    row = np.r_[[1.0, -0.01, 0.02, 0.02], np.eye(3).ravel(), [0, 0, 0.5], [-1]][None]
    np.save(tmp_path / "w.npy", row)
    assert load_dump(tmp_path / "w.npy").widths[0] == 0.0
    np.save(tmp_path / "empty.npy", np.zeros((0, 17), np.float32))
    assert len(load_dump(tmp_path / "empty.npy")) == 0


def test_missing_frame_counts_as_zero(primitive_scene, primitive_dataset, tmp_path, caplog):
    dump = tmp_path / "dump"
    write_dump(dump, 0, good_rows(primitive_scene, 0))  # frame 1 has no file
    with caplog.at_level(logging.WARNING):
        report = evaluate_dump(primitive_dataset, dump, split="all", scene_ids=[SCENE], progress=False)
    assert [f.status for f in report.frames] == ["ok", "missing"]
    assert "frame 1" in caplog.text
    assert not report.frames[1].precision.any()
    assert report.frames[0].ap > 0
    assert report.summary().ap == pytest.approx(report.frames[0].ap / 2)


def test_a_dump_folder_without_any_frame_is_a_named_error(primitive_dataset, tmp_path):
    """Not 0.00 AP over frames that all "count as zero": another folder, camera or split was meant."""
    (tmp_path / "dump").mkdir()
    with pytest.raises(DatasetError, match=r"no dump file for any of the 2 frame\(s\).*0000\.npy"):
        evaluate_dump(primitive_dataset, tmp_path / "dump", split="all", scene_ids=[SCENE], progress=False)


def test_malformed_dump_stops_the_run_with_its_name(primitive_scene, primitive_dataset, tmp_path):
    dump = tmp_path / "dump"
    write_dump(dump, 0, good_rows(primitive_scene, 0))
    bad = write_dump(dump, 1, np.zeros((4, 12)))
    with pytest.raises(DumpError, match=str(bad)):
        evaluate_dump(primitive_dataset, dump, split="all", scene_ids=[SCENE], progress=False)
    with pytest.raises(DatasetError, match="dump folder"):
        evaluate_dump(primitive_dataset, tmp_path / "nowhere", split="all", scene_ids=[SCENE], progress=False)
    with pytest.raises(DatasetError, match="not on disk"):
        evaluate_dump(primitive_dataset, dump, split="test", progress=False)


def test_report_json_npz_and_pose_sources(primitive_scene, primitive_dataset, tmp_path):
    dump = tmp_path / "dump"
    for ann in (0, 1):
        write_dump(dump, ann, good_rows(primitive_scene, ann))
    report = evaluate_dump(primitive_dataset, dump, split="all", scene_ids=[SCENE], progress=False)
    json_path, npz_path = report.save(tmp_path / "out" / "report.json")
    data = json.loads(json_path.read_text())
    assert data["summary"]["all"]["AP"] == pytest.approx(report.summary().ap)
    assert data["summary"]["all"]["frames"] == 2 and len(data["frames"]) == 2
    assert set(data["summary"]["all"]) >= {"AP", "AP0.8", "AP0.4", "AP_mu"}
    acc = np.load(npz_path)
    assert acc["precision"].shape == (2, 50, 6)
    np.testing.assert_array_equal(acc["ann"], [0, 1])
    # the xml annotations carry the same poses (rounded): same result on these grasps
    xml = evaluate_dump(
        primitive_dataset, dump, "all", [SCENE], EvalSettings(pose_source="xml"), progress=False
    )
    np.testing.assert_allclose(xml.precision, report.precision)


def test_workers_give_the_same_result(primitive_scene, primitive_dataset, tmp_path):
    dump = tmp_path / "dump"
    for ann in (0, 1):
        write_dump(dump, ann, good_rows(primitive_scene, ann))
    one = evaluate_dump(primitive_dataset, dump, "all", [SCENE], progress=False)
    two = evaluate_dump(primitive_dataset, dump, "all", [SCENE], workers=2, progress=False)
    np.testing.assert_array_equal(one.precision, two.precision)
    assert [(f.scene_id, f.ann_id) for f in two.frames] == [(SCENE, 0), (SCENE, 1)]


def test_cli_prints_the_table_and_writes_json(primitive_scene, primitive_dataset, tmp_path, capsys):
    dump = tmp_path / "dump"
    for ann in (0, 1):
        write_dump(dump, ann, good_rows(primitive_scene, ann))
    out = tmp_path / "r.json"
    argv = ["eval", "--dataset", str(primitive_scene.root), "--dump", str(dump), "--split", "all"]
    assert main([*argv, "--scenes", "0", "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "AP0.8" in text and "AP0.4" in text and "all" in text
    assert json.loads(out.read_text())["summary"]["all"]["frames"] == 2
    assert main([*argv, "--no-progress"]) == 2  # scenes 1..189 of 'all' are not on disk: a named error
    assert "not on disk" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------ missing frames
def copy_without_frames(primitive_scene, tmp_path, anns):
    """A copy of the primitive dataset whose frames ``anns`` lost every file (as a killed synth leaves it)."""
    root = tmp_path / "data"
    shutil.copytree(primitive_scene.root, root)
    camera_dir = GraspNetDataset(root).layout.camera_dir(SCENE)
    for ann in anns:
        for path in camera_dir.glob(f"*/{ann:04d}.*"):
            path.unlink()
    return GraspNetDataset(root)


def test_missing_ground_truth_frame_is_an_error_unless_allowed(primitive_scene, tmp_path):
    dataset = copy_without_frames(primitive_scene, tmp_path, [1])
    dump = tmp_path / "dump"
    for ann in (0, 1):
        write_dump(dump, ann, good_rows(primitive_scene, ann))
    with pytest.raises(MissingFramesError, match=r"1 of the 2 frames.*scene 0: 1 of 2 frames \(1\)"):
        evaluate_dump(dataset, dump, split="all", scene_ids=[SCENE], progress=False)
    report = evaluate_dump(dataset, dump, split="all", scene_ids=[SCENE], progress=False, allow_missing=True)
    assert [(f.scene_id, f.ann_id) for f in report.frames] == [(SCENE, 0)]
    assert report.expected_frames() == 2 and report.scored_frames() == 1
    assert report.missing_ground_truth == ((SCENE, 1),)
    data = report.to_dict()
    assert data["expected_frames"] == 2 and data["scored_frames"] == 1
    assert data["missing_ground_truth"] == [[SCENE, 1]]
    assert data["summary"]["all"]["expected_frames"] == 2 and data["summary"]["all"]["frames"] == 1


def test_scene_whose_frames_are_all_gone_is_not_scored_as_zero(primitive_scene, tmp_path):
    dataset = copy_without_frames(primitive_scene, tmp_path, [0, 1])
    dump = tmp_path / "dump"
    dump.mkdir()
    with pytest.raises(MissingFramesError, match="2 of the 2 frames"):
        evaluate_dump(dataset, dump, split="all", scene_ids=[SCENE], progress=False)
    with pytest.raises(MissingFramesError, match="no frame with ground truth"):
        evaluate_dump(dataset, dump, split="all", scene_ids=[SCENE], progress=False, allow_missing=True)
    with pytest.raises(InputError, match="no scene"):
        evaluate_dump(dataset, dump, split="all", scene_ids=[], progress=False)


def test_cli_says_expected_and_scored_frames(primitive_scene, tmp_path, capsys):
    dataset = copy_without_frames(primitive_scene, tmp_path, [1])
    dump = tmp_path / "dump"
    write_dump(dump, 0, good_rows(primitive_scene, 0))
    argv = ["eval", "--dataset", str(dataset.root), "--dump", str(dump), "--split", "all", "--scenes", "0",
            "--no-progress", "--out", str(tmp_path / "r.json")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--allow-missing" in err and "Traceback" not in err
    assert not (tmp_path / "r.json").exists()
    assert main([*argv, "--allow-missing"]) == 0
    text = capsys.readouterr().out
    assert "scored 1 of the 2 frames" in text and "no ground truth" in text
    assert json.loads((tmp_path / "r.json").read_text())["expected_frames"] == 2


def test_scene_ranges_reversed_or_empty_are_errors(primitive_scene, tmp_path, capsys):
    assert parse_scene_ids("100-102,105") == [100, 101, 102, 105]
    assert parse_scene_ids("3,1-3") == [3, 1, 2]  # each scene once
    for text, words in (("1-0", "reversed"), (",", "no scene id"), ("a-b", "expected"), ("-3", "expected")):
        with pytest.raises(InputError, match=words):
            parse_scene_ids(text)
    dump = tmp_path / "dump"
    dump.mkdir()
    code = main(["eval", "--dataset", str(primitive_scene.root), "--dump", str(dump), "--split", "all",
                 "--scenes", "1-0", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "reversed" in err and "Traceback" not in err


@pytest.mark.parametrize("where", ["file", "under a file", "folder"])
def test_cli_checks_the_output_path_before_evaluating(primitive_scene, tmp_path, capsys, monkeypatch, where):
    dump = tmp_path / "dump"
    for ann in (0, 1):
        write_dump(dump, ann, good_rows(primitive_scene, ann))
    blocker = tmp_path / "blocker"
    blocker.write_text("a file")
    folder = tmp_path / "a_folder.json"
    folder.mkdir()
    out = {"file": blocker / "r.json", "under a file": blocker / "sub" / "r.json", "folder": folder}[where]

    def must_not_run(*args, **kwargs):
        raise AssertionError("evaluated before checking --out")

    monkeypatch.setattr("edgegrasp.cli.eval.evaluate_dump", must_not_run)
    code = main(["eval", "--dataset", str(primitive_scene.root), "--dump", str(dump), "--split", "all",
                 "--scenes", "0", "--no-progress", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "--out" in err and "Traceback" not in err


def test_cli_output_in_a_read_only_folder(primitive_scene, tmp_path, capsys, monkeypatch):
    dump = tmp_path / "dump"
    for ann in (0, 1):
        write_dump(dump, ann, good_rows(primitive_scene, ann))
    locked = read_only_folder(tmp_path / "locked", monkeypatch)
    try:
        code = main(["eval", "--dataset", str(primitive_scene.root), "--dump", str(dump), "--split", "all",
                     "--scenes", "0", "--no-progress", "--out", str(locked / "r.json")])
    finally:
        locked.chmod(0o755)
    err = capsys.readouterr().err
    assert code == 2 and "not writable" in err and "Traceback" not in err


def test_cli_dump_that_is_a_file_names_dump_not_out(tmp_path, capsys, monkeypatch):
    dump = tmp_path / "dump.npy"
    dump.write_text("a file")
    monkeypatch.setattr("edgegrasp.cli.eval.evaluate_dump", lambda *a, **k: pytest.fail("evaluated"))
    code = main(["eval", "--dataset", str(tmp_path), "--dump", str(dump), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and f"--dump {dump} is a file, not a dump folder" in err, err
    assert "--out" not in err and "Traceback" not in err


def test_cli_default_report_in_a_read_only_dump_names_dump(tmp_path, capsys, monkeypatch):
    locked = read_only_folder(tmp_path / "dump", monkeypatch)
    monkeypatch.setattr("edgegrasp.cli.eval.evaluate_dump", lambda *a, **k: pytest.fail("evaluated"))
    try:
        code = main(["eval", "--dataset", str(tmp_path), "--dump", str(locked), "--no-progress"])
    finally:
        locked.chmod(0o755)
    err = capsys.readouterr().err
    assert code == 2 and f"the report in --dump {locked}" in err and "not writable" in err, err
    assert "--out" not in err


def test_report_save_failure_is_a_named_error(primitive_scene, primitive_dataset, tmp_path, monkeypatch):
    from edgegrasp.errors import OutputError

    dump = tmp_path / "dump"
    write_dump(dump, 0, good_rows(primitive_scene, 0))
    write_dump(dump, 1, good_rows(primitive_scene, 1))
    report = evaluate_dump(primitive_dataset, dump, "all", [SCENE], progress=False)

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("edgegrasp.utils.atomic.tempfile.mkstemp", full_disk)
    with pytest.raises(OutputError, match="r.json: no space left"):
        report.save(tmp_path / "r.json")


def test_npz_saved_under_an_npy_name_is_a_dump_error(primitive_scene, primitive_dataset, tmp_path):
    dump = tmp_path / "dump"
    write_dump(dump, 0, good_rows(primitive_scene, 0))
    path = dump_path(dump, SCENE, "realsense", 1)
    with path.open("wb") as f:
        np.savez(f, grasps=good_rows(primitive_scene, 1))
    with pytest.raises(DumpError, match=f"{path}: holds an .npz archive"):
        load_dump(path)
    with pytest.raises(DumpError, match="npz archive"):
        evaluate_dump(primitive_dataset, dump, "all", [SCENE], progress=False)
    empty = tmp_path / "empty.npy"
    empty.write_bytes(b"")
    with pytest.raises(DumpError, match="empty.npy"):
        load_dump(empty)


def test_ctrl_c_prints_a_line_not_a_traceback(primitive_scene, tmp_path, capsys, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("edgegrasp.cli.eval.evaluate_dump", interrupted)
    (tmp_path / "dump").mkdir()
    code = main(["eval", "--dataset", str(primitive_scene.root), "--dump", str(tmp_path / "dump"),
                 "--split", "all", "--scenes", "0", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 130 and "edgegrasp eval: interrupted" in err and "Traceback" not in err
