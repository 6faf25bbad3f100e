"""The corpus: shards of network images and labels, resumable, its recipe guarded."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from pretrain_recipes import TINY_CORPUS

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
    assert d["rgb"].shape == (3, 3, 64, 112) and d["rgb"].dtype == np.uint8
    assert d["geometry"].shape == (3, 5, 64, 112) and d["geometry"].dtype == np.float16
    assert d["depth"].shape == (3, 64, 112) and d["intrinsics"].shape == (3, 4)
    assert d["label"].shape == (3, 64, 112) and d["label"].dtype == np.uint8
    assert np.isfinite(d["geometry"].astype(np.float32)).all()
    # the plane channel: the table at ~0, objects above it (labelled pixels with depth, mostly > 1 cm)
    height = d["geometry"][:, 4].astype(np.float32) * 0.1
    table = (d["label"] == 0) & (d["depth"] > 0)
    assert np.median(np.abs(height[table])) < 0.005
    objects = (d["label"] > 0) & (d["depth"] > 0)
    assert np.mean(height[objects] > 0.01) > 0.5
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
    again, before = np.load(shard_path(other, CORPUS_SCENE_OFFSET)), np.load(first)
    for key in ("rgb", "geometry", "depth", "intrinsics", "label"):
        np.testing.assert_array_equal(again[key], before[key])


def test_corpus_refuses_another_recipe_in_its_folder(tiny_corpus):
    root, _ = tiny_corpus
    with pytest.raises(InputError, match="another recipe"):
        make_corpus(root, replace(TINY_CORPUS, views=4), progress=False)
    assert json.loads((root / CONFIG_FILE).read_text())["views"] == TINY_CORPUS.views


def test_a_corpus_grows_by_its_scene_count(tiny_corpus, tmp_path):
    import shutil

    root, _ = tiny_corpus
    grown = tmp_path / "grown"
    shutil.copytree(root, grown)
    r = make_corpus(grown, replace(TINY_CORPUS, scenes=4), progress=False)
    assert r["scenes_made"] == 1 and r["scenes_skipped"] == 3
    assert json.loads((grown / CONFIG_FILE).read_text())["scenes"] == 4
    # fewer scenes asked: nothing made, the record keeps the larger count
    assert make_corpus(grown, TINY_CORPUS, progress=False)["scenes_made"] == 0
    assert json.loads((grown / CONFIG_FILE).read_text())["scenes"] == 4
    _, train, val = corpus_shards(grown)
    assert len(train) == 3 and len(val) == 1


def test_not_a_corpus_is_named(tmp_path):
    with pytest.raises(InputError, match="not a pretraining corpus"):
        corpus_shards(tmp_path)


def test_shard_images_assemble_every_channel_set(tiny_corpus):
    from edgegrasp.pretrain.corpus import corpus_input_config, shard_images

    root, _ = tiny_corpus
    cfg, train, _ = corpus_shards(root)
    d = np.load(train[0])
    for channels, c in (("rgb", 3), ("rgb_geometry", 7), ("rgb_geometry_plane", 8)):
        images = shard_images(d, corpus_input_config(cfg, channels))
        assert images.shape == (3, c, 64, 112) and images.dtype == np.float32
    # the stored pieces give the network image of the frame within the uint8 / float16 storage steps
    assert images[:, 3:].max() == d["geometry"].astype(np.float32).max()


def test_network_label_takes_the_nearest_pixel_centre():
    label = np.arange(16, dtype=np.int32).reshape(4, 4)
    assert network_label(label, (2, 2)).tolist() == [[5, 7], [13, 15]]  # centres 1.0 and 3.0 of 0..3
    assert network_label(np.full((3, 3), 300), (1, 1)).tolist() == [[255]]


def test_held_out_corpus_is_scored_whole_and_refused_for_training(tiny_corpus, tmp_path):
    import shutil

    from pretrain_recipes import TINY_PRETRAIN

    from edgegrasp.pretrain.loop import pretrain

    root, _ = tiny_corpus
    # the tiny library holds seen objects only: a held-out pool it lacks is named
    with pytest.raises(InputError, match="no similar objects"):
        make_corpus(tmp_path / "none", replace(TINY_CORPUS, objects="similar"), progress=False)
    held = tmp_path / "similar"
    shutil.copytree(root, held)
    recipe = json.loads((held / CONFIG_FILE).read_text())
    (held / CONFIG_FILE).write_text(json.dumps({**recipe, "objects": "similar"}))
    cfg, train, val = corpus_shards(held)
    assert cfg.objects == "similar" and train == [] and len(val) == 3  # every shard is for scoring
    with pytest.raises(InputError, match="held-out corpus of similar objects"):
        pretrain(held, tmp_path / "run", TINY_PRETRAIN, progress=False)


def test_a_recipe_written_before_a_field_existed_still_resumes(tiny_corpus):
    root, _ = tiny_corpus
    path = root / CONFIG_FILE
    stored = json.loads(path.read_text())
    old = {k: v for k, v in stored.items() if k != "objects"}
    path.write_text(json.dumps(old))
    try:
        assert make_corpus(root, TINY_CORPUS, progress=False)["scenes_made"] == 0
    finally:
        path.write_text(json.dumps(stored))


def test_unknown_object_pool_is_named():
    with pytest.raises(InputError, match="corpus.objects"):
        replace(TINY_CORPUS, objects="test")


def test_a_corpus_from_before_look_versions_is_look_1_and_keeps_it_when_it_grows(tiny_corpus, tmp_path):
    import shutil

    from edgegrasp.pretrain.corpus import corpus_synth_config

    root, _ = tiny_corpus
    old = tmp_path / "old"
    shutil.copytree(root, old)
    stored = json.loads((old / CONFIG_FILE).read_text())
    assert stored["look"] == 2  # today's corpora record their look
    (old / CONFIG_FILE).write_text(json.dumps({k: v for k, v in stored.items() if k != "look"}))
    assert corpus_shards(old)[0].look == 1
    with pytest.raises(InputError, match="another recipe.*look"):
        make_corpus(old, replace(TINY_CORPUS, scenes=4), progress=False)
    assert make_corpus(old, replace(TINY_CORPUS, look=1), progress=False)["scenes_made"] == 0
    parts_off = corpus_synth_config(replace(TINY_CORPUS, look=1)).appearance.fixtures
    parts_on = corpus_synth_config(TINY_CORPUS).appearance.fixtures
    assert parts_off.profiles == (0, 0) and parts_off.base_plate_probability == 0
    assert parts_on.profiles[1] > 0 and parts_on.base_plate_probability > 0
    with pytest.raises(InputError, match="corpus.look"):
        replace(TINY_CORPUS, look=3)


def test_another_corpus_of_one_recipe_starts_at_its_first_scene(tiny_corpus, tmp_path):
    from edgegrasp.pretrain.corpus import scene_ids

    root, _ = tiny_corpus
    other = replace(TINY_CORPUS, scenes=1, first_scene=TINY_CORPUS.scenes)
    assert scene_ids(other) == [CORPUS_SCENE_OFFSET + TINY_CORPUS.scenes]
    make_corpus(tmp_path / "other", other, progress=False)
    a = np.load(shard_path(root, CORPUS_SCENE_OFFSET))
    b = np.load(shard_path(tmp_path / "other", CORPUS_SCENE_OFFSET + TINY_CORPUS.scenes))
    assert set(a.files) == set(b.files)
    assert not np.array_equal(a[a.files[0]], b[b.files[0]])  # another scene
    with pytest.raises(InputError, match="first_scene"):
        replace(TINY_CORPUS, first_scene=-1)
