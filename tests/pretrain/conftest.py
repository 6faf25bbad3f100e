"""A tiny pretraining corpus and run, made once per session (the tiny synth recipe, few small views)."""

from __future__ import annotations

import pytest

from edgegrasp.pretrain.config import CorpusConfig, PretrainConfig

TINY_CORPUS = CorpusConfig(
    synth_preset="tiny", scenes=3, views=3, width=224, height=126, model="edgegrasp_tiny", val_every=3
)
"""3 scenes (the third held out) × 3 views, network images of the tiny model (7 × 64 × 112)."""
TINY_PRETRAIN = PretrainConfig(
    steps=40, batch_size=4, lr=2e-3, warmup_steps=5, checkpoint_every=20, val_images=3, color_jitter=0.1
)


@pytest.fixture(scope="session")
def tiny_corpus(tmp_path_factory):
    from edgegrasp.pretrain.corpus import make_corpus

    root = tmp_path_factory.mktemp("corpus")
    summary = make_corpus(root, TINY_CORPUS, workers=1, progress=False)
    return root, summary


@pytest.fixture(scope="session")
def tiny_run(tiny_corpus, tmp_path_factory):
    from edgegrasp.pretrain.loop import pretrain

    out = tmp_path_factory.mktemp("pretrain")
    metrics = pretrain(tiny_corpus[0], out, TINY_PRETRAIN, progress=False)
    return out, metrics
