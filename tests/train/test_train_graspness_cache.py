"""Training on a read-only dataset: the graspness cache in ``--cache-dir``, a named error without it, and
corrupt cached maps recomputed (issue 11, defects 5 and 13)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from box_graspnet import write_box_dataset

from edgegrasp.cli.main import main
from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import OutputError
from edgegrasp.labels.graspness import GRASPNESS_DIR, compute_point_graspness_map, graspness_path
from edgegrasp.train import graspness_cache
from edgegrasp.train.config import load_train_config
from edgegrasp.train.dataset import GraspNetTrainDataset
from edgegrasp.train.graspness_cache import CACHE_MARKER, GraspnessCache

CFG = ["augment.enabled=false", "data.val_splits=[]"]


@pytest.fixture
def dataset(tmp_path) -> Path:
    """A fresh one-frame box dataset (its graspness cache empty)."""
    return write_box_dataset(tmp_path / "data", frames=1)


@pytest.fixture
def read_only(monkeypatch):
    """Make every folder under the returned set of roots unwritable (root ignores chmod, so the
    writability probe is patched; ``test_chmod_read_only_dataset`` checks the probe itself)."""
    roots: list[Path] = []
    probe = graspness_cache.writable_dir

    def writable(path):
        path = Path(path).resolve()
        return not any(path == r or r in path.parents for r in roots) and probe(path)

    monkeypatch.setattr(graspness_cache, "writable_dir", writable)
    return roots


def _train_args(dataset, out) -> list[str]:
    """``edgegrasp train`` of the tiny preset on ``dataset`` into ``out``, without progress bars."""
    return ["train", "--config", "tiny", "--dataset", str(dataset), "--out", str(out), "--no-progress"]


def test_read_only_dataset_without_cache_dir_is_a_named_error(dataset, read_only, tmp_path, capsys):
    read_only.append(dataset.resolve())
    with pytest.raises(OutputError, match="--cache-dir") as err:
        GraspNetTrainDataset(dataset, load_train_config("tiny", CFG), "train", augment=False)
    assert str(dataset / GRASPNESS_DIR) in str(err.value) and "1 of 1 training frames" in str(err.value)
    keyed = load_train_config("tiny", [*CFG, f"data.cache_dir={tmp_path / 'keyed'}"])  # the config key
    assert GraspNetTrainDataset(dataset, keyed, "train", augment=False)[0].graspness.max() > 0
    args = _train_args(dataset, tmp_path / "r")
    assert main([*args, "optim.epochs=1", *CFG]) == 2
    message = capsys.readouterr().err
    assert "edgegrasp train: error:" in message and "--cache-dir" in message and "Traceback" not in message


def test_read_only_dataset_trains_with_cache_dir(dataset, read_only, tmp_path, capsys):
    read_only.append(dataset.resolve())
    cache = tmp_path / "cache"
    args = _train_args(dataset, tmp_path / "r")
    assert main([*args, "--cache-dir", str(cache), "optim.epochs=1", *CFG]) == 0
    assert "trained 1 epoch(s)" in capsys.readouterr().out
    assert not (dataset / GRASPNESS_DIR).exists()  # nothing written into the dataset
    written = cache / "scene_0000" / "realsense" / "0000.npy"
    expected = compute_point_graspness_map(GraspNetDataset(dataset), 0, 0)
    np.testing.assert_array_equal(np.load(written), expected)
    assert json.loads((cache / CACHE_MARKER).read_text())["dataset"] == str(dataset.resolve())
    # the resumed run keeps its cache folder (stored in the run's config)
    assert main([*args, "--resume", "optim.epochs=2"]) == 0
    assert not (dataset / GRASPNESS_DIR).exists()


def test_read_only_dataset_that_is_fully_cached_trains_without_cache_dir(dataset, read_only):
    cfg = load_train_config("tiny", CFG)
    GraspNetTrainDataset(dataset, cfg, "train", augment=False)[0]  # fills ROOT/graspness
    read_only.append(dataset.resolve())
    sample = GraspNetTrainDataset(dataset, cfg, "train", augment=False)[0]
    assert sample.graspness.max() > 0


def test_cache_dir_reads_the_datasets_own_maps_and_refuses_another_dataset(dataset, tmp_path, monkeypatch):
    ds = GraspNetDataset(dataset)
    GraspnessCache(ds).load(0, 0)  # written into the dataset (e.g. by edgegrasp graspness)
    monkeypatch.setattr(graspness_cache, "compute_point_graspness_map", _never)
    GraspnessCache(ds, tmp_path / "cache").load(0, 0)  # found in the dataset, not recomputed
    other = write_box_dataset(tmp_path / "other", frames=1)
    with pytest.raises(OutputError, match="holds the graspness maps of dataset"):
        GraspnessCache(GraspNetDataset(other), tmp_path / "cache")


def test_cache_dir_that_is_a_file_is_refused_even_when_every_map_is_in_the_dataset(dataset, tmp_path, capsys):
    """``--cache-dir FILE`` (or a path under a file) was taken for a read-only folder and silently ignored
    once the dataset held every map: exit 0 (scripts/hardening_sweep.py). It is a named error now."""
    GraspnessCache(GraspNetDataset(dataset)).load(0, 0)  # every frame's map in the dataset
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    for cache_dir, message in ((a_file, "is a file"), (a_file / "cache", f"{a_file} is a file")):
        with pytest.raises(OutputError, match=f"--cache-dir {cache_dir} .*{message}"):
            GraspnessCache(GraspNetDataset(dataset), cache_dir)
        out = tmp_path / "run"
        assert main([*_train_args(dataset, out), "--cache-dir", str(cache_dir)]) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err and str(cache_dir) in err and not (out / "checkpoints").exists()
    assert a_file.read_text() == "not a folder"


@pytest.mark.parametrize("damage", ["truncate", "garbage", "wrong_shape"])
def test_corrupt_cached_map_is_recomputed_and_replaced(damage, dataset, tmp_path, caplog):
    cfg = load_train_config("tiny", CFG)
    first = GraspNetTrainDataset(dataset, cfg, "train", augment=False)[0].graspness
    path = graspness_path(dataset, 0, "realsense", 0)
    good = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(good[: len(good) // 2])
    elif damage == "garbage":
        path.write_bytes(b"not a numpy file at all")
    else:
        np.save(path, np.zeros((3, 4), np.float32))
    again = GraspNetTrainDataset(dataset, cfg, "train", augment=False)[0].graspness
    np.testing.assert_array_equal(again, first)
    assert path.read_bytes() == good  # repaired in place
    assert any("recomputing" in r.getMessage() for r in caplog.records)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_chmod_read_only_dataset(dataset, tmp_path):
    cfg = load_train_config("tiny", CFG)
    dataset.chmod(0o555)
    try:
        with pytest.raises(OutputError, match="--cache-dir"):
            GraspNetTrainDataset(dataset, cfg, "train", augment=False)
        with_cache = load_train_config("tiny", [*CFG, f"data.cache_dir={tmp_path / 'cache'}"])
        assert GraspNetTrainDataset(dataset, with_cache, "train", augment=False)[0].graspness.max() > 0
    finally:
        dataset.chmod(0o755)


def test_writable_dir_probe(tmp_path):
    assert graspness_cache.writable_dir(tmp_path / "not" / "yet")  # the nearest existing folder decides
    (tmp_path / "file").write_text("x")
    assert not graspness_cache.writable_dir(tmp_path / "file" / "below")


def _never(*args, **kwargs):
    raise AssertionError("recomputed although cached")


def test_training_set_reports_frames_without_maps(dataset, caplog):
    import logging

    cfg = load_train_config("tiny", CFG)
    with caplog.at_level(logging.INFO, logger="edgegrasp.train.graspness_cache"):
        train = GraspNetTrainDataset(dataset, cfg, "train", augment=True)
    n = len(train)
    assert any(f"{n} of {n} training frames have no graspness map" in r.getMessage() for r in caplog.records)
    assert any("edgegrasp graspness --dataset" in r.getMessage() for r in caplog.records)
    train[0]  # computes and caches frame 0's map
    assert train.graspness_cache.report_missing(train.frames, "train") == n - 1
