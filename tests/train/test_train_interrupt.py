"""Interrupted training resumes bit-identically: Ctrl-C / SIGTERM stop at a step boundary, SIGKILL
resumes from the last checkpoint, and the temporaries a killed write left are removed at the next start.

The signals are real (``os.kill`` of this process), sent from inside a step's forward pass, the
worst moment: the step in progress must still finish before the run stops and saves.
"""

from __future__ import annotations

import csv
import logging
import os
import signal

import pytest
import torch

from edgegrasp.cli.main import main
from edgegrasp.errors import InputError
from edgegrasp.runtime import signals
from edgegrasp.train.checkpoint import TRAINING_KEYS
from edgegrasp.train.config import load_train_config
from edgegrasp.train.interrupt import TrainingInterrupted
from edgegrasp.train.run import fit, resolve_run_config
from edgegrasp.train.task import GraspTask

FAST = ["data.val_splits=[]", "optim.epochs=2"]
"""2 frames, batch 1: 2 steps per epoch, 4 in all."""


def _full_state(path) -> dict[str, torch.Tensor]:
    """Every tensor of a training checkpoint: weights, optimiser, scheduler, AMP scaler, torch RNG."""
    payload = torch.load(path, map_location="cpu", weights_only=False)
    out = {f"model.{k}": v for k, v in payload["state_dict"].items()}
    for index, per_param in payload["optimizer"]["state"].items():
        out.update({f"optimizer.{index}.{k}": torch.as_tensor(v) for k, v in per_param.items()})
    out["scheduler.lr"] = torch.tensor(payload["scheduler"]["_last_lr"])
    out["rng.torch"] = payload["rng"]["torch"]
    return out


def _train_rows(run_dir, prefix: str = "train/") -> list[tuple[str, str, str]]:
    rows = csv.DictReader((run_dir / "scalars.csv").open())
    return [(r["step"], r["tag"], r["value"]) for r in rows if r["tag"].startswith(prefix)]


def _assert_same_run(reference, resumed) -> None:
    a = _full_state(reference / "checkpoints/last.pt")
    b = _full_state(resumed / "checkpoints/last.pt")
    assert a.keys() == b.keys()
    differing = [k for k in a if not torch.equal(a[k], b[k])]
    assert not differing, f"{len(differing)} of {len(a)} tensors differ, e.g. {differing[:5]}"
    assert _train_rows(reference) == _train_rows(resumed)  # every step's losses and diagnostics
    # ... and every epoch's averages, the interrupted epoch's included (issue 25: it averaged only the
    # steps run after the resume)
    assert _train_rows(reference, "epoch/") == _train_rows(resumed, "epoch/")


@pytest.fixture(scope="module")
def straight_run(box_dataset, tmp_path_factory):
    """The uninterrupted reference run (4 steps)."""
    run_dir = tmp_path_factory.mktemp("straight") / "run"
    torch.manual_seed(0)
    fit(load_train_config("tiny", FAST), box_dataset, run_dir, progress=False)
    return run_dir


def _signal_at_forward(monkeypatch, signum: int, call: int, times: int = 1) -> None:
    """Send ``signum`` to this process ``times`` times inside the ``call``-th forward (1-based)."""
    original, calls = GraspTask.forward, []

    def forward(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == call:
            for _ in range(times):
                os.kill(os.getpid(), signum)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(GraspTask, "forward", forward)


@pytest.mark.parametrize(
    ("signum", "call", "state"),
    [
        (signal.SIGINT, 1, {"epoch": 0, "step": 1, "epoch_step": 1}),  # part-way through epoch 0
        (signal.SIGTERM, 2, {"epoch": 1, "step": 2, "epoch_step": 0}),  # its last step: the epoch ends
    ],
)
def test_signal_stops_at_a_step_boundary_and_resumes_identically(
    signum, call, state, straight_run, box_dataset, tmp_path, monkeypatch
):
    run_dir = tmp_path / "run"
    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    _signal_at_forward(monkeypatch, signum, call)
    torch.manual_seed(0)
    with pytest.raises(TrainingInterrupted) as stopped:
        fit(load_train_config("tiny", FAST), box_dataset, run_dir, progress=False)
    assert stopped.value.signal_number == signum and stopped.value.exit_code == 128 + signum
    assert stopped.value.saved and stopped.value.step == state["step"]
    saved = torch.load(run_dir / "checkpoints/last.pt", weights_only=False)["state"]
    assert {k: saved[k] for k in state} == state
    # the interrupted epoch's running sums travel in the checkpoint (empty at an epoch boundary)
    if state["epoch_step"]:
        assert "loss" in saved["loss_sums"] and saved["diagnostic_sums"]
    else:
        assert saved["loss_sums"] == {} == saved["diagnostic_sums"]
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == handlers  # given back
    monkeypatch.undo()
    cfg = resolve_run_config(None, run_dir, resume=True, overrides=[])
    done = fit(cfg, box_dataset, run_dir, resume=True, progress=False)
    assert done.state.epoch == 2 and done.state.step == 4
    _assert_same_run(straight_run, run_dir)


def test_resume_after_a_kill_between_step_checkpoints_is_identical(
    straight_run, box_dataset, tmp_path, monkeypatch
):
    """SIGKILL after the step-1 checkpoint (simulated by an error inside step 2): the resumed epoch's
    loader draws its seed from torch's generator, which must not shift the restored RNG states."""
    original, calls = GraspTask.forward, []

    def killed_in_step_2(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("killed")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(GraspTask, "forward", killed_in_step_2)
    run_dir = tmp_path / "run"
    torch.manual_seed(0)
    with pytest.raises(RuntimeError, match="killed"):
        fit(load_train_config("tiny", [*FAST, "loop.checkpoint_every_steps=1"]), box_dataset, run_dir,
            progress=False)  # fmt: skip
    monkeypatch.undo()
    cfg = resolve_run_config(None, run_dir, resume=True, overrides=["loop.checkpoint_every_steps=0"])
    fit(cfg, box_dataset, run_dir, resume=True, progress=False)
    _assert_same_run(straight_run, run_dir)


@pytest.fixture
def torch_threads():
    """Sets torch's thread count for a test and gives the suite's back afterwards."""
    before = torch.get_num_threads()
    yield torch.set_num_threads
    torch.set_num_threads(before)


def test_a_resume_computes_with_the_thread_count_of_the_run(box_dataset, tmp_path, monkeypatch, caplog,
                                                            torch_threads):  # fmt: skip
    """Issue 25's SIGTERM drift (~1e-6 from the first resumed step, some tensors identical): the resumed
    process had another thread count than the stopped one (a shell with ``OMP_NUM_THREADS=1``, another
    machine), and CPU kernels split their sums by thread. The run's count travels in ``last.pt`` and a
    resume computes with it; a resume pinned to another count (``loop.num_threads``) warns and stays
    within rounding of the uninterrupted run (not bit-identical: how far depends on the CPU's kernels)."""
    torch_threads(2)
    reference = tmp_path / "straight"
    torch.manual_seed(0)
    fit(load_train_config("tiny", FAST), box_dataset, reference, progress=False)
    stopped = []
    for name in ("resumed", "pinned"):
        torch_threads(2)
        _signal_at_forward(monkeypatch, signal.SIGTERM, 1)
        torch.manual_seed(0)
        with pytest.raises(TrainingInterrupted):
            fit(load_train_config("tiny", FAST), box_dataset, tmp_path / name, progress=False)
        monkeypatch.undo()
        saved = torch.load(tmp_path / name / "checkpoints/last.pt", weights_only=False)["state"]
        assert saved["num_threads"] == 2
        stopped.append(tmp_path / name)
    torch_threads(1)  # the resuming process would compute with one thread
    with caplog.at_level(logging.INFO, logger="edgegrasp.train.run"):
        fit(resolve_run_config(None, stopped[0], resume=True), box_dataset, stopped[0], resume=True,
            progress=False)  # fmt: skip
    assert torch.get_num_threads() == 2 and "resuming with the run's 2 CPU thread(s)" in caplog.text
    _assert_same_run(reference, stopped[0])
    torch_threads(1)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="edgegrasp.train.run"):
        cfg = resolve_run_config(None, stopped[1], resume=True, overrides=["loop.num_threads=1"])
        fit(cfg, box_dataset, stopped[1], resume=True, progress=False)
    assert torch.get_num_threads() == 1 and "round differently with another thread count" in caplog.text
    a, b = _full_state(reference / "checkpoints/last.pt"), _full_state(stopped[1] / "checkpoints/last.pt")
    drift = max(float((a[k].double() - b[k].double()).abs().max()) for k in a if a[k].is_floating_point())
    assert drift < 1e-3  # rounding (1e-6 a step here), never another run


def test_cli_exit_code_after_sigterm_and_no_traceback(box_dataset, tmp_path, monkeypatch, capsys):
    _signal_at_forward(monkeypatch, signal.SIGTERM, 1)
    out = tmp_path / "run"
    args = ["train", "--config", "tiny", "--dataset", str(box_dataset), "--out", str(out), "--no-progress"]
    assert main([*args, *FAST]) == 143
    err = capsys.readouterr().err
    assert "stopped at step 1, saved" in err and "--resume" in err and "Traceback" not in err
    monkeypatch.undo()
    assert main([*args, "--resume"]) == 0


def test_a_second_signal_stops_at_once_without_saving(box_dataset, tmp_path, monkeypatch):
    monkeypatch.setattr(signals, "DUPLICATE_WINDOW_S", -1.0)  # every repeat counts as a second press
    _signal_at_forward(monkeypatch, signal.SIGINT, 1, times=2)
    with pytest.raises(TrainingInterrupted) as stopped:
        fit(load_train_config("tiny", FAST), box_dataset, tmp_path / "run", progress=False)
    assert not stopped.value.saved and stopped.value.checkpoint is None  # nothing consistent to save yet
    assert not (tmp_path / "run/checkpoints/last.pt").exists()
    assert stopped.value.exit_code == 130


def test_a_repeated_signal_within_the_window_is_one_request(box_dataset, tmp_path, monkeypatch):
    _signal_at_forward(monkeypatch, signal.SIGINT, 1, times=3)  # e.g. the terminal's and torchrun's
    with pytest.raises(TrainingInterrupted) as stopped:
        fit(load_train_config("tiny", FAST), box_dataset, tmp_path / "run", progress=False)
    assert stopped.value.saved and stopped.value.step == 1


def test_a_damaged_last_checkpoint_is_a_named_error_naming_epoch_checkpoints(box_dataset, tmp_path, capsys):
    """``train --resume`` on a truncated ``last.pt`` (a full disk, a partial copy): exit 2 naming the file
    and the epoch checkpoints that could replace it, not torch's zip error (scripts/hardening_sweep.py)."""
    run_dir = tmp_path / "run"
    fit(load_train_config("tiny", ["data.val_splits=[]", "optim.epochs=1"]), box_dataset, run_dir,
        progress=False)  # fmt: skip
    last = run_dir / "checkpoints/last.pt"
    data = last.read_bytes()
    for damaged in (data[: len(data) // 2], b"garbage"):
        last.write_bytes(damaged)
        with pytest.raises(InputError, match="cannot be read as a training checkpoint.*epoch_000.pt"):
            resolve_run_config(None, run_dir, resume=True)
        argv = ["train", "--dataset", str(box_dataset), "--out", str(run_dir), "--resume", "--no-progress"]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err and str(last) in err and "epoch_000.pt" in err
    model_only = tmp_path / "model.pt"  # a model checkpoint (no optimiser, no state) as last.pt
    payload = torch.load(run_dir / "checkpoints/epoch_000.pt", weights_only=False)
    torch.save({k: v for k, v in payload.items() if k not in TRAINING_KEYS}, model_only)
    last.write_bytes(model_only.read_bytes())
    with pytest.raises(InputError, match="not a training checkpoint"):
        resolve_run_config(None, run_dir, resume=True)


def test_stale_checkpoint_temporaries_are_removed_at_the_next_start(box_dataset, tmp_path, caplog):
    run_dir = tmp_path / "run"
    fit(load_train_config("tiny", ["data.val_splits=[]", "optim.epochs=1"]), box_dataset, run_dir,
        progress=False)  # fmt: skip
    stale = [run_dir / "checkpoints/.last.pt.k1ll3d.tmp", run_dir / "checkpoints/.epoch_000.pt.x.tmp"]
    for path in stale:
        path.write_bytes(b"half a checkpoint")
    keep = [run_dir / "checkpoints/notes.tmp", run_dir / ".notes.tmp"]  # not atomic-write temporaries
    for path in keep:
        path.write_text("mine")
    cfg = resolve_run_config(None, run_dir, resume=True, overrides=["optim.epochs=2"])
    with caplog.at_level(logging.INFO, logger="edgegrasp.train.run"):
        fit(cfg, box_dataset, run_dir, resume=True, progress=False)
    assert not any(p.exists() for p in stale) and all(p.exists() for p in keep)
    lines = [r.getMessage() for r in caplog.records if "temporary file" in r.getMessage()]
    assert len(lines) == 1 and "removed 2 temporary file(s)" in lines[0] and ".last.pt.k1ll3d.tmp" in lines[0]
