"""Run a study: train every (variant, seed), dump it on every test split, score it, write the tables.

Layout of ``STUDY_DIR``::

    study.yaml                 the resolved config (a rerun with another config is refused)
    runs/<variant>_seed<s>/    training run folders (checkpoints, scalars, loss curve)
    dumps/<variant>_seed<s>/   dump folders (every split of the study)
    evals/<variant>_seed<s>/   <split>.json (AP) and <split>_edge.json (edge-only AP)
    state/<variant>_seed<s>.json  which stages finished, training wall time and steps
    logs/<variant>_seed<s>_<stage>.log  what each stage printed and logged
    results.json, tables.md, ap_chart.png

Every stage is a typed call of the library function the command line calls too (:mod:`edgegrasp.study.
stages`), in a child process by default, so that a long study holds no memory between runs and one
crash costs one stage. Each is skipped when its output is complete and resumed when it is not: a
training run continues from its last checkpoint, a dump skips the frames it has, an evaluation JSON is
written atomically. Rerunning a finished study runs nothing and rewrites the same tables.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from edgegrasp.errors import InputError
from edgegrasp.eval.runner import EvalSettings as ScoringSettings
from edgegrasp.models.checkpoint import read_checkpoint
from edgegrasp.runtime.signals import stop_on_signals
from edgegrasp.study.config import StudyConfig, check_dataset
from edgegrasp.study.stages import DumpStage, EvalStage, Launcher, Stage, TrainStage, child_process_launcher
from edgegrasp.study.state import RunState, StudyError, StudyPaths
from edgegrasp.study.tables import collect_results, write_outputs
from edgegrasp.train.checkpoint import LAST
from edgegrasp.train.config import load_train_config
from edgegrasp.train.run import CHECKPOINT_DIR, resolve_run_config
from edgegrasp.utils.atomic import write_text_atomic
from edgegrasp.utils.config import config_from_dict, dump_yaml, load_yaml

INTERRUPTED_EXIT_CODES = (130, 143)
"""Exit codes of a stage stopped by SIGINT / SIGTERM: the study stops as interrupted, not failed."""
LOG_TAIL_LINES = 15
"""Lines of a failed stage's log quoted in the error."""


GROWABLE_KEYS = ("variants", "seeds", "splits")
"""Study keys a rerun may extend (new rows, seeds or columns); finished runs stay valid for them."""


def check_study_dir(cfg: StudyConfig, root: Path) -> None:
    """Write ``study.yaml`` on the first run; refuse a rerun whose config differs from it.

    A rerun may *add* variants, seeds or splits (for example ``small`` first, then ``full`` on the
    same folder): the finished runs were trained and scored exactly as the new ones will be, so the
    study grows and ``study.yaml`` is rewritten. Anything else that differs is refused.

    Raises:
        InputError: the folder holds a study with another config (the message lists the keys).
    """
    saved_path = root / "study.yaml"
    current = cfg.to_dict()
    if saved_path.is_file():
        # through the dataclass: keys a newer version added compare at their defaults
        saved = config_from_dict(StudyConfig, load_yaml(saved_path)).to_dict()
        if saved == current:
            return
        keys = sorted(k for k in set(saved) | set(current) if saved.get(k) != current.get(k))
        grows = all(
            k in GROWABLE_KEYS and set(saved.get(k) or ()) <= set(current.get(k) or ()) for k in keys
        )
        if not grows:
            raise InputError(
                f"{root} holds a study with another config (differs in {keys}); use a new --out "
                f"or restore {saved_path}'s settings (a rerun may only add {list(GROWABLE_KEYS)})"
            )
    root.mkdir(parents=True, exist_ok=True)
    write_text_atomic(saved_path, dump_yaml(current))


def _launch(launcher: Launcher, stage: Stage, log: Path, what: str) -> None:
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "a") as out:
        out.write(f"== {stage.describe()}\n")
    code = launcher(stage, log)
    if code in INTERRUPTED_EXIT_CODES:
        raise KeyboardInterrupt(f"{what} was interrupted (exit {code})")
    if code != 0:
        tail = "\n".join(log.read_text(errors="replace").splitlines()[-LOG_TAIL_LINES:])
        raise StudyError(f"{what} failed (exit {code}); log {log}:\n{tail}")


def _checkpoint_steps(path: Path) -> int:
    return int(read_checkpoint(path)["state"]["step"])


@dataclass
class StudyRunner:
    """Runs the stages of one study in order; each method skips finished work."""

    cfg: StudyConfig
    paths: StudyPaths
    launcher: Launcher = child_process_launcher
    ran: list[str] = field(default_factory=list)
    """Stages this call actually ran (empty on a rerun of a finished study)."""

    def train_stage(self, variant: str, seed: int, name: str) -> TrainStage:
        """A new run of the variant's preset under the study's budget, or the continuation of the run
        already in the folder to that budget."""
        run_dir = self.paths.run(name)
        resume = (run_dir / CHECKPOINT_DIR / LAST).is_file()
        if resume:
            config = resolve_run_config(None, run_dir, True, self.cfg.budget.resume_overrides())
        else:
            config = load_train_config(self.cfg.model_name(variant), self.cfg.budget.train_overrides(seed))
        return TrainStage(config, self.cfg.dataset, str(run_dir), resume=resume, device=self.cfg.device)

    def train(self, variant: str, seed: int, name: str, state: RunState) -> None:
        if state.train_done:
            return
        stage = self.train_stage(variant, seed, name)
        start = time.perf_counter()
        try:
            _launch(self.launcher, stage, self.paths.log(name, "train"), f"training {name}")
        finally:  # an interrupted run keeps the time it spent, for the resumed total
            state.train_s += time.perf_counter() - start
            state.save(self.paths.state(name))
        state.train_done = True
        state.steps = _checkpoint_steps(self.paths.run(name) / CHECKPOINT_DIR / LAST)
        state.save(self.paths.state(name))
        self.ran.append(f"train {name}")

    def dump(self, name: str, split: str, state: RunState) -> None:
        if split in state.dumped:
            return
        ev = self.cfg.eval
        stage = DumpStage(
            checkpoint=str(self.paths.run(name) / CHECKPOINT_DIR / LAST),
            dataset=self.cfg.dataset,
            split=split,
            out=str(self.paths.dump(name)),
            predictor=ev.predictor,
            threads=ev.threads,
        )
        _launch(self.launcher, stage, self.paths.log(name, f"dump_{split}"), f"dump {name} {split}")
        state.dumped.append(split)
        state.save(self.paths.state(name))
        self.ran.append(f"dump {name} {split}")

    def evaluate(self, name: str, split: str, edge: bool) -> None:
        out = self.paths.eval(name, split, edge)
        if _valid_json(out):
            return
        out.parent.mkdir(parents=True, exist_ok=True)
        settings = ScoringSettings(edge_px=self.cfg.eval.edge_px if edge else None)
        stage = EvalStage(self.cfg.dataset, str(self.paths.dump(name)), split, str(out), settings)
        what = f"eval_{split}{'_edge' if edge else ''}"
        _launch(self.launcher, stage, self.paths.log(name, what), f"{what} {name}")
        self.ran.append(f"{what} {name}")


def _valid_json(path: Path) -> bool:
    if not path.is_file():
        return False
    try:
        json.loads(path.read_text())
    except json.JSONDecodeError:
        return False
    return True


def stage_count(cfg: StudyConfig) -> int:
    """Stages a study runs from scratch: per run, train + a dump and 1-2 evaluations per split."""
    per_split = 2 + int(cfg.eval.edge_only)
    return len(cfg.run_names()) * (1 + per_split * len(cfg.splits))


def run_study(
    cfg: StudyConfig,
    out: str | Path,
    *,
    launcher: Launcher = child_process_launcher,
    progress: bool = True,
) -> tuple[Path, list[str]]:
    """Run (or continue) the study in ``out`` and write its tables.

    With the default launcher every stage runs in a ``spawn`` child process, which imports the
    caller's main module again: a script calling this needs ``if __name__ == "__main__":`` (as any
    ``multiprocessing`` program does; the ``edgegrasp`` command has it). ``launcher=run_stage``
    (:mod:`edgegrasp.study.stages`) runs the stages in this process instead.

    Returns:
        (path of tables.md, the stages run by this call — empty when everything was done already).

    Raises:
        InputError: bad dataset folder or a config that differs from the study already in ``out``.
        StudyError: a stage failed (the message quotes its log).
    """
    check_dataset(cfg)
    root = Path(out)
    check_study_dir(cfg, root)
    runner = StudyRunner(cfg, StudyPaths(root), launcher)
    bar = tqdm(total=stage_count(cfg), unit="stage", desc="study", disable=not progress)
    # SIGTERM (a scheduler's or a session's stop) raises in this process as Ctrl-C does, so that the
    # stage in progress stops its child and records the time it spent
    with bar, stop_on_signals("study"):
        for variant, seed, name in cfg.run_names():
            state = RunState.load(runner.paths.state(name))
            bar.set_postfix_str(f"train {name}")
            runner.train(variant, seed, name, state)
            bar.update(1)
            for split in cfg.splits:
                bar.set_postfix_str(f"dump {name} {split}")
                runner.dump(name, split, state)
                bar.update(1)
                for edge in (False, True) if cfg.eval.edge_only else (False,):
                    bar.set_postfix_str(f"eval {name} {split}{' edge' if edge else ''}")
                    runner.evaluate(name, split, edge)
                    bar.update(1)
    results = collect_results(cfg, runner.paths)
    tables = write_outputs(cfg, results, root)
    return tables, runner.ran
