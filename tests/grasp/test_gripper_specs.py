"""The user's gripper: shipped specs with their sources, ``--gripper NAME|FILE`` resolution and its named
errors, grasps wider than the opening narrowed where the object allows or dropped, the collision filter's
boxes taken from the same spec."""

from __future__ import annotations

import re
from importlib import resources

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import (
    GRASPNET_GRIPPER,
    SHIPPED_GRIPPERS,
    GripperSpec,
    load_gripper,
    resolve_gripper,
    shipped_gripper_name,
)
from edgegrasp.predict.config import PredictorConfig
from edgegrasp.predict.postprocess import GRIPPER_WIDTH_TOL, fit_to_gripper, postprocess_grasps

DATASHEET_OPENINGS = {"franka_hand": 0.080, "robotiq_2f_85": 0.085, "robotiq_2f_140": 0.140}
"""Strokes on the makers' datasheets, m."""
SOURCES = ("datasheet", "URDF", "ASSUMPTION", "graspnetAPI")


def _spec_text(name: str) -> str:
    return resources.files("edgegrasp").joinpath("configs", "gripper", f"{name}.yaml").read_text()


@pytest.mark.parametrize("name", sorted(DATASHEET_OPENINGS))
def test_shipped_specs_open_as_their_datasheets_and_cite_every_number(name):
    spec = load_gripper(name)
    assert spec.max_width == pytest.approx(DATASHEET_OPENINGS[name], abs=1e-12)
    assert shipped_gripper_name(spec) == name
    lines = {m.group(1): m.group(2) for m in re.finditer(r"^(\w+):\s*[\d.]+\s*#\s*(.*)$", _spec_text(name),
                                                         re.MULTILINE)}
    assert set(lines) == set(GripperSpec.__dataclass_fields__)
    assert lines["max_width"].startswith("datasheet")
    for field, comment in lines.items():  # every number says where it comes from
        assert any(source in comment for source in SOURCES), f"{name}.{field}: no source in {comment!r}"


def test_resolve_gripper_takes_a_spec_a_name_or_a_file(tmp_path):
    franka = load_gripper("franka_hand")
    assert resolve_gripper(franka) is franka
    assert resolve_gripper("franka_hand") == franka
    path = tmp_path / "mine.yaml"
    path.write_text("\n".join(f"{k}: {v}" for k, v in {**franka.to_dict(), "max_width": 0.07}.items()))
    assert resolve_gripper(path).max_width == pytest.approx(0.07)
    assert resolve_gripper(str(path)) == resolve_gripper(path)
    assert set(SHIPPED_GRIPPERS) >= {"graspnet", *DATASHEET_OPENINGS}


@pytest.mark.parametrize("text, message", [
    (None, "neither a shipped gripper"),
    ("max_width: 80\nfinger_width: 0.01\nfinger_length: 0.06\nheight: 0.02\nbase_depth: 0.02\n"
     "approach_dist: 0.05\n", "in metres"),
    ("max_width: wide\nfinger_width: 0.01\nfinger_length: 0.06\nheight: 0.02\nbase_depth: 0.02\n"
     "approach_dist: 0.05\n", "must be numbers"),
    ("max_width: 0.08\n", "missing"),
    ("- 0.08\n- 0.01\n", "expected a mapping"),
    ("max_width: [0.08\n", "not a YAML gripper spec"),
    ("max_width: -0.08\nfinger_width: 0.01\nfinger_length: 0.06\nheight: 0.02\nbase_depth: 0.02\n"
     "approach_dist: 0.05\n", "must be a number > 0"),
])
def test_bad_gripper_specs_are_named(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    if text is not None:
        path.write_text(text)
    with pytest.raises(InputError, match=message):
        resolve_gripper(path)
    with pytest.raises(InputError, match="neither a shipped gripper"):
        resolve_gripper("franka")  # not a name, not a file


def _grasps(widths, heights=0.02, depth=0.02) -> GraspSet:
    n = len(widths)
    rows = np.zeros((n, 17))
    rows[:, 0] = np.linspace(1.0, 0.5, n)
    rows[:, 1], rows[:, 2], rows[:, 3] = widths, heights, depth
    rows[:, 4:13] = np.eye(3).reshape(9)
    rows[:, 13:16] = np.arange(n)[:, None] * np.array([0.2, 0.0, 0.0])  # 20 cm apart: NMS keeps all
    return GraspSet.from_array(rows)


def test_grasps_wider_than_the_opening_are_dropped_and_get_its_height():
    robotiq = load_gripper("robotiq_2f_85")
    fitting = [0.05, 0.085, 0.085 + GRIPPER_WIDTH_TOL / 2]
    grasps = _grasps([*fitting, 0.086, 0.10])
    fitted = fit_to_gripper(grasps, robotiq)
    np.testing.assert_allclose(fitted.widths, fitting, rtol=0, atol=1e-15)
    np.testing.assert_allclose(fitted.heights, robotiq.height, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(fitted.scores, grasps.scores[:3])
    same = fit_to_gripper(grasps, GRASPNET_GRIPPER)  # GraspNet's 0.10 m: the decoder's bound, nothing dropped
    np.testing.assert_array_equal(same.to_array(), grasps.to_array())


def test_with_gripper_moves_the_approach_box_with_it(tmp_path):
    spec = GripperSpec(**{**GRASPNET_GRIPPER.to_dict(), "max_width": 0.07, "approach_dist": 0.03})
    cfg = PredictorConfig().with_gripper(spec)
    assert cfg.gripper == spec and cfg.collision_approach_dist == pytest.approx(0.03)
    assert PredictorConfig().with_gripper("graspnet") == PredictorConfig()
    with pytest.raises(InputError, match="must be a GripperSpec"):
        PredictorConfig(gripper="franka_hand")


def test_the_collision_filter_uses_the_specs_boxes():
    """Points 12 mm off the closing plane, beside one finger: inside the 2F-140's 27 mm high fingers,
    outside GraspNet's 20 mm ones; only the 2F-140's filter drops the grasp."""
    depth, width = 0.02, 0.04
    grasps = _grasps([width], depth=depth)
    y = width / 2 + 0.007  # within both grippers' finger thickness
    scene = np.array([[depth - dx, y, 0.012] for dx in (0.005, 0.025, 0.045)])  # three voxels, one finger
    graspnet = PredictorConfig(top_k=None, nms=False)
    robotiq = graspnet.with_gripper("robotiq_2f_140")
    assert len(postprocess_grasps(grasps, scene, graspnet)) == 1
    assert len(postprocess_grasps(grasps, scene, robotiq)) == 0
    low, high = scene * [1, 1, 0.5], scene + [0, 0, 0.01]  # 6 mm: inside both; 22 mm: inside neither
    assert len(postprocess_grasps(grasps, low, graspnet)) == 0
    assert len(postprocess_grasps(grasps, high, robotiq)) == 1


def _slab(half_y: float, depth: float = 0.02) -> np.ndarray:
    """Scene points between the fingers of an identity-rotation grasp at the origin: x across the finger
    length, |y| ≤ half_y, |z| ≤ 5 mm, 5 mm apart (each its own 1 mm voxel)."""
    xs = np.arange(depth - 0.035, depth, 0.005) + 0.0025
    ys = np.linspace(-half_y, half_y, 9)
    zs = np.array([-0.005, 0.0, 0.005])
    return np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)


def test_between_fingers_extent_by_hand():
    from edgegrasp.grasp.collision import ModelFreeCollisionDetector

    grasps = _grasps([0.09, 0.09])  # the second grasp 20 cm away along x: nothing between its fingers
    scene = np.concatenate([_slab(0.02), [[0.0, 0.06, 0.0], [0.0, 0.0, 0.03]]])  # beyond the finger / slab
    detector = ModelFreeCollisionDetector(scene, 0.001, load_gripper("franka_hand"))
    np.testing.assert_allclose(detector.between_fingers_extent(grasps), [0.02, 0.0], rtol=0, atol=1e-9)


def test_wide_grasps_are_narrowed_where_the_object_allows():
    """A 9 cm grasp on a 4 cm object: the Franka Hand's 8 cm opening still clears it by ≥ 5 mm each
    side, so the grasp is kept at 8 cm; on a 7.6 cm object (2 mm each side) it is dropped; without the
    cloud, or with narrow_clearance None, it is dropped as before. The narrowed grasp passes the
    collision filter of the same spec."""
    from edgegrasp.grasp.collision import ModelFreeCollisionDetector

    franka = load_gripper("franka_hand")
    grasps = _grasps([0.09, 0.05])
    for half_y, kept in ((0.02, [0.08, 0.05]), (0.038, [0.05])):
        detector = ModelFreeCollisionDetector(_slab(half_y), 0.001, franka)
        fitted = fit_to_gripper(grasps, franka, detector, 0.005)
        np.testing.assert_allclose(fitted.widths, kept, rtol=0, atol=1e-15)
        np.testing.assert_allclose(fitted.heights, franka.height, rtol=0, atol=1e-15)
    detector = ModelFreeCollisionDetector(_slab(0.02), 0.001, franka)
    for args in ((None, 0.005), (detector, None)):
        np.testing.assert_allclose(fit_to_gripper(grasps, franka, *args).widths, [0.05], rtol=0, atol=0)
    cfg = PredictorConfig(top_k=None, nms=False, collision_voxel_size=0.001).with_gripper(franka)
    out = postprocess_grasps(grasps[:1], _slab(0.02), cfg)
    assert len(out) == 1 and out.widths[0] == pytest.approx(0.08)
    assert len(postprocess_grasps(grasps[:1], _slab(0.02), PredictorConfig(
        top_k=None, nms=False, collision_voxel_size=0.001, narrow_clearance=None).with_gripper(franka))) == 0
    with pytest.raises(InputError, match="narrow_clearance"):
        PredictorConfig(narrow_clearance=-0.001)
