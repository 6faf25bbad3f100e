"""The tiny corpus and pretraining recipes of these tests (imported by name: unique module name)."""

from __future__ import annotations

from edgegrasp.pretrain.config import CorpusConfig, PretrainConfig

TINY_CORPUS = CorpusConfig(
    synth_preset="tiny", scenes=3, views=3, width=224, height=126, model="edgegrasp_tiny", val_every=3
)
"""3 scenes (the third held out) × 3 views, network images of the tiny model (7 × 64 × 112)."""
TINY_PRETRAIN = PretrainConfig(
    steps=40, batch_size=4, lr=2e-3, warmup_steps=5, checkpoint_every=20, val_images=3, color_jitter=0.1
)
