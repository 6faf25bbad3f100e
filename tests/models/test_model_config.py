"""Config dataclasses, YAML presets, overrides and the registry."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import ConfigError, InputError
from edgegrasp.grasp.grid import GRASPNET_GRID, GridMismatchError
from edgegrasp.models.config import EdgeGraspConfig, FusionConfig, HeadsConfig
from edgegrasp.models.registry import SIZES, VARIANTS, list_models, load_model_config, model_config
from edgegrasp.utils.config import (
    apply_overrides,
    config_from_dict,
    config_to_dict,
    dump_yaml,
    parse_overrides,
)


def test_paper_constants_are_named_fields():
    cfg = model_config("edgegrasp_paper")
    assert cfg.graspable.interior_threshold == 0.98  # S1
    assert cfg.graspable.graspable_threshold == 0.1  # S2
    assert cfg.heads.graspness_threshold == 0.1
    assert cfg.point.voxel_size == 0.005
    assert cfg.input.num_points == 25_000
    assert cfg.heads.num_seeds == 1024
    assert cfg.heads.grid.shape == (300, 12, 4) and cfg.heads.grid.depths == (0.01, 0.02, 0.03, 0.04)
    h = cfg.heads
    assert (h.cylinder_radius, h.cylinder_hmin, h.cylinder_hmax, h.cylinder_samples) == (
        0.05,
        -0.02,
        0.04,
        16,
    )
    assert cfg.fusion.pe_num_frequencies == 10
    assert cfg.feature_channels == 256
    assert cfg.external.f_channels == (192, 384, 768) and cfg.external.strides == (4, 8, 16)
    assert cfg.image.pretrained == "facebook/dinov2-base" and cfg.image.freeze
    assert (cfg.image.hidden_size, cfg.image.num_layers, cfg.image.patch_size) == (768, 12, 14)
    assert (h.width_scale, h.width_decode_factor, h.grid.max_width, h.grasp_height) == (10.0, 1.2, 0.1, 0.02)


def test_registry_has_every_variant_and_size():
    names = list_models()
    assert len(names) == len(VARIANTS) * len(SIZES) == 18
    for name in names:
        cfg = model_config(name)
        assert f"{cfg.variant}_{cfg.size}" == name
    assert model_config("small").variant == "edgegrasp"
    assert model_config("gsnet_rgb_tiny").point.input_features == "rgb"
    assert model_config("edgegrasp_no_esea_tiny").fusion.mode == "sum"
    assert model_config("edgegrasp_no_strategy_tiny").point.voxelize == "all"
    with pytest.raises(InputError, match="unknown model"):
        model_config("edgegrasp_huge")


def test_overrides_are_type_checked():
    cfg = model_config("edgegrasp_tiny", ["fusion.num_heads=4", "heads.num_seeds=32", "fusion.keys=point"])
    assert cfg.fusion.num_heads == 4 and cfg.heads.num_seeds == 32 and cfg.fusion.keys == "point"
    with pytest.raises(InputError, match="fusion.keys"):
        model_config("edgegrasp_tiny", ["fusion.keys=everything"])
    with pytest.raises(InputError, match="expected an integer"):
        model_config("edgegrasp_tiny", ["heads.num_seeds=1.5"])
    with pytest.raises(InputError, match="unknown key"):
        model_config("edgegrasp_tiny", ["heads.num_seed=3"])
    with pytest.raises(InputError, match="KEY.PATH=VALUE"):
        parse_overrides(["heads.num_seeds"])
    assert parse_overrides(["a.b=3", "a.c=[1, 2]", "d=null"]) == {"a": {"b": 3, "c": [1, 2]}, "d": None}


def test_inconsistent_variant_switches_fail_at_load():
    with pytest.raises(InputError, match="interior"):
        model_config("gsnet_tiny", ["point.voxelize=interior"])
    with pytest.raises(InputError, match="multiple"):
        model_config("edgegrasp_tiny", ["input.image_width=100"])
    with pytest.raises(InputError, match="window_size"):
        config_from_dict(FusionConfig, {"window_size": 4})


def test_bad_model_fields_are_config_errors_naming_field_and_value():
    from edgegrasp.errors import ConfigError
    from edgegrasp.models.config import HeadsConfig, InputConfig, PointEncoderConfig

    with pytest.raises(ConfigError, match="input.num_points must be > 0, got 0"):
        InputConfig(num_points=0)
    with pytest.raises(ConfigError, match=r"input.image_std must be > 0 \(each value\), got \(0.2, 0.0"):
        InputConfig(image_std=(0.2, 0.0, 0.2))
    with pytest.raises(ConfigError, match="point.planes"):
        PointEncoderConfig(planes=(32, 64, 128, 256, 192, 192, 192, -1))
    with pytest.raises(ConfigError, match="heads.hidden_channels must be ≥ 0, got -1"):
        HeadsConfig(hidden_channels=-1)
    with pytest.raises(ConfigError, match="fusion.window_size must be odd"):  # a check of another shape
        FusionConfig(window_size=4)
    with pytest.raises(ValueError, match="fusion.num_heads must be > 0"):  # still a ValueError
        FusionConfig(num_heads=0)
    with pytest.raises(ConfigError, match=r"config heads: heads.num_seeds must be > 0, got 0"):
        model_config("gsnet_tiny", ["heads.num_seeds=0"])


def test_dict_and_yaml_round_trip(tmp_path):
    cfg = model_config("edgegrasp_small", ["fusion.window_stride_px=3"])
    again = config_from_dict(EdgeGraspConfig, config_to_dict(cfg))
    assert again == cfg
    path = tmp_path / "m.yaml"
    path.write_text(dump_yaml(cfg))
    assert load_model_config(path) == cfg
    (tmp_path / "b.yaml").write_text("base: gsnet_tiny\nheads:\n  num_seeds: 16\n")
    based = load_model_config(tmp_path / "b.yaml", ["point.init_dim=4"])
    assert based.variant == "gsnet" and based.heads.num_seeds == 16 and based.point.init_dim == 4
    assert apply_overrides(cfg, {}) is cfg


def test_the_default_config_is_the_paper_preset():
    """One source of truth: ``EdgeGraspConfig()`` (size 'paper') is ``edgegrasp_paper``, field by field."""
    assert EdgeGraspConfig() == model_config("edgegrasp_paper")
    assert config_to_dict(EdgeGraspConfig()) == config_to_dict(model_config("paper"))
    cfg = EdgeGraspConfig()
    assert cfg.image.pretrained == "facebook/dinov2-base" and cfg.fusion.num_heads == 8
    assert cfg.cnn.channels == (64, 128, 256) and cfg.cnn.out_channels == 64


OLD_HEADS = {"num_views": 300, "num_angles": 12, "num_depths": 4, "depth_min": 0.01,
             "depth_step": 0.02 - 0.01, "num_seeds": 64, "max_width": 0.1, "grasp_height": 0.02}
"""A ``heads`` mapping as configs stored it before ``HeadsConfig.grid`` (depth_step as the old default
made it)."""


def test_old_flat_heads_fields_migrate_to_the_one_grid():
    heads = config_from_dict(HeadsConfig, OLD_HEADS)
    assert heads.grid is GRASPNET_GRID and heads.num_seeds == 64
    old_depths = tuple((0.01 + np.arange(4) * (0.02 - 0.01)).tolist())  # what the old ``grid`` property made
    assert heads.grid.depths == old_depths
    whole = config_from_dict(EdgeGraspConfig, {**config_to_dict(EdgeGraspConfig()), "heads": OLD_HEADS})
    assert whole.heads == heads and "num_views" not in config_to_dict(whole.heads)


@pytest.mark.parametrize("override", [
    "heads.num_views=300", "heads.num_angles=12", "heads.num_depths=4", "heads.depth_min=0.01",
    "heads.depth_step=0.01", "heads.max_width=0.1", "heads.grid.num_views=300",
    "heads.grid.depths=[0.01, 0.02, 0.03, 0.04]",
])
def test_old_and_new_grid_overrides_of_the_same_grid_keep_working(override):
    assert model_config("edgegrasp_tiny", [override]).heads.grid is GRASPNET_GRID


@pytest.mark.parametrize(("override", "error", "message"), [
    ("heads.num_depths=0", ConfigError, "num_depths must be a whole number"),
    ("heads.num_depths=2.5", ConfigError, "num_depths must be a whole number"),
    ("heads.depth_step=wide", ConfigError, "depth_step must be a number"),
    ("heads.depth_step=-0.01", ConfigError, "ascending"),
    ("heads.grid.max_width=0", ConfigError, "max_width must be > 0"),
    ("heads.num_views=200", GridMismatchError, "must be the same grid"),
])
def test_nonsense_grid_fields_are_named_errors(override, error, message):
    with pytest.raises(InputError, match=message) as info:
        model_config("edgegrasp_tiny", [override])
    assert isinstance(info.value, error) or isinstance(info.value.__cause__, error)
