"""``benchmarks/seed_stage_accuracy.py``: the counts by hand, and a run on a one-object dataset."""

from __future__ import annotations

import json
import math

import numpy as np
import seed_stage_accuracy  # benchmarks/ is on pytest's pythonpath

from edgegrasp.models.checkpoint import save_checkpoint
from helpers.models import fallback_model
from train.box_graspnet import write_box_dataset


def test_ratios_by_hand():
    pred = np.array([1, 1, 0, 0, 1], bool)
    truth = np.array([1, 0, 1, 0, 1], bool)  # tp 2, fp 1, fn 1
    r = seed_stage_accuracy._ratios(pred, truth)
    assert r == {"precision": 2 / 3, "recall": 2 / 3, "iou": 2 / 4}
    empty = seed_stage_accuracy._ratios(np.zeros(3, bool), np.zeros(3, bool))
    assert all(math.isnan(v) for v in empty.values())


def test_runs_on_a_dataset_and_writes_json(tmp_path, capsys):
    dataset = write_box_dataset(tmp_path / "data", frames=2)
    ckpt = save_checkpoint(tmp_path / "tiny.pt", fallback_model())
    out = tmp_path / "acc.json"
    args = ["--dataset", str(dataset), "--split", "test_seen", "--checkpoint", str(ckpt)]
    args += ["--views-every", "1"]
    assert seed_stage_accuracy.main([*args, "--json", str(out)]) == 0
    (result,) = json.loads(out.read_text()).values()
    seen = result["test_seen"]
    assert seen["frames"] == 2 and 0.0 <= seen["objectness"]["accuracy"] <= 1.0
    assert 0.0 <= seen["graspable_S2"]["share_above"] <= 1.0  # edgegrasp_tiny has the image branch
    assert "test_seen" in capsys.readouterr().out
