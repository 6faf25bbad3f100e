"""Model configuration: one frozen dataclass per component (paper section IV; DESIGN §3).

Every constant of the paper is a named field here, with its unit; ``docs/model.md`` maps each one to
the equation it comes from and to the test that checks it. The defaults *are* the paper's network:
``EdgeGraspConfig()`` is ``edgegrasp_paper`` (``configs/model/paper.yaml`` names the size and nothing
else). Presets (``tiny``, ``small``, ``paper``) live in ``edgegrasp/configs/model/<size>.yaml``;
variants (``gsnet`` … ``edgegrasp``) are registered in :mod:`edgegrasp.models.registry`;
:func:`load_model_config` resolves a name or a YAML file plus ``a.b=value`` overrides.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from edgegrasp.errors import ConfigError
from edgegrasp.grasp.grid import GRASPNET_GRID, GraspGrid
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER
from edgegrasp.utils.config import check_bounds, check_fields, config_to_dict, is_number

IMAGENET_MEAN = (0.485, 0.456, 0.406)
"""Per-channel RGB mean (0–1 scale) that DINOv2 was trained with."""
IMAGENET_STD = (0.229, 0.224, 0.225)
"""Per-channel RGB standard deviation (0–1 scale) that DINOv2 was trained with."""
PAPER_IMAGE_ENCODER = "facebook/dinov2-base"
"""The paper's frozen ViT-B/14 (hub name; a local ``save_pretrained`` directory works too)."""
RGB_IMAGE_CHANNELS = 3
"""Colour channels of the network image."""
GEOMETRY_CHANNELS = 4
"""Extra channels of ``image_channels = rgb_geometry``: normal x, y, z and relative depth."""
PLANE_CHANNELS = 1
"""Further channel of ``rgb_geometry_plane``: height above the frame's dominant plane (the table)."""

ImageBranch = Literal["none", "dinov2", "cnn"]
Voxelize = Literal["all", "interior"]
PointFeatures = Literal["ones", "rgb", "rgb_cnn"]
FusionMode = Literal["none", "sum", "attention"]
AttentionKeys = Literal["window", "point"]
ImageChannels = Literal["rgb", "rgb_geometry", "rgb_geometry_plane"]
ImageEncoderKind = Literal["vit", "conv"]
IMAGE_ENCODER_KINDS = ("vit", "conv")
"""``image.kind``: the DINOv2 ViT (the paper's) or the convolutional encoder (``models.conv_encoder``)."""
IMAGE_CHANNEL_SETS = {
    "rgb": 0,
    "rgb_geometry": GEOMETRY_CHANNELS,
    "rgb_geometry_plane": GEOMETRY_CHANNELS + PLANE_CHANNELS,
}
"""Geometric channels after the RGB ones, per ``input.image_channels``."""


@dataclass(frozen=True)
class InputConfig:
    """What one frame becomes before the network (paper V.A.2, DESIGN §2).

    Attributes:
        num_points: N, points per frame after random down-sampling (paper: 25,000).
        image_height: H of the network image, pixels; a multiple of the largest feature stride (16).
        image_width: W of the network image, pixels; a multiple of 16.
        image_mean: RGB mean subtracted after scaling to 0–1 (ImageNet, as DINOv2 expects).
        image_std: RGB standard deviation divided out after subtracting the mean.
        image_channels: what the image branch sees: ``rgb`` (the paper) or ``rgb_geometry`` (RGB plus
            four channels computed from the depth image: surface normal x, y, z in the camera frame and
            depth relative to the frame's median, see ``models.inputs.geometry_image``), or
            ``rgb_geometry_plane`` (those and the height above the frame's dominant plane, the table:
            what makes an object an object on a table or in a bin, whatever it looks like).
        depth_channel_scale: the relative-depth channel is (z − median z) / this, metres; the
            plane-height channel is height / this.
        plane_height_range: (low, high) metres the height above the plane is clipped to before scaling:
            what lies below the table (a floor beyond its edge, 0.8 m down in a real frame) is "below",
            however far, and nothing on a table stands higher than ``high``; so a real frame's
            background cannot give the image branch values no synthetic view has.
    """

    num_points: int = 25_000
    image_height: int = 720
    image_width: int = 1280
    image_mean: tuple[float, float, float] = IMAGENET_MEAN
    image_std: tuple[float, float, float] = IMAGENET_STD
    image_channels: ImageChannels = "rgb"
    depth_channel_scale: float = 0.1
    plane_height_range: tuple[float, float] = (-0.05, 0.40)

    @property
    def num_image_channels(self) -> int:
        """Channels of the network image: 3, plus the geometric ones (:data:`IMAGE_CHANNEL_SETS`)."""
        return RGB_IMAGE_CHANNELS + IMAGE_CHANNEL_SETS[self.image_channels]

    def __post_init__(self) -> None:
        check_fields(self, "input", "num_points", "image_height", "image_width", gt=0)
        check_bounds("input.image_std", self.image_std, gt=0)
        if self.image_channels not in IMAGE_CHANNEL_SETS:
            raise ConfigError(
                f"input.image_channels must be one of {list(IMAGE_CHANNEL_SETS)}, got {self.image_channels!r}"
            )
        check_fields(self, "input", "depth_channel_scale", gt=0)
        low, high = self.plane_height_range
        check_bounds("input.plane_height_range[0]", low, lt=0)
        check_bounds("input.plane_height_range[1]", high, gt=0)


@dataclass(frozen=True)
class ImageEncoderConfig:
    """The image encoder: the DINOv2 vision transformer (paper IV.B: ViT-B/14, frozen), or with
    ``kind: conv`` the convolutional encoder of ``models.conv_encoder``.

    Attributes:
        pretrained: hub name (``facebook/dinov2-base``) or a local directory written by
            ``save_pretrained``; ``None`` builds a random-initialised ViT from the fields below.
        freeze: keep the ViT's weights fixed (paper: yes) and run it without gradients; ``None`` (the
            default) freezes it exactly when ``pretrained`` is set (:attr:`frozen`).
        hidden_size: token channels D (ViT-B: 768).
        num_layers: transformer blocks (ViT-B: 12).
        num_heads: attention heads (ViT-B: 12).
        mlp_ratio: MLP hidden size / D (ViT-B: 4).
        patch_size: patch side, pixels (DINOv2: 14).
        intermediate_layers: 1-based blocks whose (layer-normed) outputs become f1, f2, f3 of Eq. 1
            (for ``kind: conv``: 1-based stages, whose outputs are projected to D at the token stride).
        kind: ``vit`` (the DINOv2 ViT above) or ``conv``, the convolutional encoder of
            ``models.conv_encoder``: stride-2 stages straight to the token stride (which must be
            2^len(``conv_widths``)), then 1×1 projections to D = ``hidden_size``. It takes a pretrained
            encoder only from an ``edgegrasp pretrain`` checkpoint of the same kind; ``num_layers``,
            ``num_heads``, ``mlp_ratio`` and ``patch_size`` are the ViT's alone.
        conv_widths: channels of the conv encoder's stride-2 stages (``kind: conv`` only).
        conv_blocks: residual blocks of each stage after its stride-2 conv, one count per
            ``conv_widths`` entry (``kind: conv`` only; the first stage, at half the image's resolution,
            costs most per block: none there by default, as a ResNet's stem has none).
    """

    pretrained: str | None = None
    freeze: bool | None = None
    hidden_size: int = 768
    num_layers: int = 12
    num_heads: int = 12
    mlp_ratio: int = 4
    patch_size: int = 14
    intermediate_layers: tuple[int, int, int] = (4, 8, 12)
    kind: ImageEncoderKind = "vit"
    conv_widths: tuple[int, ...] = (32, 64, 128, 256)
    conv_blocks: tuple[int, ...] = (0, 1, 1, 1)

    def __post_init__(self) -> None:
        check_fields(self, "image", "hidden_size", "num_layers", "num_heads", "mlp_ratio", "patch_size", gt=0)
        if self.kind not in IMAGE_ENCODER_KINDS:
            raise ConfigError(f"image.kind must be one of {list(IMAGE_ENCODER_KINDS)}, got {self.kind!r}")
        if not self.conv_widths:
            raise ConfigError("image.conv_widths must be non-empty")
        check_bounds("image.conv_widths", self.conv_widths, gt=0)
        check_bounds("image.conv_blocks", self.conv_blocks, ge=0)
        if len(self.conv_blocks) != len(self.conv_widths):
            raise ConfigError(
                f"image.conv_blocks {self.conv_blocks}: one count per stage of image.conv_widths "
                f"{self.conv_widths}"
            )
        if self.kind == "vit" and self.hidden_size % self.num_heads:
            raise ConfigError(
                f"image.hidden_size {self.hidden_size} is not divisible by num_heads {self.num_heads}"
            )
        depth = self.num_layers if self.kind == "vit" else len(self.conv_widths)
        if any(not 1 <= i <= depth for i in self.intermediate_layers):
            what = "num_layers" if self.kind == "vit" else "the conv stages, len(conv_widths)"
            raise ConfigError(
                f"image.intermediate_layers {self.intermediate_layers} must lie in 1..{depth} ({what})"
            )

    @property
    def frozen(self) -> bool:
        """Whether the ViT is frozen: ``freeze``, or when unset, whether it is pretrained."""
        return self.freeze if self.freeze is not None else self.pretrained is not None


@dataclass(frozen=True)
class GraspableHeadConfig:
    """Graspable Head → graspable map Ĝ ∈ [0, 1] (paper IV.B) and the two thresholds on it.

    Attributes:
        channels: conv channels of the ResNet-style head.
        num_blocks: residual blocks at the token resolution (another one after each ×2 upsampling).
        interior_threshold: S1; points with Ĝ > S1 are the object interior, voxelised for Eq. 2 (0.98).
        graspable_threshold: S2; points with Ĝ > S2 are graspable points (seeds, F'_ext, edges) (0.1).
        from_pretrained: when ``image.pretrained`` is an ``edgegrasp pretrain`` checkpoint, start this
            head from the one trained there on Ĝ's own label (the paper trains it on a frozen encoder
            from scratch: ``false``). A head of another shape than the file's is an error.
    """

    channels: int = 256
    num_blocks: int = 2
    interior_threshold: float = 0.98
    graspable_threshold: float = 0.1
    from_pretrained: bool = True

    def __post_init__(self) -> None:
        check_fields(self, "graspable", "channels", "num_blocks", gt=0)
        if not 0.0 <= self.graspable_threshold <= self.interior_threshold <= 1.0:
            raise ConfigError(
                "graspable: need 0 ≤ graspable_threshold (S2) ≤ interior_threshold (S1) ≤ 1, got "
                f"S2={self.graspable_threshold}, S1={self.interior_threshold}"
            )


@dataclass(frozen=True)
class ExternalEdgeConfig:
    """External edge net N_ext (Eq. 1).

    Attributes:
        f_channels: channels of f1, f2, f3 (paper: 192, 384, 768).
        strides: their strides w.r.t. the network image (paper: H/4, H/8, H/16); the ViT token grid is
            put at the last one by resizing the image to (H/16·14, W/16·14) before the ViT.
    """

    f_channels: tuple[int, int, int] = (192, 384, 768)
    strides: tuple[int, int, int] = (4, 8, 16)

    def __post_init__(self) -> None:
        for i in range(3):
            check_bounds(f"external.f{i + 1}", self.f_channels[i], gt=0)
        s = self.strides
        if not (s[0] < s[1] < s[2]) or any(x & (x - 1) or x < 1 for x in s) or s[2] % s[0]:
            raise ConfigError(f"external.strides must be increasing powers of two, got {s}")


@dataclass(frozen=True)
class ImageCNNConfig:
    """Small ResNet-style CNN of the ``gsnet_resnet`` baseline (Table I "Graspness w. ResNet").

    Attributes:
        channels: channels of the stride-2 stages (the output is at stride 2^len(channels)).
        out_channels: per-point image features appended to the voxel features.
    """

    channels: tuple[int, ...] = (64, 128, 256)
    out_channels: int = 64

    def __post_init__(self) -> None:
        if not self.channels:
            raise ConfigError(f"cnn.channels must be non-empty and positive, got {self.channels}")
        check_bounds("cnn.channels", self.channels, gt=0)
        check_fields(self, "cnn", "out_channels", gt=0)


@dataclass(frozen=True)
class PointEncoderConfig:
    """Internal edge net N_int: sparse 3D ResUNet14 (MinkUNet14-style) on spconv (Eq. 2–3).

    Attributes:
        voxel_size: quantisation step of Eq. 2, metres (paper/GSNet: 0.005).
        voxelize: ``interior`` voxelises only points with Ĝ > S1 (EdgeGrasp's strategy); ``all``
            voxelises every point (GSNet and the no-strategy ablation).
        input_features: per-voxel input: ``ones`` (GSNet), ``rgb`` (Table I "w. RGB"), ``rgb_cnn``
            (RGB plus CNN image features, Table I "w. ResNet").
        init_dim: channels of conv0.
        planes: channels of the 8 stages (4 encoder, 4 decoder); GSNet: 32, 64, 128, 256, 192 ×4.
        conv0_kernel: kernel of the first sparse conv (GSNet: 5).
        propagation_neighbors: points that were not voxelised take the inverse-distance weighted
            features of this many nearest interior voxels (F'_int, DESIGN §3).
    """

    voxel_size: float = 0.005
    voxelize: Voxelize = "interior"
    input_features: PointFeatures = "ones"
    init_dim: int = 32
    planes: tuple[int, int, int, int, int, int, int, int] = (32, 64, 128, 256, 192, 192, 192, 192)
    conv0_kernel: int = 5
    propagation_neighbors: int = 3

    def __post_init__(self) -> None:
        check_fields(self, "point", "voxel_size", "init_dim", "conv0_kernel", "propagation_neighbors", gt=0)
        check_bounds("point.planes", self.planes, gt=0)


@dataclass(frozen=True)
class FusionConfig:
    """Edge spatial encoding attention (Eq. 4–6) or its ablations.

    Attributes:
        mode: ``attention`` (ESEA), ``sum`` (F'_int + F'_ext; Table II rows without ESEA), ``none``
            (point features only: the GSNet baselines).
        keys: token set of the cross-attention. ``window``: the query (F'_int + F_d of the point)
            attends to F_ext sampled on a window × window pixel grid around the point, each token with
            its own edge encoding (DESIGN §3 default). ``point``: it attends to two tokens only,
            F'_ext and F'_int at the point.
        window_size: side of the key window, samples (odd).
        window_stride_px: spacing of the window samples, pixels of the network image.
        num_heads: attention heads.
        pe_num_frequencies: K of Eq. 4, k = 0 … K−1 (paper: 10).
        mlp_ratio: hidden size / channels of the MLPs after the attention and in F_d.
    """

    mode: FusionMode = "attention"
    keys: AttentionKeys = "window"
    window_size: int = 3
    window_stride_px: float = 4.0
    num_heads: int = 8
    pe_num_frequencies: int = 10
    mlp_ratio: int = 2

    def __post_init__(self) -> None:
        check_fields(self, "fusion", "window_size", "window_stride_px", "num_heads", "pe_num_frequencies",
                     "mlp_ratio", gt=0)
        if self.window_size % 2 == 0:
            raise ConfigError(f"fusion.window_size must be odd, got {self.window_size}")


@dataclass(frozen=True)
class HeadsConfig:
    """GSNet heads (paper IV.D, reference D.3–D.4).

    Attributes:
        grid: the (view, angle, depth) grid the heads predict on, and the width clip: decoded widths lie in
            [0, ``grid.max_width``]. It must be the grid of the labels and the evaluator,
            :data:`GRASPNET_GRID` (300 views, 12 angles, depths 0.01 … 0.04 m, widths ≤ 0.10 m), which is
            its default: checked here, and an equal grid is replaced by that object, so that every config
            refers to the one spec. Configs written before this field (checkpoints, YAML, ``heads.num_views=``
            overrides) name it by the flat fields :data:`LEGACY_GRID_FIELDS`; :meth:`migrate_config_dict`
            turns them into ``grid``.
        num_seeds: M, seeds per frame after farthest point sampling (1024).
        graspness_threshold: a point is a seed candidate if its predicted graspness > this (0.1).
        seeds_need_objectness: a seed candidate must also be classified as an object (GSNet: yes).
        hidden_channels: hidden channels of the point-wise MLP heads (0 = feature channels).
        cylinder_radius: cylinder grouping radius, metres (0.05).
        cylinder_hmin: lower end of the cylinder along the approach axis, metres (−0.02).
        cylinder_hmax: upper end, metres (0.04).
        cylinder_samples: seeds grouped per cylinder (16).
        crop_channels: shared-MLP channels after grouping (GSNet: 256, 256).
        width_scale: the head regresses width × this (GSNet: 10).
        width_decode_factor: decoded width = factor × prediction / width_scale (GSNet: 1.2).
        grasp_height: height given to predicted grasps, metres (graspnetAPI's 0.02).
    """

    grid: GraspGrid = GRASPNET_GRID
    num_seeds: int = 1024
    graspness_threshold: float = 0.1
    seeds_need_objectness: bool = True
    hidden_channels: int = 0
    cylinder_radius: float = 0.05
    cylinder_hmin: float = -0.02
    cylinder_hmax: float = 0.04
    cylinder_samples: int = 16
    crop_channels: tuple[int, ...] = (256, 256)
    width_scale: float = 10.0
    width_decode_factor: float = 1.2
    grasp_height: float = GRASPNET_GRIPPER.height

    def __post_init__(self) -> None:
        positive = ("num_seeds", "cylinder_radius", "cylinder_samples", "width_scale", "width_decode_factor",
                    "grasp_height")
        check_fields(self, "heads", *positive, gt=0)
        if not self.cylinder_hmin < self.cylinder_hmax:
            raise ConfigError(
                f"heads: cylinder_hmin {self.cylinder_hmin} must be < hmax {self.cylinder_hmax}"
            )
        if not self.crop_channels:
            raise ConfigError(f"heads.crop_channels must be non-empty and positive, got {self.crop_channels}")
        check_bounds("heads.crop_channels", self.crop_channels, gt=0)
        check_bounds("heads.hidden_channels", self.hidden_channels, ge=0)
        self.grid.require(GRASPNET_GRID, "the heads' grid (model.heads.grid)")
        if self.grid == GRASPNET_GRID:  # the one spec itself, not an equal copy (a config read from a dict)
            object.__setattr__(self, "grid", GRASPNET_GRID)

    @classmethod
    def migrate_config_dict(cls, data: Mapping[str, Any], path: str) -> Mapping[str, Any]:
        """A heads mapping with the flat grid fields of older versions → one with ``grid``.

        ``num_views``, ``num_angles`` and ``max_width`` are the grid's fields of those names; ``num_depths``,
        ``depth_min`` and ``depth_step`` give its depths as ``depth_min + j·depth_step`` (the old
        parametrisation; one given alone keeps the others of the grid). They go on top of a ``grid`` given
        beside them (a stored config with a dotted override of an old field).

        Raises:
            ConfigError: ``num_depths`` not a whole number ≥ 1, ``depth_min`` / ``depth_step`` not numbers,
                ``grid`` not a mapping.
        """
        legacy = {k: data[k] for k in LEGACY_GRID_FIELDS if k in data}
        if not legacy:
            return data
        grid = data.get("grid", GRASPNET_GRID)
        grid = config_to_dict(grid) if isinstance(grid, GraspGrid) else grid
        if not isinstance(grid, Mapping):
            raise ConfigError(f"config {path}.grid: expected a mapping of the GraspGrid fields, got {grid!r}")
        grid = {**grid, **{k: legacy[k] for k in ("num_views", "num_angles", "max_width") if k in legacy}}
        if legacy.keys() & {"num_depths", "depth_min", "depth_step"}:
            grid["depths"] = _legacy_depths(grid.get("depths", GRASPNET_GRID.depths), legacy, path)
        rest = {k: v for k, v in data.items() if k not in legacy}
        return {**rest, "grid": grid}


LEGACY_GRID_FIELDS = ("num_views", "num_angles", "num_depths", "depth_min", "depth_step", "max_width")
"""The flat fields that held :attr:`HeadsConfig.grid` before it was one field (the shipped checkpoints and
any older ``config.yaml`` store them); read by :meth:`HeadsConfig.migrate_config_dict`."""


def _legacy_depths(depths: Any, legacy: Mapping[str, Any], path: str) -> list[float]:
    """``depth_min + j·depth_step``, j < ``num_depths`` (the depths the flat fields made, to the bit), each of
    the three taken from ``legacy`` where given, else from ``depths`` (the grid's)."""
    if isinstance(depths, str) or not isinstance(depths, Sequence) or len(depths) < 2:
        raise ConfigError(f"config {path}.grid.depths: expected at least two depths beside the old fields "
                          f"num_depths / depth_min / depth_step, got {depths!r}")
    num = legacy.get("num_depths", len(depths))
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise ConfigError(f"config {path}.num_depths must be a whole number ≥ 1, got {num!r}")
    first = legacy.get("depth_min", depths[0])
    step = legacy.get("depth_step", depths[1] - depths[0])
    for name, value in (("depth_min", first), ("depth_step", step)):
        if not is_number(value):
            raise ConfigError(f"config {path}.{name} must be a number (metres), got {value!r}")
    return (first + np.arange(num) * step).tolist()


@dataclass(frozen=True)
class EdgeGraspConfig:
    """The whole network. ``variant`` and ``size`` name the registry entry it was built from.

    Attributes:
        variant: registry variant name (``gsnet``, ``gsnet_rgb``, ``gsnet_resnet``,
            ``edgegrasp_no_strategy``, ``edgegrasp_no_esea``, ``edgegrasp``).
        size: preset name (``tiny``, ``small``, ``paper``) or ``custom``.
        image_branch: ``dinov2`` (EdgeGrasp), ``cnn`` (gsnet_resnet) or ``none`` (gsnet, gsnet_rgb).
        feature_channels: channels of F_ext, F_int and F_fused (paper: 256).
        seeds_on_graspable_map: seed candidates must also have Ĝ > S2 (needs the DINOv2 branch).
    """

    variant: str = "edgegrasp"
    size: str = "paper"
    image_branch: ImageBranch = "dinov2"
    feature_channels: int = 256
    seeds_on_graspable_map: bool = True
    input: InputConfig = field(default_factory=InputConfig)
    image: ImageEncoderConfig = field(
        default_factory=lambda: ImageEncoderConfig(pretrained=PAPER_IMAGE_ENCODER, freeze=True)
    )
    graspable: GraspableHeadConfig = field(default_factory=GraspableHeadConfig)
    external: ExternalEdgeConfig = field(default_factory=ExternalEdgeConfig)
    cnn: ImageCNNConfig = field(default_factory=ImageCNNConfig)
    point: PointEncoderConfig = field(default_factory=PointEncoderConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    heads: HeadsConfig = field(default_factory=HeadsConfig)

    def __post_init__(self) -> None:
        check_fields(self, "model", "feature_channels", gt=0)
        dino = self.image_branch == "dinov2"
        if self.point.voxelize == "interior" and not dino:
            raise ConfigError("model: point.voxelize='interior' needs Ĝ, i.e. image_branch='dinov2'")
        if self.fusion.mode != "none" and not dino:
            raise ConfigError(f"model: fusion.mode={self.fusion.mode!r} needs image_branch='dinov2'")
        if self.seeds_on_graspable_map and not dino:
            raise ConfigError("model: seeds_on_graspable_map needs Ĝ, i.e. image_branch='dinov2'")
        if (self.point.input_features == "rgb_cnn") != (self.image_branch == "cnn"):
            raise ConfigError(
                "model: point.input_features='rgb_cnn' goes with image_branch='cnn' (and only with it)"
            )
        if self.fusion.mode == "attention" and self.feature_channels % self.fusion.num_heads:
            raise ConfigError(
                f"model: feature_channels {self.feature_channels} not divisible by fusion.num_heads "
                f"{self.fusion.num_heads}"
            )
        largest = self.external.strides[-1]
        if dino and self.image.kind == "conv" and 2 ** len(self.image.conv_widths) != largest:
            raise ConfigError(
                f"model: image.kind='conv' with {len(self.image.conv_widths)} stride-2 stages "
                f"(image.conv_widths) reaches stride {2 ** len(self.image.conv_widths)}, not the token "
                f"stride external.strides[-1] = {largest}"
            )
        if self.input.image_height % largest or self.input.image_width % largest:
            raise ConfigError(
                f"model: the network image {self.input.image_width}x{self.input.image_height} must be a "
                f"multiple of the largest feature stride {largest}"
            )
