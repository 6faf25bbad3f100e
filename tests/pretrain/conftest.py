"""A tiny pretraining corpus and run, made once per session (the tiny synth recipe, few small views)."""

from __future__ import annotations

import pytest
from pretrain_recipes import TINY_CORPUS, TINY_PRETRAIN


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


@pytest.fixture(scope="session")
def tiny_conv_run(tiny_corpus, tmp_path_factory):
    """The same run with the convolutional encoder (``--encoder conv``)."""
    from dataclasses import replace

    from edgegrasp.pretrain.loop import pretrain

    out = tmp_path_factory.mktemp("pretrain_conv")
    metrics = pretrain(tiny_corpus[0], out, replace(TINY_PRETRAIN, encoder="conv"), progress=False)
    return out, metrics
