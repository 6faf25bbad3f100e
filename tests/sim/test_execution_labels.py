"""Execution labels: a tried grasp leaves the scene as it was; a labelling run writes per-scene labels and
plays the same episode as a run without; a fitted stability model reaches the episode's choice."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from edgegrasp.cli.main import main
from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import InputError
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.stability import STABILITY_FEATURES, StabilityModel
from edgegrasp.sim.episode import EpisodeConfig, choose_grasp
from edgegrasp.sim.execution_labels import LABELS_DIR, ExecutionLabels, labels_file
from edgegrasp.sim.predictors import OraclePredictor
from edgegrasp.sim.world import Observation, SimWorld, WorldConfig, load_scene_spec

pytest.importorskip("pybullet")

REPO = Path(__file__).resolve().parents[2]
REASONS = {"success", "collided", "empty", "slipped", "missed"}


def _run(root, out, *extra, predictor="oracle") -> int:
    return main(["simgrasp", "--dataset", str(root), "--split", "test_seen", "--out", str(out),
                 "--no-progress", "--no-images", "--predictor", predictor, *extra])


def test_try_grasp_puts_the_scene_back(sim_dataset, tmp_path):
    dataset = GraspNetDataset(sim_dataset)
    spec = load_scene_spec(dataset, dataset.scene_ids("test_seen")[0])
    with SimWorld(spec, WorldConfig(), tmp_path / "cache") as world:
        rng = np.random.default_rng(0)
        observation = world.observe(rng)
        grasps = OraclePredictor(dataset).predict(observation, rng)
        before = {i: world.pose(i) for i in world.object_ids}
        outcomes = [world.try_grasp(grasps[k : k + 1]).reason for k in range(min(3, len(grasps)))]
        assert outcomes and set(outcomes) <= REASONS
        assert world.object_ids == tuple(before)  # nothing taken out
        for i, pose in before.items():
            np.testing.assert_allclose(world.pose(i), pose, atol=1e-6)
        # what the try said is what the grasp does when executed for real from the same state
        executed, _ = world.execute(grasps[:1])
        assert executed.reason == outcomes[0]


def test_labelling_run_writes_labels_and_plays_the_same_episode(sim_dataset, tmp_path):
    plain, labelled = tmp_path / "plain", tmp_path / "labelled"
    assert _run(sim_dataset, plain) == 0
    assert _run(sim_dataset, labelled, "--label-candidates", "3") == 0
    files = sorted((labelled / LABELS_DIR).glob("scene_*.npz"))
    assert len(files) == 1
    with np.load(files[0]) as d:
        assert d["features"].shape == (len(d["reasons"]), len(STABILITY_FEATURES)) and len(d["reasons"]) > 0
        assert set(d["reasons"]) <= REASONS
        assert tuple(d["feature_names"]) == STABILITY_FEATURES
        assert d["grasps"].shape == (len(d["reasons"]), 17)
        attempts = d["attempt"]
        assert (np.bincount(attempts) <= 3).all() and np.isfinite(d["features"]).all()
    runs = [json.loads((o / "report.json").read_text())["scenes"][0]["attempts"] for o in (plain, labelled)]
    # the same episode: pybullet's restore is exact to its solver's warm start only, so the scene after a
    # labelled attempt may differ by a fraction of a millimetre (5e-5 m measured), never by a grasp
    assert [a["reason"] for a in runs[0]] == [a["reason"] for a in runs[1]]
    np.testing.assert_allclose([a["grasp"] for a in runs[0]], [a["grasp"] for a in runs[1]], atol=1e-3)


def test_fitted_model_reaches_the_episode(sim_dataset, tmp_path):
    # labels in the run's format, three scenes of them (a tiny scene's oracle lifts nearly everything)
    labelled = tmp_path / "labelled"
    rng = np.random.default_rng(0)
    for scene in range(3):
        labels = ExecutionLabels()
        for k in range(40):
            x = rng.normal(size=len(STABILITY_FEATURES))
            labels.features.append(x)
            labels.reasons.append("success" if x[0] + 0.3 * rng.normal() > 0 else "slipped")
            labels.attempt.append(k // 8)
            labels.position.append(k % 8)
            labels.grasps.append(np.zeros(17))
        labels.save(labels_file(labelled, scene))
    model = tmp_path / "stability.json"
    fit = subprocess.run([sys.executable, str(REPO / "scripts" / "fit_stability.py"), str(labelled), "--out",
                          str(model), "--folds", "3"], capture_output=True, text=True)
    assert fit.returncode == 0, fit.stderr
    report = json.loads(model.with_suffix(".report.json").read_text())
    assert report["labels"] == 120 and report["cross_validation"]["auc_stability"] > 0.8
    assert report["weights"]["score"] > 0  # the column the labels depend on
    out = tmp_path / "chosen"
    # the oracle's exact check chooses before the cloud check; random grasps go through it
    assert _run(sim_dataset, out, "--stability-model", str(model), predictor="random") == 0
    settings = json.loads((out / "settings.json").read_text())
    assert settings["episode"]["stability_model"] == str(model.resolve())
    assert json.loads((out / "report.json").read_text())["summary"]["attempts"] >= 1


def test_bad_settings_are_named(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        EpisodeConfig(stability_model=str(tmp_path / "missing.json"))
    with pytest.raises(InputError, match="label_candidates"):
        EpisodeConfig(label_candidates=-1)


def test_the_model_picks_the_free_candidate_it_rates_highest(tmp_path):
    # two free grasps (one far point behind them: a cloud, no collision); the model prefers low scores
    h, w = 8, 10
    k = CameraIntrinsics(10.0, 10.0, w / 2, h / 2, w, h)
    depth = np.zeros((h, w), np.float32)
    depth[0, 0] = 2.0
    obs = Observation(np.zeros((h, w, 3), np.uint8), depth, np.zeros((h, w), np.int32), k,
                      np.diag([1.0, -1.0, -1.0, 1.0]), np.ones((h, w), bool), None, None, {})
    rot = np.stack([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], axis=1)  # approach = camera z
    grasps = GraspSet(np.array([0.9, 0.5]), np.full(2, 0.05), np.full(2, 0.02), np.full(2, 0.02),
                      np.stack([rot, rot]), np.array([[0.0, 0.0, 0.5], [0.2, 0.0, 0.5]]), np.full(2, -1))
    weights = np.zeros(len(STABILITY_FEATURES))
    weights[STABILITY_FEATURES.index("score")] = -1.0
    path = tmp_path / "prefers_low_scores.json"
    n = len(STABILITY_FEATURES)
    StabilityModel(STABILITY_FEATURES, (0.0,) * n, (1.0,) * n, tuple(weights), 0.0, {}).save(path)
    assert choose_grasp(grasps, obs, EpisodeConfig()).grasp.scores[0] == 0.9  # score order
    chosen = choose_grasp(grasps, obs, EpisodeConfig(stability_model=str(path)))
    assert chosen.collision_free and chosen.grasp.scores[0] == 0.5
