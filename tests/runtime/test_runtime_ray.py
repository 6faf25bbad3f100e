"""The Ray backend of ``run_items`` on a local Ray instance (2 CPUs, started here, shut down after): the
same results and errors as the local backend; a tiny synth byte-identical to one made locally; the
``--executor ray`` of ``graspness``, ``dump``, ``eval`` and ``simgrasp`` writing what the local executor
writes; a tiny study whose runs are Ray tasks writing the local study's files. Skipped without Ray
(``pip install 'edgegrasp[ray]'``)."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import pytest

from edgegrasp.runtime import ItemError, ItemErrors, PerProcess, run_items
from helpers.local_ray import local_ray_instance
from helpers.runtime_jobs import Offset, fail_at, failing_stage, square
from helpers.study_files import no_times, study_files, tiny_study_config

ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'edgegrasp[ray]')")

MAT_HEADER = 116
""".mat files start with a text header holding their creation time."""


@pytest.fixture(scope="module")
def local_ray():
    with local_ray_instance():
        yield


def test_ray_gives_the_local_results_in_item_order(local_ray):
    seen = []
    assert run_items(square, range(7), executor="ray", on_result=lambda i, r: seen.append(i)) == [
        x * x for x in range(7)]
    assert sorted(seen) == list(range(7))
    results = run_items(PerProcess(partial(Offset, 10)), range(6), executor="ray")
    assert [r for _, r in results] == [10, 11, 12, 13, 14, 15]
    assert len({p for p, _ in results}) <= 2  # built once per Ray worker process (2 CPUs)


def test_ray_errors_are_the_local_errors(local_ray, tmp_path):
    errors = ItemErrors(traceback_dir=tmp_path)
    with pytest.raises(ItemError, match=r"^scene 0001: ZeroDivisionError: boom at 1 \(traceback in "):
        run_items(partial(fail_at, 1), range(8), label=lambda x: f"scene {x:04d}", errors=errors,
                  executor="ray")
    with pytest.raises(ZeroDivisionError) as failed:
        run_items(partial(fail_at, 2), range(4), executor="ray")
    assert str(failed.value) == "boom at 2"


def _files(root: Path, under: str | None = None) -> dict[str, bytes]:
    """Every dataset file (not the run's own records in .synth/: timings), .mat after its header."""
    out = {}
    for p in sorted((root / under if under else root).rglob("*")):
        rel = p.relative_to(root)
        if p.is_file() and rel.parts[0] != ".synth":
            data = p.read_bytes()
            out[str(rel)] = data[MAT_HEADER:] if p.suffix == ".mat" else data
    return out


@pytest.fixture(scope="module")
def two_synths(local_ray, tmp_path_factory):
    """A one-scene tiny dataset made by the local backend and the same made on Ray."""
    from edgegrasp.synth.pipeline import run_synth
    from edgegrasp.synth.presets import get_preset

    root = tmp_path_factory.mktemp("ray_synth")
    config = get_preset("tiny").with_overrides(scenes=1, views=1, resolution=(160, 90), points_per_object=16)
    local = run_synth(root / "local", config, progress=False)
    on_ray = run_synth(root / "ray", config, progress=False, executor="ray")
    return root, local, on_ray


def test_synth_on_ray_is_byte_identical_to_local(two_synths):
    root, local, on_ray = two_synths
    assert (on_ray.objects_made, on_ray.scenes_made) == (local.objects_made, local.scenes_made) != (0, 0)
    a, b = _files(root / "local"), _files(root / "ray")
    assert len(a) > 10 and a.keys() == b.keys()
    assert [k for k in a if a[k] != b[k]] == []


def test_graspness_and_eval_on_ray_equal_local(two_synths):
    from edgegrasp.data.graspnet import GraspNetDataset
    from edgegrasp.eval.runner import evaluate_dump
    from edgegrasp.labels.graspness import generate_graspness
    from edgegrasp.predict.dump import dump_split
    from edgegrasp.predict.predictor import GraspPredictor

    root = two_synths[0]
    local, on_ray = GraspNetDataset(root / "local"), GraspNetDataset(root / "ray")
    scenes = local.scenes_on_disk()
    generate_graspness(local, scenes, progress=False)
    generate_graspness(on_ray, scenes, progress=False, executor="ray")
    a, b = _files(root / "local", "graspness"), _files(root / "ray", "graspness")
    assert a and a.keys() == b.keys() and [k for k in a if a[k] != b[k]] == []

    dump = root / "dump"
    dump_split(GraspPredictor.from_checkpoint(), local, dump, split="all", progress=False)
    here = evaluate_dump(local, dump, "all", progress=False)
    there = evaluate_dump(local, dump, "all", progress=False, executor="ray")
    assert len(here.frames) == len(local.ann_ids(scenes[0])) * len(scenes) and here.frames[0].status == "ok"
    assert [f.precision.tolist() for f in here.frames] == [f.precision.tolist() for f in there.frames]
    assert here.summary() == there.summary()


# ------------------------------------------------------------------------------- the CLI's --executor ray
def _both(command: str, *argv: str) -> None:
    """``edgegrasp COMMAND ARGV --executor local`` and ``... --executor ray``, ``{}`` in ARGV replaced by
    ``local`` / ``ray``: both succeed."""
    from edgegrasp.cli.main import main

    for executor in ("local", "ray"):
        assert main([command, *(a.replace("{}", executor) for a in argv), "--executor", executor]) == 0


def test_graspness_cli_on_ray_writes_the_local_files(two_synths):
    import shutil

    root = two_synths[0]
    for made in ("local", "ray"):  # made again from nothing (an earlier test may have cached them)
        shutil.rmtree(root / made / "graspness", ignore_errors=True)
    _both("graspness", "--dataset", str(root / "{}"), "--split", "all", "--no-progress")
    a, b = _files(root / "local", "graspness"), _files(root / "ray", "graspness")
    assert a and a.keys() == b.keys() and [k for k in a if a[k] != b[k]] == []


def test_dump_and_eval_cli_on_ray_equal_local(two_synths):
    import json

    root = two_synths[0]
    data = str(root / "local")
    _both("dump", "--dataset", data, "--split", "all", "--out", str(root / "dump_{}"), "--no-progress")
    a, b = _files(root / "dump_local"), _files(root / "dump_ray")
    assert any(k.endswith(".npy") for k in a) and a.keys() == b.keys()
    assert [k for k in a if a[k] != b[k]] == []  # the frames and dump_info.json, byte for byte

    _both("eval", "--dataset", data, "--dump", str(root / "dump_local"), "--split", "all",
          "--out", str(root / "eval_{}.json"), "--no-progress")
    here, there = (json.loads((root / f"eval_{e}.json").read_text()) for e in ("local", "ray"))
    assert here["summary"]["all"]["AP"] == there["summary"]["all"]["AP"] > 0
    assert no_times(here) == no_times(there)


def test_simgrasp_cli_on_ray_equals_local(two_synths):
    import json

    pytest.importorskip("pybullet")
    from edgegrasp.data.graspnet import GraspNetDataset

    root = two_synths[0]
    scene = GraspNetDataset(root / "local").scenes_on_disk()[0]
    _both("simgrasp", "--dataset", str(root / "local"), "--scenes", str(scene), "--predictor", "oracle",
          "--no-images", "--no-progress", "--out", str(root / "sim_{}"))
    here, there = (json.loads((root / f"sim_{e}" / "report.json").read_text()) for e in ("local", "ray"))
    assert here["scenes"][0]["attempts"] and no_times(here) == no_times(there)


def test_tiny_study_on_ray_writes_the_local_tables(local_ray, tmp_path):
    """``run_study(executor="ray")``: every run (its train -> dump -> eval) one Ray task, the two in
    parallel; the study folder the local path writes (tables, chart, results, reports, dumps,
    checkpoints, state files), finished runs not sent again, a failing run named."""
    from edgegrasp.study.runner import run_study, stage_count
    from edgegrasp.study.stages import run_stage
    from edgegrasp.study.state import StudyError
    from train.box_graspnet import write_box_dataset

    cfg = tiny_study_config(write_box_dataset(tmp_path / "data", frames=2))
    local, on_ray = tmp_path / "local", tmp_path / "ray"
    run_study(cfg, local, launcher=run_stage, progress=False)  # the stages in the process of the run
    _, ran = run_study(cfg, on_ray, launcher=run_stage, progress=False, executor="ray")
    assert len(ran) == stage_count(cfg)
    a, b = study_files(local), study_files(on_ray)
    assert any(k.endswith(".npy") for k in a) and "tables.md" in a and a.keys() == b.keys()
    assert [k for k in a if a[k] != b[k]] == []
    assert run_study(cfg, on_ray, launcher=run_stage, progress=False, executor="ray")[1] == []
    with pytest.raises(StudyError, match=r"^training (gsnet|edgegrasp)_seed0 failed \(exit 1\); log .*"
                                         r"\n== train .*\nthis stage fails"):
        run_study(cfg, tmp_path / "failing", launcher=failing_stage, progress=False, executor="ray")


def test_sigterm_stops_a_job_whose_run_items_joined_ray_with_exit_143(local_ray, tmp_path):
    """``ray.init`` inside ``run_items`` puts a native SIGTERM handler in (a stack and exit 134); the job's
    handler is put back, so that SIGTERM stops the job as locally: tasks cancelled, exit 143."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    helpers = Path(__file__).resolve().parents[1] / "helpers"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(helpers.parent), *sys.path])}
    proc = subprocess.Popen([sys.executable, str(helpers / "runtime_stop.py"), str(tmp_path), "1", "ray"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 90
    while time.time() < deadline and len(list(tmp_path.glob("*.pid"))) < 2 and proc.poll() is None:
        time.sleep(0.1)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 143, stderr
    assert "Traceback" not in stderr and "SIGTERM received" not in stderr
    assert json.loads((tmp_path / "stopped.json").read_text())["signal"] == signal.SIGTERM


def test_a_ray_address_without_executor_ray_is_refused(tmp_path, capsys):
    from edgegrasp.cli.main import main

    assert main(["eval", "--dataset", str(tmp_path), "--dump", str(tmp_path), "--ray-address", "auto"]) == 2
    assert "--ray-address auto needs --executor ray" in capsys.readouterr().err
