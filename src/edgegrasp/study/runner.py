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
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from edgegrasp.errors import InputError
from edgegrasp.eval.runner import EvalSettings as ScoringSettings
from edgegrasp.models.checkpoint import read_checkpoint
from edgegrasp.runtime.items import Executor, ItemErrors, Progress, run_items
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

    def run_chain(self, variant: str, seed: int, name: str) -> Iterator[str]:
        """Run one (variant, seed): train, then per split its dump and evaluation(s), in this order.

        A generator: it yields what it does next (``"dump gsnet_seed0 test_seen"``) before each stage,
        so that a caller can show it; iterating it to the end runs the whole chain.
        """
        state = RunState.load(self.paths.state(name))
        yield f"train {name}"
        self.train(variant, seed, name, state)
        for split in self.cfg.splits:
            yield f"dump {name} {split}"
            self.dump(name, split, state)
            for edge in _edge_modes(self.cfg):
                yield f"eval {name} {split}{' edge' if edge else ''}"
                self.evaluate(name, split, edge)

    def finished(self, name: str) -> bool:
        """Whether every stage of the run is done (its state file says so and its reports are read)."""
        state = RunState.load(self.paths.state(name))
        return state.train_done and all(
            split in state.dumped
            and all(_valid_json(self.paths.eval(name, split, e)) for e in _edge_modes(self.cfg))
            for split in self.cfg.splits
        )


@dataclass(frozen=True)
class StudyRun:
    """One (variant, seed) of a study as one work item of :func:`~edgegrasp.runtime.run_items` (a Ray
    task with ``executor="ray"``): ``run((variant, seed, name))`` runs its chain where the item runs,
    with the stages, state file and logs of the local path, and returns the stages it ran."""

    cfg: StudyConfig
    root: str
    launcher: Launcher = child_process_launcher

    def __call__(self, run: tuple[str, int, str]) -> list[str]:
        runner = StudyRunner(self.cfg, StudyPaths(Path(self.root)), self.launcher)
        for _ in runner.run_chain(*run):
            pass
        return runner.ran


def _valid_json(path: Path) -> bool:
    if not path.is_file():
        return False
    try:
        json.loads(path.read_text())
    except json.JSONDecodeError:
        return False
    return True


def _edge_modes(cfg: StudyConfig) -> tuple[bool, ...]:
    """The evaluations of each split, by their ``edge`` flag: the full AP, and with ``eval.edge_only``
    the edge-only AP (Table III)."""
    return (False, True) if cfg.eval.edge_only else (False,)


def stage_count(cfg: StudyConfig) -> int:
    """Stages a study runs from scratch: per run, train + a dump and 1-2 evaluations per split."""
    per_split = 1 + len(_edge_modes(cfg))
    return len(cfg.run_names()) * (1 + per_split * len(cfg.splits))


def run_study(
    cfg: StudyConfig,
    out: str | Path,
    *,
    launcher: Launcher = child_process_launcher,
    progress: bool = True,
    executor: str | Executor = "local",
) -> tuple[Path, list[str]]:
    """Run (or continue) the study in ``out`` and write its tables.

    With the default launcher every stage runs in a ``spawn`` child process, which imports the
    caller's main module again: a script calling this needs ``if __name__ == "__main__":`` (as any
    ``multiprocessing`` program does; the ``edgegrasp`` command has it). ``launcher=run_stage``
    (:mod:`edgegrasp.study.stages`) runs the stages in this process instead.

    With ``executor="ray"`` (or an :class:`~edgegrasp.runtime.Executor` naming a cluster) every run
    (variant x seed: its train -> dump -> eval chain, in order, each stage through ``launcher``) is one
    Ray task, the runs in parallel on the cluster (:class:`StudyRun`); runs already finished are not
    sent. The tasks write the files the local path writes (the study folder must be on a filesystem
    every node sees); this process writes ``study.yaml`` and, once every run is done, the tables.

    Returns:
        (path of tables.md, the stages run by this call — empty when everything was done already).

    Raises:
        InputError: bad dataset folder, a config that differs from the study already in ``out``, a CUDA
            device with executor ``ray`` (a run's task gets no GPU).
        StudyError: a stage failed (the message quotes its log).
    """
    executor = Executor.of(executor)
    if executor.kind == "ray" and (cfg.device or "").startswith("cuda"):
        raise InputError(f"study device {cfg.device!r} with executor 'ray': a run's Ray task asks for one "
                         "CPU and no GPU, so its training runs on the CPU (device: null or cpu)")
    check_dataset(cfg)
    root = Path(out)
    check_study_dir(cfg, root)
    runner = StudyRunner(cfg, StudyPaths(root), launcher)
    if executor.kind == "local":
        _run_here(runner, progress)
    else:
        runner.ran = _run_as_tasks(runner, progress, executor)
    results = collect_results(cfg, runner.paths)
    tables = write_outputs(cfg, results, root)
    return tables, runner.ran


def _run_here(runner: StudyRunner, progress: bool) -> None:
    """The local path: every run's stages one after the other in this process's launcher."""
    bar = tqdm(total=stage_count(runner.cfg), unit="stage", desc="study", disable=not progress)
    # SIGTERM (a scheduler's or a session's stop) raises in this process as Ctrl-C does, so that the
    # stage in progress stops its child and records the time it spent
    with bar, stop_on_signals("study"):
        for variant, seed, name in runner.cfg.run_names():
            for i, step in enumerate(runner.run_chain(variant, seed, name)):
                if i:
                    bar.update(1)
                bar.set_postfix_str(step)
            bar.update(1)


def _run_as_tasks(runner: StudyRunner, progress: bool, executor: Executor) -> list[str]:
    """Every unfinished run as one work item of ``executor`` (Ray: one task each); the stages run, in
    the study's order. A stage's failure is its :class:`StudyError` (naming the run, quoting its log);
    Ctrl-C or SIGTERM cancels the runs not finished (their stages resume on the next call)."""
    errors = ItemErrors(traceback_dir=runner.paths.root / "logs", resume_hint="; rerun the study to resume")
    per_run = run_items(
        StudyRun(runner.cfg, str(runner.paths.root), runner.launcher),
        runner.cfg.run_names(),
        label=lambda run: run[2],
        progress=Progress("study", unit="run", enabled=progress, postfix=lambda ran: ran[-1] if ran else ""),
        done=lambda run: runner.finished(run[2]),
        errors=errors,
        executor=executor,
    )
    return [stage for ran in per_run for stage in ran]
