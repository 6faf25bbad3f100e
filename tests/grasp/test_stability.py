"""The one-view stability features on hand-computed cases, and the logistic model: fit, rank, save, load."""

from __future__ import annotations

import json

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.grasp.contacts import ContactMeasure
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.stability import (
    STABILITY_FEATURES,
    UNSEEN_CONTACT_DEG,
    StabilityModel,
    fit_stability,
    stability_features,
)

# camera 0.5 m above the table looking straight down: camera z = world −z, camera x = world x
CAMERA_POSE = np.array([[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, 0.5], [0, 0, 0, 1.0]])


def _grasps(approach_world: np.ndarray, centre_height: float, width: float) -> GraspSet:
    """Two grasps (camera frame) with the given world approach, their centres at the height given."""
    a = CAMERA_POSE[:3, :3].T @ approach_world  # world → camera direction
    y = np.cross(a, [0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y -= a * (a @ y)
    y /= np.linalg.norm(y)
    rotation = np.stack([a, y, np.cross(a, y)], axis=1)
    centre = np.array([0.0, 0.0, 0.5 - centre_height])  # on the optical axis
    rows = np.zeros((2, 17))
    rows[:, 0] = [0.9, 0.4]
    rows[:, 1] = width
    rows[:, 2] = 0.02
    rows[:, 3] = [0.01, 0.03]
    rows[:, 4:13] = rotation.reshape(9)
    rows[:, 13:16] = centre
    return GraspSet.from_array(rows)


def test_features_by_hand():
    tilt = np.radians(30.0)
    grasps = _grasps(np.array([np.sin(tilt), 0.0, -np.cos(tilt)]), centre_height=0.04, width=0.06)
    measure = ContactMeasure(angles=np.array([[10.0, 40.0], [np.nan, 25.0]]), clusters=np.array([1, 2]),
                             points=np.array([0, 19]), span=np.array([0.0, 0.045]))
    x = stability_features(grasps, measure, CAMERA_POSE, occupancy=np.array([0.0, 0.004]))
    f = dict(zip(STABILITY_FEATURES, x.T))
    assert x.shape == (2, len(STABILITY_FEATURES))
    np.testing.assert_allclose(f["score"], [0.9, 0.4], atol=1e-6)
    np.testing.assert_allclose(f["candidate_position"], [0.0, np.log(2.0)], atol=1e-12)
    np.testing.assert_allclose(f["approach_from_down_deg"], [30.0, 30.0], atol=1e-6)
    np.testing.assert_allclose(f["contact_square_deg"], [10.0, 25.0])  # one side seen: it is the square one
    np.testing.assert_allclose(f["contact_square_seen"], [1.0, 1.0])
    np.testing.assert_allclose(f["contact_other_deg"], [40.0, UNSEEN_CONTACT_DEG])
    np.testing.assert_allclose(f["contact_other_seen"], [1.0, 0.0])
    np.testing.assert_allclose(f["clusters_between_fingers"], [1, 2])
    np.testing.assert_allclose(f["width_m"], [0.06, 0.06], atol=1e-7)
    np.testing.assert_allclose(f["depth_m"], [0.01, 0.03], atol=1e-7)
    np.testing.assert_allclose(f["width_minus_span_m"], [0.06, 0.015], atol=1e-7)
    np.testing.assert_allclose(f["log_points_between"], [0.0, np.log(20.0)])
    np.testing.assert_allclose(f["occupancy"], [0.0, 0.004])
    np.testing.assert_allclose(f["centre_height_m"], [0.04, 0.04], atol=1e-6)


def test_features_refuse_mismatched_inputs():
    grasps = _grasps(np.array([0.0, 0.0, -1.0]), 0.04, 0.05)
    measure = ContactMeasure(np.zeros((2, 2)), np.zeros(2, int), np.zeros(2, int), np.zeros(2))
    with pytest.raises(InputError, match="must agree"):
        stability_features(grasps, measure, CAMERA_POSE, occupancy=np.zeros(3))
    with pytest.raises(InputError, match="must agree"):
        no_points = ContactMeasure(np.zeros((2, 2)), np.zeros(2, int))
        stability_features(grasps, no_points, CAMERA_POSE, np.zeros(2))


def _labels(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Features where lifting depends on a square contact and a low approach angle (and noise)."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, len(STABILITY_FEATURES)))
    square = STABILITY_FEATURES.index("contact_square_deg")
    x[:, square] = rng.uniform(0, 90, n)
    logit = 3.0 - 0.1 * x[:, square] + 0.5 * x[:, 0]
    return x, rng.uniform(size=n) < 1 / (1 + np.exp(-logit))


def test_fit_learns_the_direction_and_ranks_held_out_labels():
    x, y = _labels(2000, 0)
    model = fit_stability(x, y)
    weights = dict(zip(STABILITY_FEATURES, model.weights))
    assert weights["contact_square_deg"] < -1.0  # standardised: a strong negative weight
    assert weights["score"] > 0.2
    x_test, y_test = _labels(1000, 1)
    p = model.probability(x_test)
    assert 0 <= p.min() and p.max() <= 1
    # held out: lifted candidates get the higher P (AUC well above chance)
    pos, neg = p[y_test], p[~y_test]
    auc = (pos[:, None] > neg[None, :]).mean()
    assert auc > 0.85, auc
    assert model.trained_on["labels"] == 2000 and model.trained_on["lifted"] == int(y.sum())


def test_save_load_round_trip_and_bad_files(tmp_path):
    x, y = _labels(300, 2)
    model = fit_stability(x, y, trained_on={"folders": ["a"]})
    path = tmp_path / "stability.json"
    model.save(path)
    loaded = StabilityModel.load(path)
    np.testing.assert_allclose(loaded.probability(x), model.probability(x), rtol=1e-12)
    assert loaded.trained_on["folders"] == ["a"]
    with pytest.raises(InputError, match="no such file"):
        StabilityModel.load(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(InputError, match="not a stability model"):
        StabilityModel.load(tmp_path / "bad.json")
    data = json.loads(path.read_text())
    data["features"] = data["features"][:-1]
    (tmp_path / "old.json").write_text(json.dumps(data))
    with pytest.raises(InputError, match="refit"):
        StabilityModel.load(tmp_path / "old.json")
    with pytest.raises(InputError, match=r"expected \(N, "):
        model.probability(np.zeros((2, 3)))


def test_fit_refuses_nan_and_too_few_labels():
    x, y = _labels(100, 3)
    bad = x.copy()
    bad[0, 0] = np.nan
    with pytest.raises(InputError, match="NaN"):
        fit_stability(bad, y)
    with pytest.raises(InputError, match="each needs"):
        fit_stability(x[:6], np.array([True] * 5 + [False]))
    with pytest.raises(InputError, match="features"):
        fit_stability(x[:, :3], y)
