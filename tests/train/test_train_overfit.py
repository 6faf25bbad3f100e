"""The ``tiny`` model overfits one synthetic frame: the loss falls at least 5× within a fixed budget.

Every point is made a seed candidate (graspness threshold −∞, no objectness or Ĝ gate) so that all
loss terms are active from the first step and the supervised set does not change while training.
"""

from __future__ import annotations

import torch

from edgegrasp.models import build_model
from edgegrasp.train.config import load_train_config
from edgegrasp.train.dataset import GraspNetTrainDataset
from edgegrasp.train.samples import collate_samples
from edgegrasp.train.task import GraspTask

STEPS = 60
REQUIRED_DROP = 5.0
OVERRIDES = [
    "augment.enabled=false",
    "optim.lr=0.003",
    "model.heads.graspness_threshold=-1e9",
    "model.heads.seeds_need_objectness=false",
    "model.seeds_on_graspable_map=false",
]


def test_tiny_overfits_one_frame(box_dataset):
    cfg = load_train_config("tiny", OVERRIDES)
    batch = collate_samples([GraspNetTrainDataset(box_dataset, cfg, "train", augment=False)[0]])
    task = GraspTask(build_model(cfg.model), cfg).train()
    optimizer = torch.optim.Adam(task.parameters(), lr=cfg.optim.lr)
    losses = []
    for _ in range(STEPS):
        out, diagnostics = task(batch, with_diagnostics=True)
        optimizer.zero_grad()
        out["loss"].backward()
        optimizer.step()
        losses.append(float(out["loss"].detach()))
        assert diagnostics["seeds_valid"] == cfg.model.heads.num_seeds
    assert losses[-1] * REQUIRED_DROP <= losses[0], f"loss {losses[0]:.3f} -> {losses[-1]:.3f}"
    assert out["view"] > 0 and out["score"] >= 0
