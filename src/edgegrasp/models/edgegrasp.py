"""The composed network (paper Fig. 3) with a staged, pure forward.

``forward_seeds(inputs)``: image branch (DINOv2 → Ĝ and F_ext), point branch (Eq. 2–3 → F'_int),
fusion (Eq. 4–6 or a sum, or nothing for the GSNet baselines), objectness/graspness per point, seed
selection (graspness > 0.1 [and Ĝ > S2] → FPS to M) and approach-view scores.
``forward_grasps(seeds, view_indices)``: cylinder grouping along the given views, score and width for
12 angles × 4 depths. Training picks the views between the two stages (``edgegrasp.train.task``);
inference takes the argmax (:meth:`EdgeGrasp.forward`). No labels ever enter the model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from edgegrasp.geometry.views import views_to_rotation
from edgegrasp.models.config import EdgeGraspConfig
from edgegrasp.models.edge_attention import EdgeSpatialAttention, ExternalFeatures
from edgegrasp.models.inputs import ModelInputs
from edgegrasp.models.sampling import farthest_point_sample, sample_pixels

OBJECT_CLASS = 1
"""Objectness class index of 'object'."""
LEGACY_KEY_PREFIXES = (("image_cnn.", "point_features.cnn."),)
"""State-dict prefixes renamed since checkpoints were first written (old, new): the CNN of
``gsnet_resnet`` moved into its point-feature module. Old checkpoints load unchanged."""


def renamed_legacy_key(key: str, prefix: str = "") -> str:
    """Today's name of a state-dict key written by an earlier version (:data:`LEGACY_KEY_PREFIXES`)."""
    for old, new in LEGACY_KEY_PREFIXES:
        if key.startswith(prefix + old):
            return prefix + new + key[len(prefix + old) :]
    return key


@dataclass(frozen=True)
class SeedOutputs:
    """Stage 1 outputs.

    Attributes:
        graspable_logits: (B, 1, H, W) logits of Ĝ, or None without the DINOv2 branch.
        point_graspable: (B, N) Ĝ at each point's pixel, or None.
        objectness_logits: (B, 2, N) per-point objectness logits.
        graspness: (B, N) predicted point graspness.
        seed_indices: (B, M) int64 indices of the seeds into the N points.
        seed_valid: (B, M) bool; False for padding when fewer than M distinct candidates exist.
        seed_xyz: (B, M, 3) seed positions, metres, camera frame.
        seed_features: (B, C, M) seed features (with the approach head's residual added).
        view_logits: (B, M, V) approach-view scores.
    """

    graspable_logits: torch.Tensor | None
    point_graspable: torch.Tensor | None
    objectness_logits: torch.Tensor
    graspness: torch.Tensor
    seed_indices: torch.Tensor
    seed_valid: torch.Tensor
    seed_xyz: torch.Tensor
    seed_features: torch.Tensor
    view_logits: torch.Tensor


@dataclass(frozen=True)
class GraspOutputs:
    """Stage 2 outputs.

    Attributes:
        view_indices: (B, M) int64 chosen approach view per seed.
        rotations: (B, M, 3, 3) gripper frame of that view at in-plane angle 0 (columns: approach,
            closing, height).
        scores: (B, M, A, D) predicted grasp scores per angle and depth bin.
        widths: (B, M, A, D) predicted widths × ``heads.width_scale``.
    """

    view_indices: torch.Tensor
    rotations: torch.Tensor
    scores: torch.Tensor
    widths: torch.Tensor


class EdgeGrasp(nn.Module):
    """EdgeGrasp and its baselines; which sub-modules exist is decided by :func:`build_model`.

    Args:
        cfg: the resolved model config.
        point_encoder: N_int with F'_int propagation.
        point_head, approach_head, crop, score_width: GSNet heads.
        point_features: inputs → (B, N, C_in) per-point voxel features (ones, RGB, or RGB + the small CNN
            of ``gsnet_resnet``; :mod:`edgegrasp.models.point_features`).
        image_encoder, graspable_head, external_edge: the DINOv2 branch (None for the GSNet baselines).
        fusion: ESEA or the sum, called as ``fusion(F'_int, ExternalFeatures, pixels, point_mask)`` (None
            when there is no image branch to fuse).
    """

    def __init__(
        self,
        cfg: EdgeGraspConfig,
        point_encoder: nn.Module,
        point_head: nn.Module,
        approach_head: nn.Module,
        crop: nn.Module,
        score_width: nn.Module,
        point_features: nn.Module,
        image_encoder: nn.Module | None = None,
        graspable_head: nn.Module | None = None,
        external_edge: nn.Module | None = None,
        fusion: nn.Module | None = None,
    ) -> None:
        super().__init__()
        self.cfg = cfg
        self.image_encoder = image_encoder
        self.graspable_head = graspable_head
        self.external_edge = external_edge
        self.point_features = point_features
        self.point_encoder = point_encoder
        self.fusion = fusion
        self.point_head = point_head
        self.approach_head = approach_head
        self.crop = crop
        self.score_width = score_width
        views = cfg.heads.grid.views()  # the grid's cached views, as decoding reads them
        rotations = views_to_rotation(-views, np.zeros(len(views)))  # approach = −view, angle 0
        self.register_buffer("template_views", torch.tensor(views, dtype=torch.float32), persistent=False)
        self.register_buffer("view_rotations", torch.from_numpy(rotations).float(), persistent=False)

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs) -> None:
        """Rename :data:`LEGACY_KEY_PREFIXES` first, so that checkpoints of earlier versions load."""
        for key in list(state_dict):
            new = renamed_legacy_key(key, prefix)
            if new != key:
                state_dict[new] = state_dict.pop(key)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    # ------------------------------------------------------------------ inference
    def external_features_only_gathered(self) -> bool:
        """Whether F_ext reaches nothing but ESEA's window keys, which gather (pixel, channel) rows: then its
        memory layout cannot change a number, and ``ExternalEdgeNet.channels_last_output`` is safe."""
        fusion = self.fusion
        return isinstance(fusion, EdgeSpatialAttention) and fusion.cfg.keys == "window"

    def prepare_for_inference(self) -> EdgeGrasp:
        """Eval mode, and the memory layout this network may use for inference: where
        :meth:`external_features_only_gathered`, F_ext is let come back channels-last (the same grasps,
        ~60 ms sooner on the CPU; ``external_edge.py``). Returns ``self``, like ``eval()``."""
        self.eval()
        if self.external_edge is not None and self.external_features_only_gathered():
            self.external_edge.channels_last_output = True  # same numbers, faster (external_edge.py)
        return self

    # ------------------------------------------------------------------ stage 1
    def forward_seeds(
        self,
        inputs: ModelInputs,
        interior_mask: torch.Tensor | None = None,
        graspable_mask: torch.Tensor | None = None,
        graspable_region: torch.Tensor | None = None,
        seed_mask: torch.Tensor | None = None,
    ) -> SeedOutputs:
        """Stage 1: everything up to the seeds and their view scores.

        Args:
            inputs: batched network inputs.
            interior_mask: optional (B, N) bool that replaces Ĝ > S1 as the voxelised set of Eq. 2;
                ignored when all points are voxelised.
            graspable_mask: optional (B, N) bool that replaces Ĝ > S2 as the graspable points (those
                fused with F_ext and allowed as seeds).
            graspable_region: optional (B, H, W) bool that replaces Ĝ > S2 as the graspable *region* of
                the network image, whose edge d_edge measures (ESEA).
            seed_mask: optional (B, N) bool: only these points may become seeds (a target object's
                points: every seed on it, the features still computed from the whole scene); None: any.

        Teacher forcing (training, full-size benchmarks) passes the ground truth through these three;
        no label ever enters through ``inputs``. Without overrides the points and the region are one
        thresholding of one map (Ĝ > S2 at the point's pixel / at every pixel). A teacher that replaces
        the points should replace the region with the same ground truth (e.g. the graspable-object mask
        at the network size): with ``graspable_mask`` alone, the fused points are the teacher's but
        d_edge is still measured to the edge of the *predicted* region.
        """
        cfg = self.cfg
        b, n, _ = inputs.points.shape
        g_logits, g_points, ext, graspable = self._image_branch(inputs, graspable_mask, graspable_region)
        if cfg.point.voxelize == "all":
            voxel_mask = torch.ones(b, n, dtype=torch.bool, device=inputs.points.device)
        else:
            voxel_mask = (
                interior_mask if interior_mask is not None else g_points > cfg.graspable.interior_threshold
            )
        f_int = self.point_encoder(inputs.points, self.point_features(inputs), voxel_mask)  # (B, N, C)
        fused = f_int if self.fusion is None else self.fusion(f_int, ext, inputs.pixels, graspable)
        features = fused.transpose(1, 2)  # (B, C, N)

        obj_logits, graspness = self.point_head(features)
        candidates = graspness > cfg.heads.graspness_threshold
        if cfg.heads.seeds_need_objectness:
            candidates &= obj_logits.argmax(dim=1) == OBJECT_CLASS
        if cfg.seeds_on_graspable_map:
            candidates &= graspable
        if seed_mask is not None:
            candidates &= seed_mask
        seed_idx, seed_valid = farthest_point_sample(inputs.points, candidates, cfg.heads.num_seeds)
        seed_xyz = torch.gather(inputs.points, 1, seed_idx.unsqueeze(-1).expand(-1, -1, 3))
        seed_feat = torch.gather(features, 2, seed_idx.unsqueeze(1).expand(-1, features.shape[1], -1))
        view_logits, seed_feat = self.approach_head(seed_feat)
        return SeedOutputs(
            g_logits, g_points, obj_logits, graspness, seed_idx, seed_valid, seed_xyz, seed_feat, view_logits
        )

    def _image_branch(
        self, inputs: ModelInputs, graspable_mask: torch.Tensor | None, graspable_region: torch.Tensor | None
    ) -> tuple[torch.Tensor | None, torch.Tensor | None, ExternalFeatures | None, torch.Tensor | None]:
        """The image branch of stage 1: Ĝ's logits (B, 1, H, W), Ĝ at the points (B, N), F_ext with its
        graspable region (None without the external edge net), and the graspable points (B, N) bool (Ĝ > S2
        unless ``graspable_mask`` replaces them); all None without an image encoder."""
        if self.image_encoder is None:
            return None, None, None, None
        feats = self.image_encoder(inputs.image)
        g_logits = self.graspable_head(feats.last, inputs.image_size)  # (B, 1, H, W)
        g_map = torch.sigmoid(g_logits)
        g_points = sample_pixels(g_map, inputs.pixels)[..., 0]  # (B, N)
        s2 = self.cfg.graspable.graspable_threshold
        graspable = graspable_mask if graspable_mask is not None else g_points > s2
        ext = None
        if self.external_edge is not None:
            region = graspable_region if graspable_region is not None else g_map[:, 0] > s2
            ext = ExternalFeatures(self.external_edge(feats.intermediates), region)  # F_ext (B, C, H, W)
        return g_logits, g_points, ext, graspable

    # ------------------------------------------------------------------ stage 2
    def forward_grasps(self, seeds: SeedOutputs, view_indices: torch.Tensor) -> GraspOutputs:
        """Stage 2: group along the given views and predict scores and widths.

        Args:
            seeds: stage 1 outputs.
            view_indices: (B, M) int64 approach view per seed (argmax at inference, chosen by the
                training task during training).
        """
        rotations = self.view_rotations[view_indices]  # (B, M, 3, 3)
        grouped = self.crop(seeds.seed_xyz, seeds.seed_features, rotations, seeds.seed_valid)
        scores, widths = self.score_width(grouped)
        return GraspOutputs(view_indices, rotations, scores, widths)

    @staticmethod
    def predicted_views(seeds: SeedOutputs) -> torch.Tensor:
        """(B, M) argmax of the view scores (inference)."""
        return seeds.view_logits.argmax(dim=-1)

    def forward(self, inputs: ModelInputs,
                seed_mask: torch.Tensor | None = None) -> tuple[SeedOutputs, GraspOutputs]:
        """Inference: both stages with the predicted views (``seed_mask``: see :meth:`forward_seeds`)."""
        seeds = self.forward_seeds(inputs, seed_mask=seed_mask)
        return seeds, self.forward_grasps(seeds, self.predicted_views(seeds))
