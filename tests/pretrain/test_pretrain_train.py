"""Pretraining end to end on the tiny corpus; the full model takes the encoder frozen, as the paper does."""

from __future__ import annotations

import csv
import json
from dataclasses import replace

import numpy as np
import pytest
import torch
from pretrain_recipes import TINY_PRETRAIN

from edgegrasp.errors import ConfigError, InputError
from edgegrasp.models.build import build_model
from edgegrasp.models.checkpoint import load_checkpoint, save_checkpoint
from edgegrasp.models.conv_encoder import ConvEncoder
from edgegrasp.models.image_checkpoint import IMAGE_CHECKPOINT_FORMAT, encoder_kind, read_image_checkpoint
from edgegrasp.models.registry import model_config
from edgegrasp.pretrain.loop import ENCODER_FILE, LAST_CHECKPOINT, SCALARS_FILE, pretrain
from edgegrasp.pretrain.targets import boundary_target, graspable_target


def _losses(out):
    with open(out / SCALARS_FILE) as f:
        return [float(r["loss"]) for r in csv.DictReader(f)]


def test_pretraining_loss_falls_and_writes_its_files(tiny_run):
    out, metrics = tiny_run
    losses = _losses(out)
    assert len(losses) == TINY_PRETRAIN.steps // 10
    assert losses[-1] < 0.8 * losses[0], f"loss did not fall: {losses}"
    assert (out / LAST_CHECKPOINT).is_file() and (out / ENCODER_FILE).is_file()
    assert metrics["step"] == TINY_PRETRAIN.steps and 0 <= metrics["ece"] <= 1
    assert set(metrics["s1"]) == {"threshold", "precision", "recall", "coverage"}


def test_a_run_is_not_overwritten_and_resumes(tiny_corpus, tiny_run, tmp_path):
    out, _ = tiny_run
    with pytest.raises(InputError, match="--resume"):
        pretrain(tiny_corpus[0], out, TINY_PRETRAIN, progress=False)
    with pytest.raises(InputError, match="own settings"):
        pretrain(tiny_corpus[0], out, replace(TINY_PRETRAIN, lr=1e-4), resume=True, progress=False)
    half = tmp_path / "half"
    pretrain(tiny_corpus[0], half, replace(TINY_PRETRAIN, steps=20), progress=False)
    state = torch.load(half / LAST_CHECKPOINT, weights_only=True)
    assert state["step"] == 20
    done = pretrain(tiny_corpus[0], half, replace(TINY_PRETRAIN, steps=20), resume=True, progress=False)
    assert done == {}  # nothing left to do: no step, no new checkpoint
    # a finished run goes on with more steps (the schedule re-planned); fewer than reached is refused
    with pytest.raises(InputError, match="at step 20"):
        pretrain(tiny_corpus[0], half, replace(TINY_PRETRAIN, steps=10), resume=True, progress=False)
    pretrain(tiny_corpus[0], half, replace(TINY_PRETRAIN, steps=30, checkpoint_every=5, threads=1),
             resume=True, progress=False)  # threads too: how the same arithmetic is scheduled here
    assert torch.load(half / LAST_CHECKPOINT, weights_only=True)["step"] == 30


def _frozen_model(encoder_path, **overrides):
    over = ["input.image_channels=rgb_geometry_plane", f"image.pretrained={encoder_path}"]
    over += [f"{k}={v}" for k, v in overrides.items()]
    return build_model(model_config("edgegrasp_tiny", over))


def test_full_model_loads_the_encoder_and_head_and_keeps_the_encoder_frozen(tiny_run):
    out, _ = tiny_run
    saved = read_image_checkpoint(out / ENCODER_FILE)
    model = _frozen_model(out / ENCODER_FILE)
    assert model.cfg.image.frozen
    for name, value in saved["vit"].items():
        torch.testing.assert_close(model.image_encoder.vit.state_dict()[name], value, rtol=0, atol=0)
    _assert_frozen_through_a_training_step(model, saved)


def _assert_frozen_through_a_training_step(model, saved):
    """The file's Graspable Head is loaded; the encoder needs no gradient and stays bit-identical through
    a full training step (AdamW at a high rate), while the head learns."""
    from edgegrasp.train.config import TrainConfig
    from edgegrasp.train.task import GraspTask
    from helpers.box_frames import box_frame, train_batch_from_frames

    for name, value in saved["graspable_head"]["state_dict"].items():
        torch.testing.assert_close(model.graspable_head.state_dict()[name], value, rtol=0, atol=0)
    assert not any(p.requires_grad for p in model.image_encoder.parameters())
    before = {k: v.clone() for k, v in model.image_encoder.state_dict().items()}
    head_before = {k: v.clone() for k, v in model.graspable_head.state_dict().items()}
    model.train()
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-2)
    batch = train_batch_from_frames(model.cfg, [box_frame(seed=0), box_frame(seed=1)])
    loss = GraspTask(model, TrainConfig(model=model.cfg))(batch, generator=torch.Generator().manual_seed(0))[
        "loss"
    ]
    loss.backward()
    assert all(p.grad is None for p in model.image_encoder.parameters())
    opt.step()
    for k, v in model.image_encoder.state_dict().items():  # no arithmetic touches them: bit-identical
        assert torch.equal(v, before[k]), f"frozen {k} changed in a training step"
    assert any(not torch.equal(v, head_before[k]) for k, v in model.graspable_head.state_dict().items())


@pytest.mark.parametrize("run, kind", [("tiny_run", "vit"), ("tiny_conv_run", "conv")])
def test_a_model_saved_with_the_encoder_loads_without_the_file(run, kind, request, tmp_path):
    out, _ = request.getfixturevalue(run)
    model = _frozen_model(out / ENCODER_FILE, **{"image.kind": kind}).eval()
    path = save_checkpoint(tmp_path / "full.pt", model)
    moved = tmp_path / "elsewhere.pt"
    (out / ENCODER_FILE).replace(moved)
    try:
        loaded, _ = load_checkpoint(path)
    finally:
        moved.replace(out / ENCODER_FILE)
    for k, v in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[k], v)


def test_mismatches_are_named(tiny_run, tmp_path):
    out, _ = tiny_run
    with pytest.raises(InputError, match="input.image_channels"):
        build_model(model_config("edgegrasp_tiny", [f"image.pretrained={out / ENCODER_FILE}"]))
    with pytest.raises(InputError, match="Graspable Head"):
        _frozen_model(out / ENCODER_FILE, **{"graspable.channels": 8})
    _frozen_model(out / ENCODER_FILE, **{"graspable.channels": 8, "graspable.from_pretrained": "false"})
    with pytest.raises(InputError, match="not an image-encoder checkpoint"):
        torch.save({"x": 1}, tmp_path / "bad.pt")
        _frozen_model(tmp_path / "bad.pt")


def test_targets_by_hand():
    label = torch.zeros(1, 6, 6, dtype=torch.long)
    label[0, 2:4, 2:4] = 3
    assert graspable_target(label).sum() == 4
    edge = boundary_target(label)[0, 0]
    # the 4 object pixels and their 8 outer 4-neighbours are edge pixels; dilated by 1 px: rows/cols 0..5
    assert edge[2:4, 2:4].all() and edge[0, 0] == 0 and edge[1, 2] == 1 and edge[0, 2] == 1
    assert np.isclose(float(boundary_target(torch.zeros(1, 4, 4, dtype=torch.long)).sum()), 0.0)


def test_rgb_alone_from_a_geometry_corpus(tiny_corpus, tmp_path):
    """The same views, RGB channels only: a 3-channel encoder that an RGB model takes."""
    cfg = replace(TINY_PRETRAIN, steps=10, checkpoint_every=10, image_channels="rgb")
    pretrain(tiny_corpus[0], tmp_path, cfg, progress=False)
    saved = read_image_checkpoint(tmp_path / ENCODER_FILE)
    assert saved["input"]["image_channels"] == "rgb"
    assert saved["vit"]["embeddings.patch_embeddings.projection.weight"].shape[1] == 3
    model = build_model(model_config("edgegrasp_tiny", [f"image.pretrained={tmp_path / ENCODER_FILE}"]))
    assert model.cfg.image.frozen and not model.image_encoder._trainable_patch


def test_command_line_corpus_then_train(tmp_path, capsys):
    from edgegrasp.cli.main import main

    corpus, run = tmp_path / "corpus", tmp_path / "run"
    args = ["pretrain", "corpus", str(corpus), "--synth-preset", "tiny", "--model", "edgegrasp_tiny"]
    args += ["--scenes", "2", "--views", "2", "--resolution", "224x126", "--no-progress"]
    assert main(args) == 0
    assert "2 scene(s) made (4 views" in capsys.readouterr().out
    train = ["pretrain", "train", "--corpus", str(corpus), "--out", str(run), "--steps", "4"]
    train += ["--batch-size", "2", "--checkpoint-every", "4", "--channels", "rgb_geometry", "--no-progress"]
    assert main(train) == 0
    assert "pretrain: step 4" in capsys.readouterr().out
    assert read_image_checkpoint(run / ENCODER_FILE)["input"]["image_channels"] == "rgb_geometry"
    assert main(train) == 2  # a second run into the same folder without --resume: a named error
    assert "--resume" in capsys.readouterr().err


def test_a_shipped_encoder_is_named_edgegrasp_colon_name(tiny_run, tmp_path, monkeypatch):
    """``scripts/ship_encoder.py`` puts an encoder into the package's assets; ``image.pretrained =
    edgegrasp:NAME`` then builds the same frozen model as the file's path does."""
    import importlib.util
    from pathlib import Path

    from edgegrasp.models import image_checkpoint as ic

    out, _ = tiny_run
    spec = importlib.util.spec_from_file_location(
        "ship_encoder", Path(__file__).resolve().parents[2] / "scripts" / "ship_encoder.py"
    )
    ship_encoder = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ship_encoder)
    assets = tmp_path / "encoders"
    monkeypatch.setattr(ic, "shipped_encoder_dir", lambda: assets)
    shipped = ship_encoder.ship(out / ENCODER_FILE, "tiny_test", dest_dir=assets, data_note="tiny corpus")
    assert shipped["name"] == "edgegrasp:tiny_test" and (assets / "tiny_test.pt").is_file()
    assert ic.shipped_encoders() == ["edgegrasp:tiny_test"]
    with pytest.raises(SystemExit, match="exists"):
        ship_encoder.ship(out / ENCODER_FILE, "tiny_test", dest_dir=assets)
    with pytest.raises(SystemExit, match="lower-case"):
        ship_encoder.ship(out / ENCODER_FILE, "../up", dest_dir=assets)

    torch.manual_seed(0)  # the layers the encoder file does not hold are drawn alike
    by_name = _frozen_model("edgegrasp:tiny_test")
    torch.manual_seed(0)
    by_path = _frozen_model(out / ENCODER_FILE)
    assert by_name.cfg.image.frozen
    for k, v in by_path.state_dict().items():
        torch.testing.assert_close(by_name.state_dict()[k], v, rtol=0, atol=0)
    assert read_image_checkpoint("edgegrasp:tiny_test")["provenance"]["data"] == "tiny corpus"
    listed = r"no such shipped encoder; shipped: \['edgegrasp:tiny_test'\]"
    with pytest.raises(FileNotFoundError, match=listed):
        read_image_checkpoint("edgegrasp:nope")
    with pytest.raises(FileNotFoundError, match="no such shipped encoder"):
        read_image_checkpoint("edgegrasp:../tiny_test")


def test_conv_encoder_pretrains_and_loads_frozen(tiny_conv_run):
    """``--encoder conv``: the loss falls, the file says its kind and holds the conv weights, a full model
    with ``image.kind=conv`` loads them frozen (bit-identical through a training step); the ViT's does not."""
    out, metrics = tiny_conv_run
    losses = _losses(out)
    assert losses[-1] < 0.8 * losses[0], f"loss did not fall: {losses}"
    assert metrics["step"] == TINY_PRETRAIN.steps
    saved = read_image_checkpoint(out / ENCODER_FILE)
    assert saved["format"] == IMAGE_CHECKPOINT_FORMAT and encoder_kind(saved) == "conv" and "vit" not in saved
    model = _frozen_model(out / ENCODER_FILE, **{"image.kind": "conv"})
    assert isinstance(model.image_encoder, ConvEncoder) and model.cfg.image.frozen
    for name, value in saved["conv"].items():
        torch.testing.assert_close(model.image_encoder.state_dict()[name], value, rtol=0, atol=0)
    _assert_frozen_through_a_training_step(model, saved)
    with pytest.raises(InputError, match="image.kind: config vit, file conv"):
        _frozen_model(out / ENCODER_FILE)


def test_conv_and_vit_files_do_not_mix(tiny_run, tiny_conv_run):
    with pytest.raises(InputError, match="image.kind: config conv, file vit"):
        _frozen_model(tiny_run[0] / ENCODER_FILE, **{"image.kind": "conv"})
    with pytest.raises(InputError, match="image.kind: config vit, file conv"):
        _frozen_model(tiny_conv_run[0] / ENCODER_FILE)


def test_a_run_resumes_with_its_own_encoder_only(tiny_corpus, tiny_conv_run, tmp_path):
    out, _ = tiny_conv_run
    with pytest.raises(InputError, match="encoder: run 'conv', given 'vit'"):
        pretrain(tiny_corpus[0], out, TINY_PRETRAIN, resume=True, progress=False)
    # a run made before the setting existed is a ViT run: it resumes as one, and refuses conv
    old = tmp_path / "old"
    cfg = replace(TINY_PRETRAIN, steps=2, checkpoint_every=2, val_images=0)
    pretrain(tiny_corpus[0], old, cfg, progress=False)
    state = torch.load(old / LAST_CHECKPOINT, weights_only=True)
    del state["pretrain_config"]["encoder"]
    torch.save(state, old / LAST_CHECKPOINT)
    with pytest.raises(InputError, match="encoder: run 'vit', given 'conv'"):
        pretrain(tiny_corpus[0], old, replace(cfg, steps=3, encoder="conv"), resume=True, progress=False)
    pretrain(tiny_corpus[0], old, replace(cfg, steps=3), resume=True, progress=False)
    assert torch.load(old / LAST_CHECKPOINT, weights_only=True)["step"] == 3


def test_command_line_encoder_flag(tiny_corpus, tmp_path, capsys):
    from edgegrasp.cli.main import main

    run = tmp_path / "run"
    train = ["pretrain", "train", "--corpus", str(tiny_corpus[0]), "--out", str(run), "--steps", "2"]
    train += ["--batch-size", "2", "--checkpoint-every", "2", "--val-images", "0", "--encoder", "conv"]
    assert main([*train, "--no-progress"]) == 0
    assert encoder_kind(read_image_checkpoint(run / ENCODER_FILE)) == "conv"
    assert json.loads((run / "run_info.json").read_text())["pretrain"]["encoder"] == "conv"
    with pytest.raises(SystemExit):
        main([*train[:-1], "cnn"])
    assert "invalid choice: 'cnn'" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="pretrain.encoder"):
        replace(TINY_PRETRAIN, encoder="cnn")


def test_the_shipped_encoder_builds_the_small_model_frozen():
    """``edgegrasp:encoder_small_plane`` (docs/pretrain.md) is in the package and fits the `small` model on
    the plane channels: its ViT and Graspable Head load unchanged and stay frozen."""
    from edgegrasp.models.image_checkpoint import shipped_encoders

    name = "edgegrasp:encoder_small_plane"
    assert name in shipped_encoders()
    saved = read_image_checkpoint(name)
    assert saved["input"]["image_channels"] == "rgb_geometry_plane" and saved["step"] >= 1
    model = build_model(model_config("edgegrasp_small", ["input.image_channels=rgb_geometry_plane",
                                                         f"image.pretrained={name}"]))
    assert model.cfg.image.frozen and not any(p.requires_grad for p in model.image_encoder.parameters())
    for k, v in saved["vit"].items():
        torch.testing.assert_close(model.image_encoder.vit.state_dict()[k], v, rtol=0, atol=0)
    for k, v in saved["graspable_head"]["state_dict"].items():
        torch.testing.assert_close(model.graspable_head.state_dict()[k], v, rtol=0, atol=0)


def test_the_shipped_conv_encoder_builds_the_small_model_frozen():
    """``edgegrasp:encoder_small_plane_conv`` (docs/pretrain.md, "The conv run continued") fits the
    `small` model with ``image.kind=conv`` on the plane channels, loads unchanged and stays frozen."""
    name = "edgegrasp:encoder_small_plane_conv"
    saved = read_image_checkpoint(name)
    assert saved["image"]["kind"] == "conv" and saved["step"] == 4000
    assert saved["input"]["image_channels"] == "rgb_geometry_plane"
    model = build_model(model_config("edgegrasp_small", ["input.image_channels=rgb_geometry_plane",
                                                         "image.kind=conv", f"image.pretrained={name}"]))
    assert model.cfg.image.frozen and not any(p.requires_grad for p in model.image_encoder.parameters())
    assert isinstance(model.image_encoder, ConvEncoder) and saved["conv"]
    for key, v in saved["conv"].items():
        torch.testing.assert_close(model.image_encoder.state_dict()[key], v, rtol=0, atol=0)
    for key, v in saved["graspable_head"]["state_dict"].items():
        torch.testing.assert_close(model.graspable_head.state_dict()[key], v, rtol=0, atol=0)


def test_every_study_config_of_the_benchmarks_loads_and_builds_its_model():
    """The study configs under benchmarks/study_configs/ parse, and their model overrides (shipped encoders
    named by ``edgegrasp:``) build the model of their size."""
    from pathlib import Path

    from edgegrasp.study.config import load_study_config

    folder = Path(__file__).resolve().parents[2] / "benchmarks" / "study_configs"
    configs = sorted(folder.glob("*.yaml"))
    assert configs
    built = set()
    for path in configs:
        study = load_study_config(path, {"dataset": "/data"})  # as --dataset gives it
        overrides = [o.removeprefix("model.") for o in study.budget.overrides if o.startswith("model.")]
        if any("image.pretrained=edgegrasp:" in o for o in overrides):
            model = build_model(model_config(f"edgegrasp_{study.size}", overrides))
            assert model.cfg.image.frozen, path.name
            built.add(model.cfg.image.kind)
    assert built == {"vit", "conv"}  # the configs of both shipped encoders were built


def test_several_corpora_train_together_and_must_share_their_model(tiny_corpus, tmp_path):
    import shutil

    from edgegrasp.pretrain.corpus import CONFIG_FILE

    root = tiny_corpus[0]
    second = tmp_path / "second"
    shutil.copytree(root, second)
    cfg = replace(TINY_PRETRAIN, steps=4, checkpoint_every=4)
    pretrain([root, second], tmp_path / "run", cfg, progress=False)
    info = json.loads((tmp_path / "run" / "run_info.json").read_text())
    assert info["corpora"] == [str(root.resolve()), str(second.resolve())]
    assert info["train_shards"] == 2 * 2 and info["val_shards"] == 2 * 1  # tiny: 2 training, 1 held out each
    stored = json.loads((second / CONFIG_FILE).read_text())
    (second / CONFIG_FILE).write_text(json.dumps({**stored, "model": "edgegrasp_small"}))
    with pytest.raises(InputError, match="pretrain on corpora made for one model"):
        pretrain([root, second], tmp_path / "run2", cfg, progress=False)
