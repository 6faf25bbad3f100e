"""One spec, referenced: the grasp grid, the gripper and the paper's constants are defined once, and every
config (model heads, training labels, label generator, evaluator, predictor, study) refers to them rather
than holding a copy that a guard has to keep equal."""

from __future__ import annotations

import dataclasses
from typing import get_type_hints

import pytest

from edgegrasp.eval.edge import EDGE_PX
from edgegrasp.eval.protocol import GRASPNET_PROTOCOL, EvalProtocol
from edgegrasp.eval.runner import EvalSettings as EvalRunSettings
from edgegrasp.grasp.collision import COLLISION_THRESH
from edgegrasp.grasp.grid import GRASPNET_GRID, GRASPNET_MAX_WIDTH, PAPER_DEPTH_PREFERENCE, GraspGrid
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.labels.antipodal import AntipodalConfig
from edgegrasp.models.config import EdgeGraspConfig, HeadsConfig
from edgegrasp.models.registry import SIZES, model_config
from edgegrasp.predict.config import PredictorConfig
from edgegrasp.study.config import STUDY_PREDICTOR, StudyConfig
from edgegrasp.study.config import EvalSettings as StudyEvalSettings
from edgegrasp.train.config import LabelConfig, TrainConfig, load_train_config

SPEC_FIELDS = {"num_views", "num_angles", "depths", "num_depths", "depth_min", "depth_step", "max_width",
               "score_max_width"}
"""Names of the grid's and the gripper's numbers (and of the copies the configs used to hold)."""
SPECS = (GraspGrid, GripperSpec)
"""The only dataclasses that may declare them."""
CONFIGS = (EdgeGraspConfig, TrainConfig, EvalProtocol, EvalRunSettings, AntipodalConfig, PredictorConfig,
           StudyConfig)


def _spec_copies(cls: type, path: str, seen: set) -> list[str]:
    """Dotted paths of fields named like a spec number, in ``cls`` and the dataclasses it nests, outside
    :data:`SPECS`."""
    if cls in SPECS or cls in seen:
        return []
    seen.add(cls)
    found = []
    hints = get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in SPEC_FIELDS:
            found.append(f"{path}.{f.name}")
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            found += _spec_copies(tp, f"{path}.{f.name}", seen)
    return found


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
def test_no_config_declares_its_own_copy_of_the_grid_or_the_gripper(cls):
    assert _spec_copies(cls, cls.__name__, set()) == []


def test_the_grid_is_one_object_everywhere():
    assert HeadsConfig().grid is GRASPNET_GRID and AntipodalConfig().grid is GRASPNET_GRID
    for size in SIZES:
        assert model_config(f"edgegrasp_{size}").heads.grid is GRASPNET_GRID
        assert load_train_config(size).model.heads.grid is GRASPNET_GRID
    assert TrainConfig().model.heads.grid is GRASPNET_GRID


def test_the_width_bound_is_the_gripper_opening_by_construction():
    assert GRASPNET_MAX_WIDTH is GRASPNET_GRIPPER.max_width and GRASPNET_GRID.max_width is GRASPNET_MAX_WIDTH
    assert GRASPNET_PROTOCOL.gripper is GRASPNET_GRIPPER and GRASPNET_PROTOCOL.max_width is GRASPNET_MAX_WIDTH
    assert not hasattr(LabelConfig(), "score_max_width")  # the training label cut-off: heads.grid.max_width
    assert PredictorConfig().gripper is GRASPNET_GRIPPER
    assert PredictorConfig().collision_approach_dist == GRASPNET_GRIPPER.approach_dist
    assert HeadsConfig().grasp_height == GRASPNET_GRIPPER.height


def test_the_study_takes_the_named_constants_and_the_shared_specs(tmp_path):
    settings = StudyEvalSettings()
    predictor = settings.predictor  # a PredictorConfig, not re-declared fields turned into one
    assert predictor is STUDY_PREDICTOR and isinstance(predictor, PredictorConfig)
    assert (settings.edge_px, predictor.collision_thresh, predictor.depth_preference) == (
        EDGE_PX, COLLISION_THRESH, PAPER_DEPTH_PREFERENCE,
    )  # fmt: skip
    assert predictor.gripper is GRASPNET_GRIPPER
    assert [f.name for f in dataclasses.fields(StudyEvalSettings)] == ["edge_only", "edge_px", "threads",
                                                                       "predictor"]
    assert EvalRunSettings().protocol is GRASPNET_PROTOCOL  # what the study's eval stages score with
    study = StudyConfig(dataset=str(tmp_path), size="tiny")
    train = load_train_config(study.size, study.budget.train_overrides(0))
    assert train.model.heads.grid is GRASPNET_GRID
