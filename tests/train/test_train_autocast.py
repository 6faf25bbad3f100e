"""The training step under autocast (bfloat16 on the CPU; a stand-in for CUDA AMP, which needs a GPU)."""

from __future__ import annotations

import pytest
import torch

from edgegrasp.models import build_model
from edgegrasp.train.config import load_train_config
from edgegrasp.train.dataset import GraspNetTrainDataset
from edgegrasp.train.samples import collate_samples
from edgegrasp.train.task import GraspTask

ALL_SEEDS = [
    "model.heads.graspness_threshold=-1e9",
    "model.heads.seeds_need_objectness=false",
    "model.seeds_on_graspable_map=false",
]


@pytest.mark.parametrize("name", ["edgegrasp_tiny", "edgegrasp_no_esea_tiny", "gsnet_resnet_tiny"])
def test_training_step_under_autocast(name, box_dataset):
    cfg = load_train_config("tiny", [f"model_name={name}", "augment.enabled=false", *ALL_SEEDS])
    batch = collate_samples([GraspNetTrainDataset(box_dataset, cfg, "train", augment=False)[0]])
    task = GraspTask(build_model(cfg.model), cfg)
    task.teacher_masks = True  # an untrained Ĝ never exceeds S1: voxelise the object so the UNet runs
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = task(batch)
    assert torch.isfinite(out["loss"]) and out["view"] > 0
    out["loss"].backward()
    assert all(p.grad is not None for p in task.parameters() if p.requires_grad)
