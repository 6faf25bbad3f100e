"""The one builder: a config (or a registry name) → an :class:`EdgeGrasp` network.

This is the only place that wires sizes between components (code anchors, rule 3); every component
reads its channel counts from here or from an encoder's ``feature_info``.
"""

from __future__ import annotations

from typing import Any

from edgegrasp.errors import InputError
from edgegrasp.models.config import EdgeGraspConfig
from edgegrasp.models.edge_attention import EdgeSpatialAttention, SumFusion
from edgegrasp.models.edgegrasp import EdgeGrasp
from edgegrasp.models.external_edge import ExternalEdgeNet
from edgegrasp.models.graspable_head import GraspableHead
from edgegrasp.models.heads import ApproachHead, CylinderGroup, GraspablePointHead, ScoreWidthHead
from edgegrasp.models.image_checkpoint import is_image_checkpoint, read_image_checkpoint
from edgegrasp.models.image_cnn import ImageCNN
from edgegrasp.models.image_encoder import build_image_encoder
from edgegrasp.models.point_encoder import PointEncoder
from edgegrasp.models.point_features import OnesPointFeatures, RGBCNNPointFeatures, RGBPointFeatures
from edgegrasp.models.registry import model_config
from edgegrasp.models.spconv_backend import install as install_spconv_fixes


def load_pretrained_graspable_head(head: GraspableHead, cfg: EdgeGraspConfig) -> None:
    """Load the Graspable Head of the ``image.pretrained`` pretrain checkpoint into ``head``.

    Raises:
        InputError: the file's head has another shape (``graspable.channels`` / ``num_blocks``).
    """
    saved = read_image_checkpoint(cfg.image.pretrained)["graspable_head"]
    want = {"channels": cfg.graspable.channels, "num_blocks": cfg.graspable.num_blocks}
    got = {k: saved[k] for k in want}
    if got != want:
        raise InputError(
            f"image.pretrained={cfg.image.pretrained!r}: its Graspable Head is {got}, the model's {want} "
            "(set graspable.from_pretrained=false to train a new one)"
        )
    head.load_state_dict(saved["state_dict"], strict=True)


def build_model(cfg: EdgeGraspConfig, use_pretrained: bool = True) -> EdgeGrasp:
    """Build the network that ``cfg`` describes.

    Args:
        cfg: resolved model config.
        use_pretrained: load ``cfg.image.pretrained`` weights; False builds the same architecture
            randomly initialised (when a checkpoint will overwrite every weight).
    """
    install_spconv_fixes()  # the sparse UNet's CPU fixes (idempotent)
    c = cfg.feature_channels
    image_encoder = graspable_head = external = fusion = None
    if cfg.image_branch == "dinov2":
        image_encoder = build_image_encoder(
            cfg.image,
            token_stride=cfg.external.strides[-1],
            use_pretrained=use_pretrained,
            in_channels=cfg.input.num_image_channels,
            inputs=cfg.input,
        )
        d = image_encoder.feature_info[-1]["num_chs"]
        graspable_head = GraspableHead(
            d,
            cfg.graspable.channels,
            cfg.graspable.num_blocks,
            token_stride=cfg.external.strides[-1],
            out_stride=cfg.external.strides[0],
        )
        if use_pretrained and cfg.graspable.from_pretrained and is_image_checkpoint(cfg.image.pretrained):
            load_pretrained_graspable_head(graspable_head, cfg)
        if cfg.fusion.mode != "none":
            external = ExternalEdgeNet(d, cfg.external.f_channels, cfg.external.strides, c)
            fusion = EdgeSpatialAttention(c, cfg.fusion) if cfg.fusion.mode == "attention" else SumFusion()
    if cfg.point.input_features == "rgb_cnn":  # the config allows it with image_branch='cnn' only
        point_features = RGBCNNPointFeatures(ImageCNN(cfg.cnn.channels, cfg.cnn.out_channels))
    else:
        point_features = {"ones": OnesPointFeatures, "rgb": RGBPointFeatures}[cfg.point.input_features]()
    point_encoder = PointEncoder(cfg.point, point_features.out_channels, c)
    h = cfg.heads
    crop = CylinderGroup(
        c, h.crop_channels, h.cylinder_radius, h.cylinder_hmin, h.cylinder_hmax, h.cylinder_samples
    )
    return EdgeGrasp(
        cfg,
        point_encoder=point_encoder,
        point_head=GraspablePointHead(c, h.hidden_channels or c),
        approach_head=ApproachHead(c, h.grid.num_views),
        crop=crop,
        score_width=ScoreWidthHead(crop.out_channels, h.grid.num_angles, h.grid.num_depths),
        image_encoder=image_encoder,
        graspable_head=graspable_head,
        external_edge=external,
        fusion=fusion,
        point_features=point_features,
    )


def create_model(
    name: str, overrides: dict[str, Any] | list[str] | None = None, use_pretrained: bool = True
) -> EdgeGrasp:
    """Build a registered model by name (``edgegrasp_small``, ``gsnet_tiny``, …) with overrides."""
    return build_model(model_config(name, overrides), use_pretrained=use_pretrained)
