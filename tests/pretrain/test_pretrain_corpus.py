"""The corpus: shards of network images and labels, resumable, its recipe guarded."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from conftest import TINY_CORPUS
from edgegrasp.errors import InputError
from edgegrasp.pretrain.config import CORPUS_SCENE_OFFSET
from edgegrasp.pretrain.corpus import CONFIG_FILE, corpus_shards, make_corpus, network_label, shard_path


def test_corpus_shards_hold_network_images_and_labels(tiny_corpus):
    root, summary = tiny_corpus
    assert summary["scenes_made"] == 3 and summary["views_made"] == 9
    cfg, train, val = corpus_shards(root)
    assert cfg == TINY_CORPUS
    assert [p.name for p in val] == [f"scene_{CORPUS_SCENE_OFFSET + 2:06d}.npz"]  # every 3rd scene held out
    assert len(train) == 2
    d = np.load(train[0])
    assert d["image"].shape == (3, 7, 64, 112) and d["image"].dtype == np.float16
    assert d["label"].shape == (3, 64, 112) and d["label"].dtype == np.uint8
    assert np.isfinite(d["image"].astype(np.float32)).all()
    assert (d["label"] > 0).any(), "no object pixel in a scene's views"
    assert (d["label"] == 0).any(), "no background pixel"


def test_corpus_resumes_and_remakes_a_lost_shard_identically(tiny_corpus, tmp_path):
    root, _ = tiny_corpus
    again = make_corpus(root, TINY_CORPUS, progress=False)
    assert again["scenes_made"] == 0 and again["scenes_skipped"] == 3
    # a killed run's lost shard, made again in another folder: the same bytes (seeded, one machine)
    other = tmp_path / "c"
    one = replace(TINY_CORPUS, scenes=1)
    make_corpus(other, one, progress=False)
    first = shard_path(root, CORPUS_SCENE_OFFSET)
    np.testing.assert_array_equal(
        np.load(shard_path(other, CORPUS_SCENE_OFFSET))["label"], np.load(first)["label"]
    )
    np.testing.assert_array_equal(
        np.load(shard_path(other, CORPUS_SCENE_OFFSET))["image"], np.load(first)["image"]
    )


def test_corpus_refuses_another_recipe_in_its_folder(tiny_corpus):
    root, _ = tiny_corpus
    with pytest.raises(InputError, match="another recipe"):
        make_corpus(root, replace(TINY_CORPUS, views=4), progress=False)
    assert json.loads((root / CONFIG_FILE).read_text())["views"] == TINY_CORPUS.views


def test_not_a_corpus_is_named(tmp_path):
    with pytest.raises(InputError, match="not a pretraining corpus"):
        corpus_shards(tmp_path)


def test_network_label_takes_the_nearest_pixel_centre():
    label = np.arange(16, dtype=np.int32).reshape(4, 4)
    assert network_label(label, (2, 2)).tolist() == [[5, 7], [13, 15]]  # centres 1.0 and 3.0 of 0..3
    assert network_label(np.full((3, 3), 300), (1, 1)).tolist() == [[255]]
