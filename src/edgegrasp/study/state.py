"""Where a study keeps its parts and what it has finished: the folder layout, the per-run state file and
the study's error. Both the runner (which writes them) and the tables (which read them) import this
module; neither imports the other's caller.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from edgegrasp.errors import EdgeGraspError
from edgegrasp.utils.atomic import write_text_atomic


class StudyError(EdgeGraspError):
    """A stage of the study failed; the message names the stage and its log."""


@dataclass
class RunState:
    """What is finished for one (variant, seed), persisted in ``state/<run>.json``.

    Attributes:
        train_done: the training run completed its budget.
        train_s: wall time of the training commands, seconds (summed over resumes).
        steps: optimizer steps of the finished run (from its last checkpoint).
        dumped: test splits whose dump completed.
    """

    train_done: bool = False
    train_s: float = 0.0
    steps: int = 0
    dumped: list[str] = field(default_factory=list)

    @classmethod
    def load(cls, path: Path) -> RunState:
        if not path.is_file():
            return cls()
        try:
            data = json.loads(path.read_text())
            return cls(**data)
        except (json.JSONDecodeError, TypeError) as exc:
            raise StudyError(f"{path}: unreadable study state ({exc}); delete it to redo that run") from exc

    def save(self, path: Path) -> None:
        write_text_atomic(path, json.dumps(self.__dict__, indent=1, sort_keys=True) + "\n")


@dataclass(frozen=True)
class StudyPaths:
    """Where one study keeps each of its parts (the layout in :mod:`edgegrasp.study.runner`)."""

    root: Path

    def run(self, name: str) -> Path:
        return self.root / "runs" / name

    def dump(self, name: str) -> Path:
        return self.root / "dumps" / name

    def eval(self, name: str, split: str, edge: bool) -> Path:
        return self.root / "evals" / name / (f"{split}_edge.json" if edge else f"{split}.json")

    def state(self, name: str) -> Path:
        return self.root / "state" / f"{name}.json"

    def log(self, name: str, stage: str) -> Path:
        return self.root / "logs" / f"{name}_{stage}.log"
