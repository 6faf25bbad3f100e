"""Training presets, loss weights (paper Eq. 7), overrides and the model switch."""

from __future__ import annotations

import pytest

from edgegrasp.errors import ConfigError, InputError
from edgegrasp.grasp.grid import GRASPNET_GRID
from edgegrasp.models.registry import model_config
from edgegrasp.train.config import LabelConfig, TrainConfig, load_train_config, resolve_train_config
from edgegrasp.utils.config import config_from_dict, config_to_dict, dump_yaml


def test_paper_schedule_and_loss_weights():
    cfg = load_train_config("paper")
    assert (cfg.loss.graspness, cfg.loss.view, cfg.loss.score, cfg.loss.width) == (10.0, 100.0, 15.0, 10.0)
    assert cfg.loss.objectness == 1.0 and cfg.loss.smooth_l1_beta == 1.0
    assert (cfg.optim.lr, cfg.optim.lr_decay, cfg.optim.epochs, cfg.optim.batch_size) == (1e-3, 0.95, 15, 4)
    assert cfg.model.variant == "edgegrasp" and cfg.model.size == "paper"
    assert cfg.labels.view_mu_threshold == 0.6 and cfg.model.heads.grid.max_width == 0.1
    assert (cfg.augment.flip_probability, cfg.augment.max_rotation_deg) == (0.5, 30.0)


def test_model_switches_and_overrides(tmp_path):
    cfg = load_train_config("gsnet_rgb_small", ["optim.epochs=3", "model.heads.num_seeds=256"])
    assert cfg.model_name == "gsnet_rgb_small" and cfg.model.point.input_features == "rgb"
    assert cfg.optim.epochs == 3 and cfg.model.heads.num_seeds == 256
    cfg2 = load_train_config("small", ["model_name=edgegrasp_no_esea_small"])
    assert cfg2.model.fusion.mode == "sum"
    (tmp_path / "t.yaml").write_text("base: tiny\noptim:\n  lr: 0.01\nmodel:\n  fusion:\n    keys: point\n")
    cfg3 = load_train_config(tmp_path / "t.yaml")
    assert cfg3.optim.lr == 0.01 and cfg3.model.fusion.keys == "point" and cfg3.model.size == "tiny"
    assert resolve_train_config(config_to_dict(cfg3)) == cfg3  # a resolved config reloads unchanged
    (tmp_path / "r.yaml").write_text(dump_yaml(cfg3))
    assert load_train_config(tmp_path / "r.yaml") == cfg3
    with pytest.raises(InputError, match="unknown key"):
        load_train_config("tiny", ["optim.learning_rate=1"])
    with pytest.raises(InputError, match="view_choice"):
        load_train_config("tiny", ["loop.view_choice=best"])


def test_default_model_is_the_default_model_name():
    cfg = TrainConfig()
    assert cfg.model == model_config(cfg.model_name)  # not EdgeGraspConfig(), which is another model
    assert resolve_train_config({}) == cfg


def test_score_max_width_is_the_grid_max_width():
    assert not hasattr(LabelConfig(), "score_max_width")  # read from model.heads.grid, not copied
    assert TrainConfig().model.heads.grid is GRASPNET_GRID
    old = config_to_dict(load_train_config("tiny"))
    old["labels"]["score_max_width"] = 0.1  # a run's config.yaml from before: still loads, unchanged
    assert resolve_train_config(old) == load_train_config("tiny")
    assert load_train_config("tiny", ["labels.score_max_width=0.1"]) == load_train_config("tiny")
    with pytest.raises(ConfigError, match="score_max_width: 0.08 is not a setting any more"):
        load_train_config("tiny", ["labels.score_max_width=0.08"])
    with pytest.raises(ConfigError, match="score_max_width"):
        config_from_dict(LabelConfig, {"score_max_width": "wide"})


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("optim.lr=0", "optim.lr must be > 0, got 0"),
        ("optim.lr_decay=1.5", r"optim.lr_decay must be in \(0, 1\], got 1.5"),
        ("optim.batch_size=0", "optim.batch_size must be ≥ 1, got 0"),
        ("loss.view=-1", "loss.view must be ≥ 0, got -1"),
        ("labels.grasp_point_fraction=0", r"labels.grasp_point_fraction must be in \(0, 1\], got 0"),
        ("augment.flip_probability=2", r"augment.flip_probability must be in \[0, 1\], got 2"),
        ("data.label_cache_scenes=0", "data.label_cache_scenes must be ≥ 1, got 0"),
        ("loop.num_threads=-2", "loop.num_threads must be ≥ 0, got -2"),
    ],
)
def test_bad_training_fields_are_config_errors_naming_field_and_value(override, message):
    from edgegrasp.errors import ConfigError

    with pytest.raises(ConfigError, match=message):
        load_train_config("tiny", [override])
