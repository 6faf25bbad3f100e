"""``edgegrasp demo`` on the bundled sample, and ``edgegrasp dump`` → ``edgegrasp eval``."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
from product_helpers import REPO

from edgegrasp.cli.main import main
from edgegrasp.data.graspnet import GraspNetDataset, dump_path
from edgegrasp.errors import InputError
from edgegrasp.grasp.grasp_set import GRASP_ARRAY_LEN
from edgegrasp.predict.demo import DEMO_CAMERA, demo_sample_root
from edgegrasp.predict.dump import DUMP_INFO, dump_split

SAMPLE_MAX_BYTES = 3_000_000


@pytest.fixture(scope="module")
def sample():
    return GraspNetDataset(demo_sample_root(), camera=DEMO_CAMERA)


def test_sample_is_a_small_one_frame_dataset_with_labels(sample):
    size = sum(p.stat().st_size for p in sample.root.rglob("*") if p.is_file())
    assert size <= SAMPLE_MAX_BYTES
    (scene,) = sample.scenes_on_disk()
    assert len(sample.ann_ids(scene)) == 1
    ann = sample.ann_ids(scene)[0]
    assert sample.workspace_mask(scene, ann).any()
    labels = sample.load_grasps(scene, ann)
    assert len(labels) > 0
    provenance = json.loads((sample.root / "provenance.json").read_text())
    assert provenance["object_ids"] == sample.object_ids(scene)
    assert provenance["label_grasps_ap"] > 50.0  # the metric scores the sample's own labels as good grasps


def test_demo_prints_grasps_and_ap_and_writes_pictures(model_under_test, tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", *model_under_test.cli_args(), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    ap = re.search(r"GraspNet AP of this frame: ([0-9.]+)", printed)
    assert ap is not None and 0.0 <= float(ap.group(1)) <= 100.0
    for name in ("grasps.npy", "grasps.json", "overlay.png", "scene.glb"):
        assert (out / name).stat().st_size > 0
    array = np.load(out / "grasps.npy")
    assert array.shape[1] == GRASP_ARRAY_LEN and len(array) > 0
    assert json.loads((out / "grasps.json").read_text())["AP"] == pytest.approx(float(ap.group(1)), abs=0.05)


def test_dump_is_accepted_by_eval_and_resumes(model_under_test, sample, tmp_path, capsys):
    dump = tmp_path / "dump"
    args = ["dump", "--dataset", str(sample.root), "--split", "all", *model_under_test.cli_args(),
            "--no-progress", "--out", str(dump)]
    assert main(args) == 0
    assert "dumped 1 frame(s)" in capsys.readouterr().out
    (scene,) = sample.scenes_on_disk()
    path = dump_path(dump, scene, DEMO_CAMERA, sample.ann_ids(scene)[0])
    first = np.load(path)
    assert first.dtype == np.float32 and first.shape[1] == GRASP_ARRAY_LEN and len(first) > 0

    assert main(args) == 0  # resumed: nothing left to do
    printed = capsys.readouterr().out
    assert "dumped 0 frame(s)" in printed and "1 already there" in printed
    np.testing.assert_array_equal(np.load(path), first)

    report = tmp_path / "report.json"
    assert main(["eval", "--dataset", str(sample.root), "--dump", str(dump), "--split", "all",
                 "--no-progress", "--out", str(report)]) == 0
    frames = json.loads(report.read_text())["frames"]
    assert len(frames) == 1 and frames[0]["status"] == "ok" and frames[0]["grasps_in"] == len(first)


def test_dump_refuses_to_mix_checkpoints(predictor, sample, tmp_path):
    dump = tmp_path / "dump"
    (dump).mkdir()
    (dump / DUMP_INFO).write_text(json.dumps({"checkpoint": "/elsewhere/other.pt", "model": "gsnet_small"}))
    with pytest.raises(InputError, match="other.pt"):
        dump_split(predictor, sample, dump, split="all", info={"checkpoint": "mine.pt", "model": "x"},
                   progress=False)


def test_dump_resume_compares_weights_and_every_setting(model_under_test, sample, tmp_path, monkeypatch,
                                                       capsys):
    import torch

    from edgegrasp.models.checkpoint import load_checkpoint, save_checkpoint
    from edgegrasp.predict.predictor import GraspPredictor

    ckpt = tmp_path / "last.pt"
    shutil.copy(model_under_test.checkpoint, ckpt)
    monkeypatch.chdir(tmp_path)
    dump = tmp_path / "dump"
    flags = model_under_test.cli_args()[2:]  # without "--checkpoint PATH"
    args = ["dump", "--dataset", str(sample.root), "--no-progress", *flags, "--out", str(dump)]
    assert main([*args, "--checkpoint", "last.pt"]) == 0  # a relative path ...
    # the sample has no test scene: the default split falls back to 'all' instead of failing
    assert "dumped 1 frame(s)" in capsys.readouterr().out
    assert main([*args, "--checkpoint", str(ckpt)]) == 0  # ... and the absolute one: the same checkpoint
    assert "dumped 0 frame(s)" in capsys.readouterr().out
    info = json.loads((dump / DUMP_INFO).read_text())
    assert info["checkpoint"] == str(ckpt.resolve()) and len(info["weights_sha256"]) == 64
    assert info["splits"] == ["all"] and info["cameras"] == [DEMO_CAMERA]

    predictor = GraspPredictor.from_checkpoint(ckpt, config=model_under_test.predictor().config)
    changes = {"top_k": 10, "nms": False, "collision_thresh": 0.5}
    for name, value in changes.items():
        with pytest.raises(InputError, match=f"{name}: .* → {json.dumps(value)}"):
            dump_split(predictor.with_config(**{name: value}), sample, dump, split="all", progress=False)
    with pytest.raises(InputError, match="workspace: true → false"):
        dump_split(predictor, sample, dump, split="all", use_workspace=False, progress=False)

    model, _ = load_checkpoint(ckpt)  # "retrained": other weights saved at the same path
    with torch.no_grad():
        next(model.parameters()).add_(1e-3)
    save_checkpoint(ckpt, model)
    retrained = GraspPredictor.from_checkpoint(ckpt, config=predictor.config)
    with pytest.raises(InputError, match="checkpoint weights: .*last.pt"):
        dump_split(retrained, sample, dump, split="all", progress=False)
    assert json.loads((dump / DUMP_INFO).read_text()) == info  # a refused resume changes nothing
    # a setting that changes how, never what, is not recorded: the resume goes on
    assert "parallel_numpy" not in info["predictor"]
    original = GraspPredictor.from_checkpoint(model_under_test.checkpoint, config=predictor.config)
    as_dumped = original.with_config(top_k=info["predictor"]["top_k"], parallel_numpy=False)  # CLI: all
    summary = dump_split(as_dumped, sample, dump, split="all", progress=False)
    assert summary.written == 0


@pytest.mark.parametrize("content, words", [("{not json", "cannot be read"), ("[1, 2]", "got a list"),
                                            ("[" * 100_000, "nest too deep")])  # was a RecursionError
def test_dump_info_that_is_corrupt_is_named(predictor, sample, tmp_path, content, words):
    from edgegrasp.errors import DatasetError

    dump = tmp_path / "dump"
    dump.mkdir()
    (dump / DUMP_INFO).write_text(content)
    with pytest.raises(DatasetError, match=f"{DUMP_INFO}.*{words}"):
        dump_split(predictor, sample, dump, split="all", progress=False)


def test_ship_checkpoint_keeps_only_the_model_and_provenance(model_under_test, tmp_path):
    import runpy

    import torch

    from edgegrasp.models.checkpoint import load_checkpoint, save_checkpoint

    model, _ = load_checkpoint(model_under_test.checkpoint)
    training = tmp_path / "last.pt"
    save_checkpoint(training, model, extra={"optimizer": {"huge": torch.zeros(1000)}, "state": {"epoch": 3},
                                            "train_config": {"seed": 0}})
    dest = tmp_path / "assets" / "edgegrasp_small.pt"
    name = f"{model.cfg.variant}_{model.cfg.size}"
    ship = runpy.run_path(str(REPO / "scripts" / "ship_checkpoint.py"))["ship"]
    report = ship(training, dest, name)
    assert report["dropped"] == ["optimizer"] and report["bytes"] == dest.stat().st_size
    payload = torch.load(dest, weights_only=False)
    assert "optimizer" not in payload and payload["state"] == {"epoch": 3}
    assert payload["provenance"]["source"] == str(training)
    from edgegrasp.utils.provenance import code_version

    # the git SHA of the code that shipped it and of the code that trained it (here the same)
    assert payload["code_version"] == code_version() == payload["provenance"]["source_code_version"]
    with pytest.raises(SystemExit, match="not gsnet_paper"):
        ship(training, tmp_path / "x.pt", "gsnet_paper")


def test_dump_info_records_the_code_version(predictor, sample, tmp_path):
    from edgegrasp.utils.provenance import code_version

    dump = tmp_path / "dump"
    dump_split(predictor, sample, dump, scene_ids=[], progress=False)
    recorded = json.loads((dump / DUMP_INFO).read_text())["code_version"]
    assert recorded == code_version() and set(recorded) == {"package_version", "git_sha", "git_dirty"}
    assert recorded["git_sha"] is None or len(recorded["git_sha"]) == 40  # None outside a git checkout


@pytest.mark.parametrize("out, words", [("blocker", "is a file"), ("blocker/dump", "is a file"),
                                        ("dump", "reversed")])
def test_dump_bad_out_or_scenes_is_a_named_error_before_the_model_loads(model_under_test, sample, tmp_path,
                                                                       capsys, monkeypatch, out, words):
    # --out that was a file raised FileExistsError (a traceback) after the model had loaded
    def no_model(args):
        raise AssertionError("the model was loaded before the arguments were checked")

    monkeypatch.setattr("edgegrasp.cli.dump.predictor_from_args", no_model)
    (tmp_path / "blocker").write_text("x")
    args = ["dump", "--dataset", str(sample.root), *model_under_test.cli_args(), "--no-progress",
            "--out", str(tmp_path / out)] + (["--scenes", "1-0"] if words == "reversed" else [])
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2 and "edgegrasp dump: error:" in err and words in err and "Traceback" not in err
    assert not (tmp_path / "dump").exists()


def test_graspness_reversed_scene_range_is_a_named_error(sample, capsys):
    code = main(["graspness", "--dataset", str(sample.root), "--scenes", "1-0"])
    err = capsys.readouterr().err
    assert code == 2 and "reversed" in err and "Traceback" not in err


def test_dump_write_that_fails_is_an_output_error(predictor, sample, tmp_path):
    from edgegrasp.errors import OutputError

    dump = tmp_path / "dump"
    (scene,) = sample.scenes_on_disk()
    dump_path(dump, scene, DEMO_CAMERA, sample.ann_ids(scene)[0]).mkdir(parents=True)  # a folder in the way
    with pytest.raises(OutputError, match="0000.npy"):
        dump_split(predictor, sample, dump, split="all", progress=False)


def test_overwrite_with_other_settings_clears_the_whole_dump_not_only_the_subset(predictor, sample, tmp_path):
    """Issue 25: ``--overwrite`` of a subset with another checkpoint rewrote the subset only, recorded the
    new provenance, and left the old model's frames of the other scenes beside it (eval scored the mix)."""
    dump = tmp_path / "dump"
    (scene,) = sample.scenes_on_disk()
    old_model = predictor.with_config(top_k=5)
    dump_split(old_model, sample, dump, split="all", progress=False)
    # the old dump's frames this run does not cover: another scene, another camera; and its eval report
    others = [dump_path(dump, scene + 99, DEMO_CAMERA, 0), dump_path(dump, scene, "kinect", 0)]
    for path in others:
        path.parent.mkdir(parents=True)
        np.save(path, np.zeros((0, GRASP_ARRAY_LEN), np.float32))
    (dump / "eval_all_realsense.json").write_text("{}")
    (dump / "notes.txt").write_text("the user's own file")
    (dump / ".old-dump.killed").mkdir()  # what a killed --overwrite leaves: removed by the next run

    same = dump_split(old_model, sample, dump, scene_ids=[scene], split="all", overwrite=True, progress=False)
    assert same.written == 1 and all(p.is_file() for p in others)  # same provenance: the others stay

    summary = dump_split(predictor, sample, dump, scene_ids=[scene], split="all", overwrite=True,
                         progress=False)
    assert summary.written == 1
    assert not any(p.exists() for p in others) and not (dump / "eval_all_realsense.json").exists()
    assert (dump / "notes.txt").read_text() == "the user's own file"
    assert not list(dump.glob(".old-dump.*"))
    info = json.loads((dump / DUMP_INFO).read_text())
    assert info["predictor"]["top_k"] == predictor.config.top_k and info["cameras"] == [DEMO_CAMERA]
    again = dump_split(predictor, sample, dump, split="all", progress=False)
    assert (again.written, again.skipped) == (0, 1)  # only the new model's frame is there


def test_overwrite_replaces_an_unreadable_dump_info(predictor, sample, tmp_path):
    dump = tmp_path / "dump"
    dump.mkdir()
    (dump / DUMP_INFO).write_text("{not json")
    stale = dump_path(dump, 99, DEMO_CAMERA, 0)
    stale.parent.mkdir(parents=True)
    np.save(stale, np.zeros((0, GRASP_ARRAY_LEN), np.float32))
    assert dump_split(predictor, sample, dump, split="all", overwrite=True, progress=False).written == 1
    assert not stale.exists() and json.loads((dump / DUMP_INFO).read_text())["model"]


@pytest.mark.parametrize("fail_at", range(4))
def test_a_failure_at_any_write_of_an_overwrite_leaves_the_old_dump_whole(predictor, sample, tmp_path,
                                                                        monkeypatch, fail_at):
    """Moving the old scene folders (0-1), recording the new provenance (2), writing the new frame (3):
    a failure at any of them leaves either the old dump whole with its record, or the new record with
    only new frames; never a mix, never a staging folder."""
    import os
    from pathlib import Path

    from edgegrasp.errors import OutputError

    dump = tmp_path / "dump"
    (scene,) = sample.scenes_on_disk()
    old_model = predictor.with_config(top_k=5)
    dump_split(old_model, sample, dump, split="all", progress=False)
    other = dump_path(dump, scene + 99, DEMO_CAMERA, 0)
    other.parent.mkdir(parents=True)
    np.save(other, np.zeros((0, GRASP_ARRAY_LEN), np.float32))
    before = {p.relative_to(dump): p.read_bytes() for p in dump.rglob("*") if p.is_file()}
    real_replace, calls = os.replace, []

    def failing_replace(source, target, *args, **kwargs):
        target = Path(target)
        step = (0 if target.parent.name.startswith(".old-dump.") else 2 if target.name == DUMP_INFO
                else 3 if target.suffix == ".npy" else None)
        if step is not None:
            calls.append(step)
            if step == fail_at or (fail_at == 1 and calls.count(0) == 2):
                raise PermissionError(13, "Permission denied", str(target))
        return real_replace(source, target, *args, **kwargs)

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OutputError, match="permission denied"):
        dump_split(predictor, sample, dump, scene_ids=[scene], split="all", overwrite=True, progress=False)
    monkeypatch.setattr(os, "replace", real_replace)
    assert not list(dump.glob(".old-dump.*")) and not list(dump.rglob(".*.tmp"))
    after = {p.relative_to(dump): p.read_bytes() for p in dump.rglob("*") if p.is_file()}
    if fail_at < 3:
        assert after == before  # the old dump, whole
    else:  # the new record, and none of the old frames
        assert json.loads((dump / DUMP_INFO).read_text())["predictor"]["top_k"] == predictor.config.top_k
        assert set(after) == {Path(DUMP_INFO)}


def test_a_checkpoint_carries_its_recommended_decode(tmp_path):
    """``predictor_defaults``: a predictor given no depth preference decodes with the checkpoint's own
    (else the package default), an explicit one wins, ``with_config`` keeps the recommendation, bad
    entries name the file, and ``ship_checkpoint --depth-preference`` writes it."""
    import runpy

    import torch

    from edgegrasp.models.checkpoint import save_checkpoint
    from edgegrasp.predict.config import (
        DEFAULT_DEPTH_PREFERENCE,
        PREDICTOR_DEFAULTS_KEY,
        PredictorConfig,
        grasp_settings,
    )
    from edgegrasp.predict.predictor import GraspPredictor
    from helpers.models import fallback_model

    model = fallback_model()
    plain, recommends = tmp_path / "plain.pt", tmp_path / "r08.pt"
    save_checkpoint(plain, model)
    save_checkpoint(recommends, model, extra={PREDICTOR_DEFAULTS_KEY: {"depth_preference": 0.8}})
    assert GraspPredictor.from_checkpoint(plain).config.depth_preference == DEFAULT_DEPTH_PREFERENCE
    p = GraspPredictor.from_checkpoint(recommends)
    assert p.config.depth_preference == 0.8 and grasp_settings(p.config)["depth_preference"] == 0.8
    assert p.with_config(top_k=3).config.depth_preference == 0.8
    assert p.with_config(depth_preference=1.0).config.depth_preference == 1.0
    back = p.with_config(depth_preference=1.0).with_config(depth_preference=None)
    assert back.config.depth_preference == 0.8
    explicit = GraspPredictor.from_checkpoint(recommends, config=PredictorConfig(depth_preference=0.6))
    assert explicit.config.depth_preference == 0.6
    for bad in ({"depth_preference": 1.5}, {"top_k": 3}, [0.8]):
        path = tmp_path / "bad.pt"
        save_checkpoint(path, model, extra={PREDICTOR_DEFAULTS_KEY: bad})
        with pytest.raises(InputError, match=r"bad\.pt.*predictor_defaults"):
            GraspPredictor.from_checkpoint(path)
    ship = runpy.run_path(str(REPO / "scripts" / "ship_checkpoint.py"))["ship"]
    name = f"{model.cfg.variant}_{model.cfg.size}"
    ship(plain, tmp_path / "shipped.pt", name, depth_preference=0.7)
    shipped = torch.load(tmp_path / "shipped.pt", weights_only=False)
    assert shipped[PREDICTOR_DEFAULTS_KEY] == {"depth_preference": 0.7}
    ship(recommends, tmp_path / "kept.pt", name)  # the source's own entry travels
    assert GraspPredictor.from_checkpoint(tmp_path / "kept.pt").config.depth_preference == 0.8
    with pytest.raises(InputError, match="depth_preference"):
        ship(plain, tmp_path / "x.pt", name, depth_preference=0.0)
