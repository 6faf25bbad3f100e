"""Named models: ``<variant>_<size>``, e.g. ``edgegrasp_small``, ``gsnet_tiny`` (paper Tables I–II).

A *size* is a YAML preset shipped in ``edgegrasp/configs/model/<size>.yaml`` (widths, points, image);
a *variant* is a small set of switches applied on top of it (which branches exist and how they meet).
One builder (:func:`edgegrasp.models.build.build_model`) turns any of them into a network.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from edgegrasp.errors import InputError
from edgegrasp.models.config import EdgeGraspConfig
from edgegrasp.utils.config import apply_overrides, config_from_dict, load_yaml, merge_dicts

SIZES = ("tiny", "small", "paper")
"""Shipped size presets."""
DEFAULT_VARIANT = "edgegrasp"
"""Variant used when only a size is named (``small`` means ``edgegrasp_small``)."""


@dataclass(frozen=True)
class VariantSpec:
    """One row of the paper's comparison tables.

    Attributes:
        name: registry name.
        paper_row: the row of Table I / II it reproduces.
        switches: nested config overrides that define the variant.
    """

    name: str
    paper_row: str
    switches: dict[str, Any]


_GSNET_BASE = {"image_branch": "none", "seeds_on_graspable_map": False, "fusion": {"mode": "none"}}


def _edgegrasp_switches(voxelize: str, fusion: str) -> dict[str, Any]:
    """The switches of an EdgeGrasp-family variant (DINOv2 image branch, seeds on Ĝ, point features
    ``ones``): which points are voxelised and how F'_int and F'_ext meet are what the rows vary."""
    return {
        "image_branch": "dinov2",
        "seeds_on_graspable_map": True,
        "point": {"voxelize": voxelize, "input_features": "ones"},
        "fusion": {"mode": fusion},
    }


_EDGEGRASP_FAMILY = (  # name, voxelised points, fusion, paper row
    ("edgegrasp_no_strategy", "all", "sum",
     "Table II 'w.o. Strategy, ESEA x' (all points voxelised, F'_int + F'_ext summed)"),
    ("edgegrasp_no_esea", "interior", "sum", "Table II 'w. Strategy, ESEA x' (interior voxelised, summed)"),
    ("edgegrasp", "interior", "attention", "Table I 'Ours' / Table II last row (interior voxelised, ESEA)"),
)
VARIANTS: dict[str, VariantSpec] = {
    spec.name: spec
    for spec in (
        VariantSpec(
            "gsnet",
            "Table I 'Graspness' / Table II row 1 (point branch only, all points voxelised)",
            merge_dicts(_GSNET_BASE, {"point": {"voxelize": "all", "input_features": "ones"}}),
        ),
        VariantSpec(
            "gsnet_rgb",
            "Table I 'Graspness w. RGB' (RGB as voxel features)",
            merge_dicts(_GSNET_BASE, {"point": {"voxelize": "all", "input_features": "rgb"}}),
        ),
        VariantSpec(
            "gsnet_resnet",
            "Table I 'Graspness w. ResNet' (RGB + small-CNN features per voxel)",
            merge_dicts(
                _GSNET_BASE,
                {"image_branch": "cnn", "point": {"voxelize": "all", "input_features": "rgb_cnn"}},
            ),
        ),
        *(VariantSpec(name, row, _edgegrasp_switches(voxelize, fusion))
          for name, voxelize, fusion, row in _EDGEGRASP_FAMILY),
    )
}


def size_preset(size: str) -> dict[str, Any]:
    """The YAML mapping of a shipped size preset.

    Raises:
        InputError: unknown size.
    """
    if size not in SIZES:
        raise InputError(f"unknown model size {size!r}; known sizes: {list(SIZES)}")
    text = resources.files("edgegrasp").joinpath("configs", "model", f"{size}.yaml")
    with resources.as_file(text) as path:
        return load_yaml(path)


def split_name(name: str) -> tuple[str, str]:
    """``'gsnet_rgb_small'`` → ``('gsnet_rgb', 'small')``; a bare size means the default variant.

    Raises:
        InputError: the name is not ``<variant>_<size>`` with a registered variant and size.
    """
    if name in SIZES:
        return DEFAULT_VARIANT, name
    variant, _, size = name.rpartition("_")
    if variant in VARIANTS and size in SIZES:
        return variant, size
    raise InputError(f"unknown model {name!r}; known models: {list_models()}")


def list_models() -> list[str]:
    """Every registered ``<variant>_<size>`` name."""
    return [f"{v}_{s}" for v in VARIANTS for s in SIZES]


def model_config(name: str, overrides: dict[str, Any] | list[str] | None = None) -> EdgeGraspConfig:
    """Resolve a registry name (or a bare size) to a config, then apply overrides."""
    variant, size = split_name(name)
    data = merge_dicts(size_preset(size), VARIANTS[variant].switches)
    data["variant"], data["size"] = variant, size
    cfg = config_from_dict(EdgeGraspConfig, data)
    return apply_overrides(cfg, overrides or {})


def load_model_config(
    name_or_path: str | Path, overrides: dict[str, Any] | list[str] | None = None
) -> EdgeGraspConfig:
    """A registry name, or a YAML file with optional ``base: <registry name>`` plus overrides.

    A YAML file without ``base`` must describe the whole model (as a resolved config dumped by
    :func:`edgegrasp.utils.config.dump_yaml` does).
    """
    text = str(name_or_path)
    if not text.endswith((".yaml", ".yml")):
        return model_config(text, overrides)
    data = load_yaml(name_or_path)
    base = data.pop("base", None)
    cfg = model_config(base) if base else EdgeGraspConfig()
    cfg = apply_overrides(cfg, data)
    return apply_overrides(cfg, overrides or {})
