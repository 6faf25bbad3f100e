"""The study's stages as typed calls: train, dump and evaluate one run, each into its own log file.

A stage is a small frozen dataclass (a picklable config) whose ``run()`` calls the library function
that ``edgegrasp train`` / ``dump`` / ``eval`` call too: :func:`edgegrasp.train.run.fit`,
:func:`edgegrasp.predict.dump.dump_split`, :func:`edgegrasp.eval.runner.evaluate_dump`. A launcher runs it:

* :func:`child_process_launcher` (the default) runs it in a fresh ``spawn`` child process, so that a
  long study holds no memory between stages and a crash costs one stage;
* :func:`run_stage` runs it in this process (tests, or a caller who wants no isolation).

Both write what the stage prints and logs into its log file and return an exit code as the command line
does: 0 done, 1 an unexpected error (its traceback is in the log), 2 a named error (its message is),
128 + N when signal N stopped it (130 Ctrl-C, 143 SIGTERM; a stopped training run has saved its step).
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, TextIO

import torch

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import EdgeGraspError
from edgegrasp.eval.runner import EvalSettings, evaluate_dump, format_table
from edgegrasp.predict.config import PredictorConfig
from edgegrasp.predict.dump import dump_split
from edgegrasp.predict.predictor import GraspPredictor
from edgegrasp.runtime.child import run_in_child
from edgegrasp.train.config import TrainConfig
from edgegrasp.train.run import fit

CHILD_STOP_TIMEOUT_S = 120.0
"""How long an interrupted stage may take to stop by itself (a training step, its checkpoint)."""
INTERRUPTED_EXIT_CODE = 130
"""Exit code of a stage stopped by Ctrl-C (128 + SIGINT), as shells report it."""
NAMED_ERROR_EXIT_CODE = 2
"""Exit code of a stage that raised one of the package's named errors (bad input, a missing file)."""
UNEXPECTED_ERROR_EXIT_CODE = 1
"""Exit code of a stage that raised anything else (its traceback is in the log)."""
LOG_FORMAT = "%(levelname)s %(name)s: %(message)s"
"""How a stage's log records are written (as ``edgegrasp`` prints them)."""
DUMP_DEVICE = "cpu"
"""Where the study's dumps run (as ``edgegrasp dump`` does by default)."""


class Stage(Protocol):
    """One step of a study: ``run()`` does it and returns a line or a table for the log."""

    def describe(self) -> str: ...

    def run(self) -> str: ...


Launcher = Callable[[Stage, Path], int]
"""Runs a stage with its output going to a log file; returns the exit code (see the module docstring)."""


@dataclass(frozen=True)
class TrainStage:
    """Train one run, or continue it from its last checkpoint.

    Attributes:
        config: the run's resolved config (on ``resume``: the one stored in the run, with the study's
            budget on top).
        dataset: dataset root (GraspNet layout).
        run_dir: the run folder (``checkpoints/last.pt``, ``scalars.csv``, ...).
        resume: continue from ``run_dir/checkpoints/last.pt``.
        device: ``cpu`` / ``cuda[:N]``; None = CUDA when available.
    """

    config: TrainConfig
    dataset: str
    run_dir: str
    resume: bool = False
    device: str | None = None

    def describe(self) -> str:
        how = "resume" if self.resume else f"train {self.config.model_name} seed {self.config.loop.seed}"
        return f"{how} in {self.run_dir}"

    def run(self) -> str:
        result = fit(self.config, self.dataset, self.run_dir, resume=self.resume, device=self.device,
                     progress=False)
        return result.summary()


@dataclass(frozen=True)
class DumpStage:
    """Predict every frame of one split of the dataset with a run's checkpoint (resumes: frames
    already in ``out`` are kept).

    Attributes:
        checkpoint: the trained run's ``last.pt``.
        dataset: dataset root (GraspNet layout, the ``realsense`` camera).
        split: the test split dumped.
        out: the dump folder (``scene_XXXX/realsense/NNNN.npy``, N x 17).
        predictor: the predictor's settings (collision filter, decode, top-k).
        threads: torch CPU threads.
    """

    checkpoint: str
    dataset: str
    split: str
    out: str
    predictor: PredictorConfig
    threads: int = 1

    def describe(self) -> str:
        return f"dump {self.split} with {self.checkpoint} into {self.out}"

    def run(self) -> str:
        torch.set_num_threads(self.threads)
        predictor = GraspPredictor.from_checkpoint(self.checkpoint, device=DUMP_DEVICE, config=self.predictor)
        summary = dump_split(predictor, GraspNetDataset(self.dataset), self.out, split=self.split,
                             info={"device": str(predictor.device)}, progress=False)
        return (f"dumped {summary.written} frame(s) to {summary.root} ({summary.skipped} already there, "
                f"{summary.empty} without grasps)")


@dataclass(frozen=True)
class EvalStage:
    """Score one dump on one split and write the report (JSON, and the per-frame arrays beside it).

    Attributes:
        dataset: dataset root (the ground truth).
        dump: the dump folder.
        split: the test split scored.
        out: the report's path (``<split>.json`` or ``<split>_edge.json``).
        settings: the protocol; ``settings.edge_px`` set = edge-only AP.
    """

    dataset: str
    dump: str
    split: str
    out: str
    settings: EvalSettings

    def describe(self) -> str:
        what = "edge-only AP" if self.settings.edge_px is not None else "AP"
        return f"{what} of {self.dump} on {self.split} into {self.out}"

    def run(self) -> str:
        report = evaluate_dump(GraspNetDataset(self.dataset), self.dump, split=self.split,
                               settings=self.settings, progress=False)
        json_path, npz_path = report.save(self.out)
        return f"{format_table(report)}\nwrote {json_path} and {npz_path}"


@contextlib.contextmanager
def _logging_into(out: TextIO) -> Iterator[None]:
    """Within the block, this process's log records (INFO and up) go to ``out`` too."""
    handler = logging.StreamHandler(out)
    handler.setFormatter(logging.Formatter(LOG_FORMAT))
    root = logging.getLogger()
    level = root.level
    root.addHandler(handler)
    root.setLevel(min(level, logging.INFO) if level else logging.INFO)
    try:
        yield
    finally:
        root.removeHandler(handler)
        root.setLevel(level)


def run_stage(stage: Stage, log: Path) -> int:
    """Run ``stage`` in this process, its prints and log records appended to ``log``; the exit code.

    A ``KeyboardInterrupt`` (Ctrl-C, or a training run stopped by a signal, which saved its step) is
    the exit code 128 + its signal, not an exception: the caller decides what an interrupt means.
    """
    with open(log, "a", buffering=1) as out, _logging_into(out):
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            try:
                print(stage.run())
            except KeyboardInterrupt as stop:
                print(f"interrupted: {stop}" if str(stop) else "interrupted")
                return int(getattr(stop, "exit_code", INTERRUPTED_EXIT_CODE))
            except (EdgeGraspError, FileNotFoundError, ValueError) as exc:
                print(f"error: {exc}")
                return NAMED_ERROR_EXIT_CODE
            except Exception:
                traceback.print_exc()
                return UNEXPECTED_ERROR_EXIT_CODE
    return 0


def _run_in_child(stage: Stage, log: str) -> None:
    """The child process's body: its standard output and error (native code's included) into ``log``."""
    with open(log, "a") as out:
        os.dup2(out.fileno(), sys.stdout.fileno())
        os.dup2(out.fileno(), sys.stderr.fileno())
    sys.exit(run_stage(stage, Path(log)))


def child_process_launcher(stage: Stage, log: Path) -> int:
    """Run ``stage`` in a ``spawn`` child process (see :func:`run_stage`); its exit code.

    On Ctrl-C the child is given :data:`CHILD_STOP_TIMEOUT_S` to stop by itself (training finishes its
    step and saves there) before it is killed; then the interrupt goes on up. A child ended by signal N
    gives 128 + N (:func:`edgegrasp.runtime.child.run_in_child`).
    """
    return run_in_child(_run_in_child, (stage, str(log)), name=f"study: {stage.describe()}",
                        stop_timeout_s=CHILD_STOP_TIMEOUT_S)
