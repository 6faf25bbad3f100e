"""``fit`` and ``edgegrasp train`` end to end: checkpoints, scalars, loss curve, validation, resume."""

from __future__ import annotations

import csv

import pytest
import torch

from edgegrasp.cli.main import main
from edgegrasp.errors import InputError
from edgegrasp.models.checkpoint import load_checkpoint
from edgegrasp.train.checkpoint import checkpoint_train_config
from edgegrasp.train.config import load_train_config
from edgegrasp.train.run import fit, resolve_run_config

FAST = ["data.val_splits=[]", "loop.max_steps_per_epoch=2", "optim.epochs=2"]


def _weights(path):
    return load_checkpoint(path)[0].state_dict()


def test_fit_writes_a_run_and_resumes_identically(box_dataset, tmp_path):
    cfg = load_train_config("tiny", FAST)
    straight = fit(cfg, box_dataset, tmp_path / "a", progress=False)
    assert straight.state.epoch == 2 and straight.state.step == 4
    for name in (
        "config.yaml",
        "scalars.csv",
        "loss_curve.png",
        "checkpoints/last.pt",
        "checkpoints/epoch_000.pt",
        "checkpoints/epoch_001.pt",
    ):
        assert (tmp_path / "a" / name).is_file(), name
    assert checkpoint_train_config(tmp_path / "a/checkpoints/last.pt") == cfg
    rows = list(csv.DictReader((tmp_path / "a/scalars.csv").open()))
    assert {"train/loss", "train/view", "train/lr", "train/seeds_valid", "epoch/loss"} <= {
        r["tag"] for r in rows
    }
    assert "seeds_valid" not in straight.epoch_losses[0] and "seeds_valid" in straight.epoch_diagnostics[0]
    step_times = [(int(r["step"]), float(r["value"])) for r in rows if r["tag"] == "time/step_s"]
    assert [step for step, _ in step_times] == [1, 2, 3, 4] and all(t > 0 for _, t in step_times)
    # one epoch, then resume for the second: the same weights as training straight through
    fit(load_train_config("tiny", FAST + ["optim.epochs=1"]), box_dataset, tmp_path / "b", progress=False)
    cfg_b = resolve_run_config(None, tmp_path / "b", resume=True, overrides=["optim.epochs=2"])
    resumed = fit(cfg_b, box_dataset, tmp_path / "b", resume=True, progress=False)
    assert resumed.state.epoch == 2 and resumed.state.step == 4
    a, b = _weights(tmp_path / "a/checkpoints/last.pt"), _weights(tmp_path / "b/checkpoints/last.pt")
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(InputError, match="already holds a run"):
        resolve_run_config(cfg, tmp_path / "a", resume=False, overrides=[])
    with pytest.raises(InputError, match="no checkpoint"):
        resolve_run_config(None, tmp_path / "nothing", resume=True, overrides=[])


def test_cli_train_with_validation(box_dataset, tmp_path, capsys):
    code = main(
        [
            "train",
            "--config",
            "gsnet_tiny",
            "--dataset",
            str(box_dataset),
            "--out",
            str(tmp_path / "r"),
            "--no-progress",
            "loop.max_steps_per_epoch=1",
            "optim.epochs=1",
            "data.val_splits=[test_seen]",
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "trained 1 epoch(s), 1 steps" in out and "test_seen" in out
    model, payload = load_checkpoint(tmp_path / "r/checkpoints/last.pt")
    assert model.cfg.variant == "gsnet" and payload["state"]["epoch"] == 1
    assert (tmp_path / "r/val/epoch_000/summary.json").is_file()
    assert (tmp_path / "r/val/epoch_000/test_seen.json").is_file()
    assert (
        main(
            [
                "train",
                "--config",
                "tiny",
                "--dataset",
                str(box_dataset),
                "--out",
                str(tmp_path / "r2"),
                "--no-progress",
                "optim.epochs=oops",
            ]
        )
        == 2
    )


def test_cli_train_refuses_an_out_that_is_a_file_before_any_work(box_dataset, tmp_path, capsys):
    blocker = tmp_path / "run.txt"
    blocker.write_text("not a folder")
    args = ["train", "--config", "tiny", "--dataset", str(box_dataset), "--out", str(blocker / "run")]
    assert main([*args, "--no-progress"]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert blocker.read_text() == "not a folder"


def test_non_finite_loss_stops_training(box_dataset, tmp_path, monkeypatch):
    from edgegrasp.train.loop import NonFiniteLossError
    from edgegrasp.train.task import GraspTask

    original = GraspTask.forward

    def nan_loss(self, batch, generator=None, with_diagnostics=False):
        out, diagnostics = original(self, batch, generator, with_diagnostics=True)
        out = {**out, "loss": out["loss"] * float("nan")}
        return (out, diagnostics) if with_diagnostics else out

    monkeypatch.setattr(GraspTask, "forward", nan_loss)
    with pytest.raises(NonFiniteLossError, match="non-finite loss at step 0"):
        fit(load_train_config("tiny", FAST), box_dataset, tmp_path / "nan", progress=False)


@pytest.mark.slow
def test_ddp_two_processes_with_torchrun(box_dataset, tmp_path):
    import os
    import subprocess
    import sys

    out = tmp_path / "ddp"
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node=2",
        "--master_port=29531",
        "-m",
        "edgegrasp.cli.main",
        "train",
        "--config",
        "tiny",
        "--dataset",
        str(box_dataset),
        "--out",
        str(out),
        "--no-progress",
        "optim.epochs=1",
        "data.val_splits=[]",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.count("trained 1 epoch(s), 1 steps") == 1  # 2 frames over 2 ranks, one report
    assert load_checkpoint(out / "checkpoints/last.pt")[1]["state"]["step"] == 1
