"""``edgegrasp simgrasp`` end to end on a tiny synthetic dataset, resuming, ordered grasping and bad input."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from edgegrasp.cli.main import main
from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.sim.episode import EpisodeConfig, run_episode
from edgegrasp.sim.errors import MissingModelsError, TargetNotInSceneError
from edgegrasp.sim.runner import parse_order, resolve_targets
from edgegrasp.sim.world import SimWorld, WorldConfig, load_scene_spec

pytest.importorskip("pybullet")

TABLE_HEADER = "| Scene | Number of objects | Attempt | SR | CR |"


def _scene(root) -> int:
    return GraspNetDataset(root).scene_ids("test_seen")[0]


def _run(root, out, *extra) -> int:
    return main(
        [
            "simgrasp",
            "--dataset",
            str(root),
            "--split",
            "test_seen",
            "--out",
            str(out),
            "--no-progress",
            *extra,
        ]
    )


def test_oracle_clutter_removal_end_to_end_and_resume(sim_dataset, tmp_path):
    out = tmp_path / "oracle"
    assert _run(sim_dataset, out, "--predictor", "oracle") == 0
    report = (out / "report.md").read_text()
    assert TABLE_HEADER in report and "**Average**" in report
    data = json.loads((out / "report.json").read_text())
    scene = data["scenes"][0]
    assert scene["mode"] == "clutter" and len(scene["attempts"]) >= 1
    assert data["summary"]["pooled_sr"] >= 0.5, data["summary"]  # the upper bound grasps most objects
    assert (out / "contact_sheet.png").is_file()
    assert all((out / a["image"]).is_file() for a in scene["attempts"])
    scene_json = out / "scenes" / f"scene_{scene['scene_id']:04d}.json"
    before = scene_json.stat().st_mtime_ns
    assert _run(sim_dataset, out, "--predictor", "oracle") == 0  # resumed: the scene is not rerun
    assert scene_json.stat().st_mtime_ns == before
    assert json.loads((out / "report.json").read_text())["summary"] == data["summary"]
    assert _run(sim_dataset, out, "--predictor", "oracle", "--seed", "1") == 2  # other settings: refused


def test_random_is_deterministic(sim_dataset, tmp_path):
    runs = []
    for name in ("a", "b"):
        assert _run(sim_dataset, tmp_path / name, "--predictor", "random", "--no-images") == 0
        runs.append(json.loads((tmp_path / name / "report.json").read_text())["scenes"])
    strip = [[{k: v for k, v in a.items() if not k.endswith("_s")} for a in s[0]["attempts"]] for s in runs]
    assert strip[0] == strip[1]


def test_ordered_grasping(sim_dataset, tmp_path):
    out = tmp_path / "ordered"
    assert _run(sim_dataset, out, "--predictor", "oracle", "--order", "random", "--no-images") == 0
    scene = json.loads((out / "report.json").read_text())["scenes"][0]
    assert scene["mode"] == "ordered"
    assert sorted(scene["targets"]) == sorted(scene["object_ids"])
    assert all(a["target"] in scene["targets"] for a in scene["attempts"])
    assert "Table V" in (out / "report.md").read_text()


def test_target_not_in_scene(sim_dataset, tmp_path, capsys):
    assert _run(sim_dataset, tmp_path / "x", "--predictor", "oracle", "--order", "87") == 2
    assert "not an object of scene" in capsys.readouterr().err
    spec = load_scene_spec(GraspNetDataset(sim_dataset), _scene(sim_dataset))
    with pytest.raises(TargetNotInSceneError, match="no_such_object"):
        resolve_targets(("no_such_object",), spec, 0)
    name = spec.names[spec.object_ids[0]]
    assert resolve_targets((name.upper(),), spec, 0) == (spec.object_ids[0],)
    with pytest.raises(ValueError, match="random"):
        parse_order("random,3")


def test_dataset_without_models(sim_dataset, tmp_path, capsys):
    root = tmp_path / "no_models"
    shutil.copytree(sim_dataset, root, ignore=shutil.ignore_patterns("models", ".synth"))
    assert _run(root, tmp_path / "out", "--predictor", "oracle") == 2
    assert "no models folder" in capsys.readouterr().err
    with pytest.raises(MissingModelsError):
        load_scene_spec(GraspNetDataset(root), _scene(root))


class _Fixed:
    """A predictor that always returns the same grasps (camera frame)."""

    name = "fixed"

    def __init__(self, make):
        self.make = make

    def predict(self, observation, rng):
        return self.make(observation)


def _world(root, tmp_path) -> SimWorld:
    spec = load_scene_spec(GraspNetDataset(root), _scene(root))
    return SimWorld(spec, WorldConfig(), tmp_path / "cache")


def test_no_grasp_is_a_recorded_failure(sim_dataset, tmp_path):
    with _world(sim_dataset, tmp_path) as world:
        result = run_episode(world, _Fixed(lambda obs: GraspSet.empty()), EpisodeConfig(), seed=0)
    assert [a.reason for a in result.attempts] == ["no_grasp"]
    assert result.success_rate == 0.0 and result.completion_rate == 0.0


def test_grasp_starting_inside_an_object_is_a_recorded_failure(sim_dataset, tmp_path):
    def inside(obs):
        obj_id = sorted(obs.object_poses)[0]
        centre_world = (obs.camera_pose @ obs.object_poses[obj_id])[:3, 3]
        down = np.stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], axis=1)
        depth, pregrasp = 0.02, WorldConfig().gripper.pregrasp_distance
        t_world = centre_world - depth * down[:, 0] + pregrasp * down[:, 0]  # pre-grasp tips at the centre
        array = np.zeros((1, 17))
        array[0, 0], array[0, 1], array[0, 2], array[0, 3] = 1.0, 0.0, 0.02, depth
        array[0, 4:13] = down.reshape(9)
        array[0, 13:16] = t_world
        world_to_cam = np.linalg.inv(obs.camera_pose)
        return GraspSet.from_array(array).transformed(world_to_cam)

    with _world(sim_dataset, tmp_path) as world:
        result = run_episode(world, _Fixed(inside), EpisodeConfig(max_consecutive_failures=1), seed=0)
    assert [a.reason for a in result.attempts] == ["collided"]
    assert result.attempts[0].grasp is not None


@pytest.mark.slow
def test_shipped_checkpoint_end_to_end(sim_dataset, tmp_path):
    out = tmp_path / "model"
    assert _run(sim_dataset, out, "--threads", "1", "--no-images") == 0
    data = json.loads((out / "report.json").read_text())
    assert data["settings"]["predictor"].startswith("model")
    assert len(data["scenes"][0]["attempts"]) >= 1


@pytest.mark.parametrize("where", ["file", "under a file", "read-only"])
def test_an_out_that_cannot_be_written_is_a_named_error_before_any_work(tmp_path, capsys, monkeypatch, where):
    from helpers.outputs import read_only_folder

    blocker, locked = tmp_path / "blocker", tmp_path / "locked"
    blocker.write_text("a file")
    out = {"file": blocker, "under a file": blocker / "out"}.get(where)
    if out is None:
        out = read_only_folder(locked, monkeypatch) / "out"
    try:
        assert _run(tmp_path / "no_dataset", out, "--predictor", "oracle") == 2
    finally:
        if locked.exists():
            locked.chmod(0o755)
    err = capsys.readouterr().err
    assert "--out" in err and "Traceback" not in err
    assert ("not writable" in err) == (where == "read-only")
    assert blocker.read_text() == "a file"


def test_a_flat_mesh_without_synth_decomposition_is_a_named_error(tmp_path):
    from types import SimpleNamespace

    import trimesh

    from edgegrasp.sim.world import collision_file
    from edgegrasp.synth.vhacd import PhysicsShapeError

    flat = tmp_path / "textured.obj"  # a 10 cm square, 0.4 mm thick: V-HACD asks for ~20 GB
    trimesh.creation.box((0.1, 0.1, 0.0004)).export(flat)
    spec = SimpleNamespace(vhacd_dir=tmp_path / "none", model_files={7: flat})
    with pytest.raises(PhysicsShapeError, match=r"object 007 .*V-HACD"):
        collision_file(spec, 7, tmp_path / "cache", 100_000)
    box = tmp_path / "box.obj"
    trimesh.creation.box((0.05, 0.04, 0.03)).export(box)
    spec = SimpleNamespace(vhacd_dir=tmp_path / "none", model_files={8: box})
    assert collision_file(spec, 8, tmp_path / "cache", 100_000) == tmp_path / "cache" / "008_vhacd.obj"
