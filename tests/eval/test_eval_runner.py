"""Dump folders: malformed files give named errors, missing frames score zero, reports, the CLI."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
from eval_primitives import SCENE, cylinder_offset_grasp, empty_grasp, good_box_grasp, to_camera

from edgegrasp.cli.main import main
from edgegrasp.data.graspnet import dump_path
from edgegrasp.errors import DatasetError, InputError
from edgegrasp.eval.runner import DumpError, EvalSettings, evaluate_dump, load_dump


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
