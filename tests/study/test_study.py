"""``edgegrasp study``: config checks, the tables' arithmetic, and a tiny end-to-end study that a rerun
leaves untouched."""

from __future__ import annotations

import json
import pickle
import re
import signal
from dataclasses import replace

import pytest
import yaml

from edgegrasp.cli.main import main
from edgegrasp.errors import ConfigError, InputError
from edgegrasp.eval.runner import EvalSettings
from edgegrasp.study.config import StudyConfig, load_study_config
from edgegrasp.study.runner import run_study, stage_count
from edgegrasp.study.stages import DumpStage, EvalStage, TrainStage, run_stage
from edgegrasp.study.tables import RunResult, Stat, aggregate, paired_margins, render_tables
from edgegrasp.train.config import load_train_config
from edgegrasp.utils.config import apply_overrides, config_from_dict
from helpers.study_files import tiny_study_config
from train.box_graspnet import write_box_dataset

in_process_launcher = run_stage
"""The stages in this process (no interpreter start-up); the library runs each in a child process."""


_cfg = tiny_study_config


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"variants": ["gsnet", "resnet50"]}, "unknown variant"),
        ({"seeds": []}, "seeds is empty"),
        ({"seeds": [0, 0]}, "repeats"),
        ({"splits": ["train"]}, "not test splits"),
        ({"size": "huge"}, "size"),
        ({"budget": {"epochs": 0}}, "epochs"),
        ({"budget": {"overrides": ["optim.lr"]}}, "key=value"),
        ({"dataset": ""}, "dataset is not set"),
        ({"eval": {"edge_px": -1}}, "eval.edge_px must be ≥ 0, got -1"),
        ({"eval": {"threads": 0}}, "eval.threads must be ≥ 1, got 0"),
        ({"eval": {"depth_preference": 0}}, "depth_preference must be in"),
    ],
)
def test_bad_study_configs_name_the_field(tmp_path, change, message):
    with pytest.raises(InputError, match=message):
        _cfg(tmp_path, **change)


def test_study_config_errors_are_config_errors_and_defaults_are_the_named_constants(tmp_path):
    from edgegrasp.eval.edge import EDGE_PX
    from edgegrasp.grasp.collision import COLLISION_THRESH
    from edgegrasp.study.config import BudgetConfig, EvalSettings

    with pytest.raises(ConfigError, match="budget.epochs must be ≥ 1, got 0"):
        BudgetConfig(epochs=0)
    with pytest.raises(ConfigError, match="variants is empty"):
        StudyConfig(dataset=str(tmp_path), variants=())
    assert EvalSettings().edge_px == EDGE_PX and EvalSettings().predictor.collision_thresh == COLLISION_THRESH
    assert EvalSettings(edge_px=0).edge_px == 0  # eval accepts a band of 0 px, so the study does
    off = config_from_dict(EvalSettings, {"collision_thresh": -1})  # an older YAML's "no filter"
    assert off.predictor.collision_thresh is None and off.predictor.depth_preference == 1.0


def test_the_dump_predictor_is_a_predictor_config_and_older_flat_keys_still_mean_it(tmp_path):
    from edgegrasp.study.config import STUDY_PREDICTOR, EvalSettings

    assert EvalSettings().predictor is STUDY_PREDICTOR
    assert STUDY_PREDICTOR.top_k is None and STUDY_PREDICTOR.depth_preference == 1.0
    changed = {"collision_thresh": 0.02, "depth_preference": 0.8}
    flat = _cfg(tmp_path, eval={"edge_px": 10, **changed})
    nested = _cfg(tmp_path, eval={"edge_px": 10, "predictor": changed})
    assert flat == nested and nested.eval.predictor.top_k is None  # a partial predictor: the study's rest
    assert nested.eval.predictor == replace(STUDY_PREDICTOR, collision_thresh=0.02, depth_preference=0.8)
    assert apply_overrides(nested, ["eval.predictor.nms=false"]).eval.predictor.nms is False
    with pytest.raises(InputError, match="collision_thresh"):
        _cfg(tmp_path, eval={"collision_thresh": "high"})
    with pytest.raises(InputError, match="predictor"):
        _cfg(tmp_path, eval={"predictor": 3})


def test_rows_follow_the_paper_and_budget_reaches_train(tmp_path):
    cfg = _cfg(tmp_path, seeds=[3, 4])
    assert [n for _, _, n in cfg.run_names()] == [
        "gsnet_seed3", "gsnet_seed4", "edgegrasp_seed3", "edgegrasp_seed4"
    ]  # fmt: skip
    assert cfg.model_name("gsnet") == "gsnet_tiny"
    train = load_train_config(cfg.model_name("gsnet"), cfg.budget.train_overrides(4))
    assert (train.optim.epochs, train.loop.max_steps_per_epoch, train.loop.seed) == (1, 1, 4)
    assert train.data.val_splits == () and train.model_name == "gsnet_tiny"
    assert stage_count(cfg) == 4 * (1 + 3)  # train + dump, AP and edge AP of one split


def test_stats_and_margins_hand_computed(tmp_path):
    cfg = _cfg(tmp_path, seeds=[0, 1])

    def run(variant, seed, ap):
        metrics = {"AP": ap, "AP0.8": ap + 1, "AP0.4": ap - 1}
        return RunResult(variant, seed, {"test_seen": metrics}, {"test_seen": ap / 2}, 60.0, 5)

    results = [
        run("gsnet", 0, 10.0),
        run("gsnet", 1, 14.0),
        run("edgegrasp", 0, 15.0),
        run("edgegrasp", 1, 17.0),
    ]
    stats = aggregate(results)
    assert stats["gsnet"]["test_seen/AP"] == Stat(12.0, pytest.approx(2.8284271))  # stdev(10, 14) = 2√2
    assert stats["edgegrasp"]["test_seen/edge"].mean == 8.0
    md = render_tables(cfg, results)
    assert "| gsnet | 12.00 ± 2.83 | 13.00 ± 2.83 | 11.00 ± 2.83 | 1.0 min | 5 |" in md
    assert "| edgegrasp | ✓ | ✓ | 16.00 ± 1.41 | +4.00 |" in md  # Table II: 16 - 12
    assert "| edgegrasp | 8.00 ± 0.71 | +2.00 |" in md  # Table III: edge AP 8 vs 6
    assert Stat.of([3.0]).cell() == "3.00"  # one seed: no spread
    # paired, seed by seed: edgegrasp - gsnet = +5 (seed 0), +3 (seed 1): mean +4, stdev sqrt(2)
    assert paired_margins(results, "edgegrasp", "test_seen") == [(0, 5.0), (1, 3.0)]
    assert "| edgegrasp | +4.00 ± 1.41 (2/2 ≥ 0: +5.00, +3.00) |" in md
    assert "| gsnet | +" not in md  # the baseline has no row of margins over itself


def test_paired_margins_pair_by_seed_and_count_the_seeds_below(tmp_path):
    def run(variant, seed, ap):
        metrics = dict.fromkeys(("AP", "AP0.8", "AP0.4"), ap)
        return RunResult(variant, seed, {"test_seen": metrics}, {"test_seen": ap})

    results = [run("gsnet", 2, 9.0), run("edgegrasp", 0, 15.0), run("gsnet", 0, 10.0),
               run("edgegrasp", 2, 7.5), run("edgegrasp", 1, 30.0)]  # fmt: skip
    # seed 1 has no gsnet run: left out, not compared with another seed's baseline
    assert paired_margins(results, "edgegrasp", "test_seen") == [(0, 5.0), (2, -1.5)]
    md = render_tables(_cfg(tmp_path, seeds=[0, 1, 2]), results)
    assert "| edgegrasp | +1.75 ± 4.60 (1/2 ≥ 0: +5.00, -1.50) |" in md  # stdev(5, -1.5) = 6.5/sqrt(2)
    one_seed = [r for r in results if r.seed == 0]
    assert "seed by seed" not in render_tables(_cfg(tmp_path, seeds=[0]), one_seed)


def test_unknown_dataset_and_shipped_config(tmp_path):
    with pytest.raises(InputError, match="study dataset not found"):
        run_study(_cfg(tmp_path / "missing"), tmp_path / "s", progress=False)
    assert main(["study", "small", "--out", str(tmp_path / "s")]) == 2  # the shipped config needs --dataset
    assert main(["study", "nonsense", "--out", str(tmp_path / "s")]) == 2
    cfg = load_study_config(
        __import__("importlib.resources").resources.files("edgegrasp") / "configs/study/full.yaml",
        {"dataset": str(tmp_path)},
    )
    assert len(cfg.variants) == 6 and cfg.variants[0] == "gsnet"


def test_tiny_study_end_to_end_then_rerun_does_nothing(tmp_path):
    dataset = write_box_dataset(tmp_path / "data", frames=2)
    cfg = _cfg(dataset)
    out = tmp_path / "study"
    tables, ran = run_study(cfg, out, launcher=in_process_launcher, progress=False)
    assert len(ran) == stage_count(cfg) == 8
    md = tables.read_text()
    for title in ("Table I", "Table II", "Table III", "## Runs"):
        assert title in md
    assert (out / "ap_chart.png").stat().st_size > 1000
    results = json.loads((out / "results.json").read_text())
    assert [r["steps"] for r in results["runs"]] == [1, 1]
    for run in results["runs"]:
        assert 0.0 <= run["ap"]["test_seen"]["AP"] <= 100.0 and run["train_s"] > 0
        assert run["losses"]["loss"] > 0 and {"score", "width", "view"} <= set(run["losses"])
    assert "## Training losses" in md

    before = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("*") if p.is_file()}
    tables_bytes, chart_bytes = md, (out / "ap_chart.png").read_bytes()
    _, ran_again = run_study(cfg, out, launcher=in_process_launcher, progress=False)
    assert ran_again == []
    assert {p: p.stat().st_mtime_ns for p in before} == before
    assert tables.read_text() == tables_bytes and (out / "ap_chart.png").read_bytes() == chart_bytes

    with pytest.raises(InputError, match="another config"):
        run_study(_cfg(dataset, seeds=[1]), out, launcher=in_process_launcher, progress=False)


def test_a_cuda_study_on_ray_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(InputError, match="device 'cuda' with executor 'ray'"):
        run_study(_cfg(tmp_path, device="cuda"), tmp_path / "s", progress=False, executor="ray")
    assert not (tmp_path / "s").exists()


def test_a_rerun_may_add_rows_and_seeds_but_not_change_the_budget(tmp_path):
    dataset = write_box_dataset(tmp_path / "data", frames=2)
    out = tmp_path / "study"
    first = _cfg(dataset, variants=["gsnet"])
    run_study(first, out, launcher=in_process_launcher, progress=False)
    trained = (out / "runs" / "gsnet_seed0" / "checkpoints" / "last.pt").stat().st_mtime_ns

    grown = _cfg(dataset, variants=["gsnet", "edgegrasp"], seeds=[0, 1])
    tables, ran = run_study(grown, out, launcher=in_process_launcher, progress=False)
    assert sorted(r.split()[1] for r in ran if r.startswith("train")) == [
        "edgegrasp_seed0", "edgegrasp_seed1", "gsnet_seed1",
    ]  # fmt: skip
    assert (out / "runs" / "gsnet_seed0" / "checkpoints" / "last.pt").stat().st_mtime_ns == trained
    assert load_study_config(out / "study.yaml").variants == ("gsnet", "edgegrasp")
    assert "edgegrasp" in tables.read_text()

    with pytest.raises(InputError, match=r"differs in \['budget'\]"):
        run_study(
            _cfg(dataset, variants=["gsnet", "edgegrasp"], seeds=[0, 1], budget={"epochs": 2}),
            out, launcher=in_process_launcher, progress=False,
        )  # fmt: skip
    with pytest.raises(InputError, match="another config"):  # dropping a row is not growing
        run_study(_cfg(dataset, variants=["edgegrasp"], seeds=[0, 1]), out,
                  launcher=in_process_launcher, progress=False)  # fmt: skip


def test_a_study_yaml_written_before_a_key_existed_still_matches(tmp_path):
    dataset = write_box_dataset(tmp_path / "data", frames=2)
    out = tmp_path / "study"
    cfg = _cfg(dataset, variants=["gsnet"])
    calls = []

    def recording(stage, log):
        calls.append(stage)
        return in_process_launcher(stage, log)

    run_study(cfg, out, launcher=recording, progress=False)
    assert all(pickle.loads(pickle.dumps(c)) == c for c in calls)  # what a child process is sent
    (dump,) = [c for c in calls if isinstance(c, DumpStage)]
    assert dump.predictor.depth_preference == 1.0  # the paper's decode for every row
    saved = (out / "study.yaml").read_text()
    assert "depth_preference: 1.0" in saved
    older = re.sub(r"(?m)^ *depth_preference: 1\.0\n", "", saved)  # an older version's file
    (out / "study.yaml").write_text(older)
    _, ran = run_study(cfg, out, launcher=in_process_launcher, progress=False)
    assert ran == []
    before_predictor = yaml.safe_load(saved)  # eval as the file held it before eval.predictor
    before_predictor["eval"] = {"edge_only": True, "edge_px": cfg.eval.edge_px, "collision_thresh": 0.01,
                                "threads": 1, "depth_preference": 1.0}
    (out / "study.yaml").write_text(yaml.safe_dump(before_predictor))
    _, ran = run_study(cfg, out, launcher=in_process_launcher, progress=False)
    assert ran == []


def test_interrupted_training_resumes(tmp_path):
    dataset = write_box_dataset(tmp_path / "data", frames=2)
    cfg = _cfg(dataset, variants=["gsnet"], budget={"epochs": 2, "steps_per_epoch": 1})
    out = tmp_path / "study"
    calls = []

    def flaky(stage, log):
        calls.append(type(stage).__name__)
        if isinstance(stage, TrainStage) and not stage.resume:  # first run: stop after epoch 1
            one_epoch = apply_overrides(stage.config, {"optim": {"epochs": 1}})
            code = in_process_launcher(replace(stage, config=one_epoch), log)
            assert code == 0
            raise KeyboardInterrupt
        return in_process_launcher(stage, log)

    with pytest.raises(KeyboardInterrupt):
        run_study(cfg, out, launcher=flaky, progress=False)
    state = json.loads((out / "state/gsnet_seed0.json").read_text())
    assert not state["train_done"] and state["train_s"] > 0
    _, ran = run_study(cfg, out, launcher=flaky, progress=False)
    assert ran[0] == "train gsnet_seed0"
    results = json.loads((out / "results.json").read_text())
    assert results["runs"][0]["steps"] == 2  # resumed to the full budget, not restarted


def test_interrupted_child_is_waited_for_and_stops_the_study(tmp_path, monkeypatch):
    """Ctrl-C while a stage runs: the child gets SIGINT and time to save; exit 130/143 is an interrupt."""
    import signal

    from edgegrasp.study import runner, stages

    sent, joins = [], []

    class Child:
        pid, exitcode = 4242, None

        def __init__(self, *a, **k):
            self.alive = False

        def start(self):
            self.alive = True

        def join(self, timeout=None):
            joins.append(timeout)
            if len(joins) == 1:
                raise KeyboardInterrupt
            self.alive, self.exitcode = False, 130

        def is_alive(self):
            return self.alive

        def kill(self):
            raise AssertionError("the child stopped by itself; it must not be killed")

    class Context:
        Process = Child

    from edgegrasp.runtime import child

    monkeypatch.setattr(child, "SPAWN", Context)
    monkeypatch.setattr(child.os, "kill", lambda pid, sig: sent.append((pid, sig)))
    stage = EvalStage("data", "dump", "test_seen", str(tmp_path / "r.json"), EvalSettings())
    with pytest.raises(KeyboardInterrupt):
        stages.child_process_launcher(stage, tmp_path / "log")
    assert sent == [(4242, signal.SIGINT)] and joins == [None, stages.CHILD_STOP_TIMEOUT_S]
    with pytest.raises(KeyboardInterrupt, match="interrupted"):
        runner._launch(lambda stage, log: 143, stage, tmp_path / "l2", "training x")


def test_a_stage_in_a_child_process_writes_its_log_and_exit_code(tmp_path):
    """The real child: a fresh interpreter runs the typed stage; a named error is exit 2, in the log."""
    from edgegrasp.study.stages import child_process_launcher

    log = tmp_path / "eval.log"
    stage = EvalStage(str(tmp_path), str(tmp_path / "no_dump"), "test_seen", str(tmp_path / "r.json"),
                      EvalSettings())
    assert child_process_launcher(stage, log) == 2
    assert "error: dump folder not found" in log.read_text()
    assert run_stage(stage, tmp_path / "inline.log") == 2  # the same in this process
    assert (tmp_path / "inline.log").read_text() == log.read_text()


def test_typed_budget_gives_the_config_the_command_line_gave(tmp_path):
    """Before, the study passed the budget to ``edgegrasp train`` as text; the typed overrides give the
    same TrainConfig, for a new run and for a resumed one."""
    cfg = _cfg(tmp_path, budget={"epochs": 3, "steps_per_epoch": 6, "max_train_frames": 9,
                                 "overrides": ["optim.lr=5e-4", "loop.seed=7"]})
    text = ["optim.epochs=3", "loop.max_steps_per_epoch=6", "data.max_train_frames=9", "loop.seed=2",
            "data.val_splits=[]", "optim.lr=5e-4", "loop.seed=7"]
    typed = load_train_config("gsnet_tiny", cfg.budget.train_overrides(2))
    assert typed == load_train_config("gsnet_tiny", text) and typed.loop.seed == 7
    stored = load_train_config("gsnet_tiny")
    assert apply_overrides(stored, cfg.budget.resume_overrides()) == apply_overrides(
        stored, ["optim.epochs=3", "loop.max_steps_per_epoch=6"]
    )


def test_last_epoch_losses_reads_the_last_epoch_and_skips_a_torn_line(tmp_path):
    from edgegrasp.study.tables import last_epoch_losses

    csv_path = tmp_path / "scalars.csv"
    csv_path.write_text(
        "step,epoch,tag,value\n"
        "1,0,train/loss,9.0\n"
        "2,0,epoch/loss,2.0\n2,0,epoch/score,0.5\n"
        "4,1,epoch/loss,1.5\n4,1,epoch/score,0.25\n"
        "4,1,epoch/width,0.1"  # no newline, no further fields: written while the run was killed
        "\n5,1,epoch/view,"
    )
    assert last_epoch_losses(csv_path) == {"loss": 1.5, "score": 0.25, "width": 0.1}
    assert last_epoch_losses(tmp_path / "missing.csv") == {}


def test_sigterm_stops_the_study_and_keeps_the_time_of_the_stage_in_progress(tmp_path):
    import os
    import signal
    import time

    from edgegrasp.study.state import RunState

    dataset = write_box_dataset(tmp_path / "data", frames=2)
    cfg = _cfg(dataset, variants=["gsnet"])
    out = tmp_path / "study"

    def stopped(args, log):
        time.sleep(0.05)
        os.kill(os.getpid(), signal.SIGTERM)  # what a session's end sends
        time.sleep(1.0)  # the handler raises here
        raise AssertionError("SIGTERM did not interrupt the stage")

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
        run_study(cfg, out, launcher=stopped, progress=False)
    assert signal.getsignal(signal.SIGTERM) is before  # restored
    state = RunState.load(out / "state" / "gsnet_seed0.json")
    assert not state.train_done and state.train_s >= 0.05


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_the_study_command_exits_with_its_stop_signal_code(tmp_path, monkeypatch, capsys, signum):
    """Ctrl-C exits 130 and SIGTERM 143, as every other command does."""
    import edgegrasp.study as study
    from edgegrasp.runtime import Interrupted

    def stopped(*args, **kwargs):
        raise Interrupted(signum)

    monkeypatch.setattr(study, "run_study", stopped)
    assert main(["study", "small", "--dataset", str(tmp_path), "--out", str(tmp_path / "s")]) == 128 + signum
    assert "interrupted; continue with" in capsys.readouterr().out
