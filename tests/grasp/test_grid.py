"""One grasp grid (views, angles, depths, max width) for heads, label generator, label reader and evaluator;
one place for the NMS thresholds; a gripper as a data file."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from edgegrasp.data.grasp_labels import NUM_OFFSETS, ObjectGraspLabels
from edgegrasp.errors import InputError
from edgegrasp.eval.protocol import GRASPNET_PROTOCOL, EvalProtocol
from edgegrasp.geometry.views import grasp_views
from edgegrasp.grasp import nms
from edgegrasp.grasp.grid import GRASPNET_GRID, GraspGrid, GridMismatchError
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec, load_gripper
from edgegrasp.labels.antipodal import AntipodalConfig, label_object
from edgegrasp.models.config import HeadsConfig
from edgegrasp.models.decode import angle_bins, depth_bins
from edgegrasp.models.registry import model_config
from edgegrasp.predict.config import PredictorConfig


def test_the_graspnet_grid():
    g = GRASPNET_GRID
    assert (g.num_views, g.num_angles, g.depths, g.max_width) == (300, 12, (0.01, 0.02, 0.03, 0.04), 0.10)
    assert g.shape == (300, 12, 4)
    np.testing.assert_array_equal(g.views(), grasp_views(300))
    np.testing.assert_allclose(g.angles(), np.arange(12) * np.pi / 12)
    assert g.max_width == GRASPNET_GRIPPER.max_width


def test_every_component_reads_the_one_grid():
    heads = HeadsConfig()
    assert heads.grid is GRASPNET_GRID
    np.testing.assert_array_equal(depth_bins(heads), GRASPNET_GRID.depth_bins())
    np.testing.assert_array_equal(angle_bins(heads), GRASPNET_GRID.angles())
    assert AntipodalConfig().grid is GRASPNET_GRID
    assert GRASPNET_PROTOCOL.max_width == GRASPNET_GRID.max_width == heads.grid.max_width
    for size in ("tiny", "small", "paper"):
        assert model_config(f"edgegrasp_{size}").heads.grid is GRASPNET_GRID


def test_nms_thresholds_are_defined_once():
    assert GRASPNET_PROTOCOL.nms_translation_thresh == nms.NMS_TRANSLATION_THRESH == 0.03
    assert GRASPNET_PROTOCOL.nms_rotation_thresh == nms.NMS_ROTATION_THRESH == pytest.approx(np.pi / 6)
    cfg = PredictorConfig()
    assert (cfg.nms_translation_thresh, cfg.nms_rotation_thresh) == (
        nms.NMS_TRANSLATION_THRESH,
        nms.NMS_ROTATION_THRESH,
    )


@pytest.mark.parametrize(("grid", "override"), [
    (GraspGrid(num_views=200), "num_views=200"),
    (GraspGrid(num_angles=6), "num_angles=6"),
    (GraspGrid(depths=(0.01, 0.02, 0.03)), "num_depths=3"),
    (GraspGrid(depths=(0.01, 0.03, 0.05, 0.07)), "depth_step=0.02"),
    (GraspGrid(max_width=0.08), "max_width=0.08"),
])
def test_a_heads_grid_other_than_the_labels_is_one_error_at_construction(grid, override):
    with pytest.raises(GridMismatchError, match="heads' grid"):
        HeadsConfig(grid=grid)
    with pytest.raises(InputError, match="must be the same grid"):  # the old flat override, migrated
        model_config("edgegrasp_tiny", [f"heads.{override}"])


def test_a_label_generator_grid_other_than_the_files_is_one_error_at_construction():
    with pytest.raises(GridMismatchError, match="AntipodalConfig.grid"):
        AntipodalConfig(grid=GraspGrid(num_views=200))
    with pytest.raises(GridMismatchError):
        AntipodalConfig(grid=GraspGrid(depths=(0.01, 0.02)))


def test_label_generator_refuses_a_gripper_that_opens_otherwise():
    narrow = dataclasses.replace(GRASPNET_GRIPPER, max_width=0.08)
    box = trimesh.creation.box((0.04, 0.04, 0.04))
    with pytest.raises(GridMismatchError, match="gripper opens 0.08"):
        label_object(box, box.vertices, gripper=narrow)


def test_evaluator_width_clip_is_its_gripper_opening():
    narrow = dataclasses.replace(GRASPNET_GRIPPER, max_width=0.08)
    assert EvalProtocol(gripper=narrow).max_width == 0.08
    assert GRASPNET_PROTOCOL.max_width == GRASPNET_GRIPPER.max_width
    assert EvalProtocol(gripper=narrow).to_dict()["max_width"] == 0.08  # the reports still state it
    with pytest.raises(TypeError):  # no field of its own to disagree with the gripper
        EvalProtocol(max_width=0.12)


def test_label_arrays_of_another_grid_are_rejected_naming_the_grid():
    n = 2
    shape = (n, 200, 12, 4)
    with pytest.raises(InputError, match=r"\(Np, 300, 12, 4"):
        ObjectGraspLabels(
            np.zeros((n, 3)), np.zeros((*shape, NUM_OFFSETS)), np.zeros(shape), np.zeros(shape, bool)
        )


def test_grid_validation():
    with pytest.raises(InputError, match="ascending"):
        GraspGrid(depths=(0.02, 0.01))
    with pytest.raises(InputError, match="max_width"):
        GraspGrid(max_width=0.0)


def test_graspnet_gripper_is_a_shipped_data_file(tmp_path):
    assert load_gripper("graspnet") == GRASPNET_GRIPPER
    assert GRASPNET_GRIPPER.to_dict() == dict(
        max_width=0.10, finger_width=0.01, finger_length=0.06, height=0.02, base_depth=0.02,
        approach_dist=0.05,
    )
    path = tmp_path / "wide.yaml"
    wide = {**GRASPNET_GRIPPER.to_dict(), "max_width": 0.14}
    path.write_text("\n".join(f"{k}: {v}" for k, v in wide.items()))
    assert GripperSpec.from_yaml(path).max_width == 0.14
    path.write_text("max_width: 0.1\n")
    with pytest.raises(ValueError, match="missing"):
        GripperSpec.from_yaml(path)
    with pytest.raises(ValueError, match="unknown gripper"):
        load_gripper("robotiq")


def test_bad_gripper_and_protocol_fields_are_config_errors():
    from dataclasses import replace

    from edgegrasp.errors import ConfigError

    with pytest.raises(ConfigError, match=r"GripperSpec.finger_width must be a number > 0 m, got 0.0"):
        replace(GRASPNET_GRIPPER, finger_width=0.0)
    with pytest.raises(ConfigError, match="EvalProtocol.top_k must be ≥ 1, got 0"):
        EvalProtocol(top_k=0)
    with pytest.raises(ConfigError, match="ascending"):
        EvalProtocol(friction_coefficients=(0.4, 0.2))


def test_finger_height_and_the_papers_decode_are_defined_once():
    """The 0.02 m finger height is the GraspNet gripper spec's, read by the heads and the labels; the
    paper's decode (argmax over angle × depth) is one named value, decode's default."""
    import inspect

    from edgegrasp.data.grasp_labels import LABEL_GRASP_HEIGHT
    from edgegrasp.grasp.grid import PAPER_DEPTH_PREFERENCE
    from edgegrasp.models import decode
    from edgegrasp.predict.config import PAPER_DEPTH_PREFERENCE as REEXPORTED

    assert HeadsConfig().grasp_height == LABEL_GRASP_HEIGHT == GRASPNET_GRIPPER.height == 0.02
    assert REEXPORTED is PAPER_DEPTH_PREFERENCE == 1.0
    for fn in (decode.pick_bins, decode.decode_grasps):
        assert inspect.signature(fn).parameters["depth_preference"].default == PAPER_DEPTH_PREFERENCE
