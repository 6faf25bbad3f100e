"""Test models: a ``tiny`` network from the registry (fixed seed) whose seed gates are opened by hand.

An untrained network's objectness / graspness / Ĝ are arbitrary and often select no seed at all, which
would test nothing downstream; :func:`open_seed_gates` makes every point a seed candidate (only the last
layers of the two gating heads change), :func:`close_seed_gates` makes none.
"""

from __future__ import annotations

import torch

from edgegrasp.models.build import create_model
from edgegrasp.models.edgegrasp import OBJECT_CLASS, EdgeGrasp

FALLBACK_MODEL = "edgegrasp_tiny"
MODEL_SEED = 0
GATE_LOGIT = 8.0
"""Logit bias that opens a gate: sigmoid(8) = 0.9997 > S1 = 0.98, objectness margin e^16."""
GRASPNESS_OPEN = 1.0
"""Constant graspness of an opened model (> the 0.1 seed threshold)."""


def open_seed_gates(model: EdgeGrasp) -> EdgeGrasp:
    """Make every point a seed candidate: Ĝ ≈ 1 (all interior and graspable), objectness = object,
    graspness = 1. Only the last layers of the two gating heads change; all other weights stay random."""
    with torch.no_grad():
        if model.graspable_head is not None:
            model.graspable_head.out.weight.zero_()
            model.graspable_head.out.bias.fill_(GATE_LOGIT)
        last = model.point_head.mlp[-1]
        last.weight.zero_()
        last.bias.zero_()
        last.bias[OBJECT_CLASS] = GATE_LOGIT
        last.bias[1 - OBJECT_CLASS] = -GATE_LOGIT
        last.bias[2] = GRASPNESS_OPEN
    return model


def close_seed_gates(model: EdgeGrasp) -> EdgeGrasp:
    """The opposite: every point is background, so the model finds no graspable point."""
    open_seed_gates(model)
    with torch.no_grad():
        last = model.point_head.mlp[-1]
        last.bias[OBJECT_CLASS], last.bias[1 - OBJECT_CLASS] = -GATE_LOGIT, GATE_LOGIT
    return model


def fallback_model() -> EdgeGrasp:
    torch.manual_seed(MODEL_SEED)
    return open_seed_gates(create_model(FALLBACK_MODEL, use_pretrained=False)).eval()


__all__ = ["close_seed_gates", "fallback_model", "open_seed_gates"]
