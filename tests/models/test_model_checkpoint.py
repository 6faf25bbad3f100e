"""Checkpoint save → load gives identical outputs; DINOv2 ``from_pretrained`` from a local directory."""

from __future__ import annotations

import pytest
import torch
from model_fixtures import batch_inputs

from edgegrasp.errors import InputError
from edgegrasp.models.build import create_model
from edgegrasp.models.checkpoint import load_checkpoint, read_checkpoint, save_checkpoint
from edgegrasp.models.image_encoder import Dinov2Encoder, dinov2_config
from edgegrasp.models.registry import model_config


@pytest.mark.parametrize("name", ["edgegrasp_tiny", "gsnet_resnet_tiny"])
def test_checkpoint_round_trip_gives_identical_outputs(name, frame, tmp_path):
    model = create_model(name, ["fusion.keys=point"] if name.startswith("edgegrasp") else None)
    # move BatchNorm running statistics away from their defaults so that they must travel too
    model.train()
    with torch.no_grad():
        model.forward_seeds(batch_inputs(model.cfg, [frame], seed=5))
    model.eval()
    inputs = batch_inputs(model.cfg, [frame])
    with torch.no_grad():
        seeds, grasps = model(inputs)
    path = save_checkpoint(tmp_path / "m.pt", model, extra={"epoch": 3})
    loaded, payload = load_checkpoint(path)
    assert payload["epoch"] == 3 and loaded.cfg == model.cfg and not loaded.training
    with torch.no_grad():
        seeds2, grasps2 = loaded(inputs)
    assert torch.equal(seeds.seed_indices, seeds2.seed_indices)
    for a, b in [
        (seeds.graspness, seeds2.graspness),
        (seeds.view_logits, seeds2.view_logits),
        (grasps.scores, grasps2.scores),
        (grasps.widths, grasps2.widths),
    ]:
        assert torch.equal(a, b)


def test_checkpoint_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        read_checkpoint(tmp_path / "missing.pt")
    torch.save({"weights": 1}, tmp_path / "other.pt")
    with pytest.raises(InputError, match="not an edgegrasp checkpoint"):
        read_checkpoint(tmp_path / "other.pt")
    with pytest.raises(InputError, match="reserved"):
        save_checkpoint(tmp_path / "x.pt", create_model("gsnet_tiny"), extra={"state_dict": {}})


def test_from_pretrained_local_directory_round_trip(tmp_path):
    from transformers import Dinov2Model

    cfg = model_config("edgegrasp_tiny").image
    reference = Dinov2Model(dinov2_config(cfg)).eval()
    reference.save_pretrained(tmp_path / "dinov2")
    cfg_pre = model_config(
        "edgegrasp_tiny", [f"image.pretrained={tmp_path / 'dinov2'}", "image.freeze=true"]
    ).image
    encoder = Dinov2Encoder(cfg_pre, token_stride=16).train()
    assert not any(p.requires_grad for p in encoder.parameters())  # frozen as in the paper
    assert not encoder.vit.training  # a frozen backbone stays in inference mode
    image = torch.randn(1, 3, 64, 112)
    feats = encoder(image)
    assert feats.last.shape == (1, cfg.hidden_size, 4, 7) and len(feats.intermediates) == 3
    x = torch.nn.functional.interpolate(
        image, size=(56, 98), mode="bilinear", align_corners=False, antialias=True
    )
    with torch.no_grad():
        ref = reference(pixel_values=x).last_hidden_state[:, 1:].transpose(1, 2).reshape(1, -1, 4, 7)
    assert torch.allclose(feats.last, ref, atol=1e-6)
    wrong = model_config(
        "edgegrasp_tiny",
        [f"image.pretrained={tmp_path / 'dinov2'}", "image.hidden_size=64", "image.num_heads=2"],
    ).image
    with pytest.raises(InputError, match="architecture differs"):
        Dinov2Encoder(wrong, token_stride=16)


class _Payload:
    """An arbitrary object: a ``weights_only`` load must refuse to unpickle it."""


def test_checkpoints_load_weights_only(tmp_path):
    import pickle

    import numpy as np

    model = create_model("gsnet_tiny")
    rng = {"torch": torch.get_rng_state(), "numpy": np.random.get_state()}  # what training stores
    path = save_checkpoint(tmp_path / "train.pt", model, extra={"rng": rng, "state": {"epoch": 1}})
    _, payload = load_checkpoint(path)
    assert payload["rng"]["numpy"][0] == "MT19937" and isinstance(payload["rng"]["numpy"][1], np.ndarray)
    evil = save_checkpoint(tmp_path / "evil.pt", model, extra={"note": _Payload()})
    with pytest.raises(pickle.UnpicklingError):
        read_checkpoint(evil)


def test_checkpoints_record_the_code_version(tmp_path):
    from edgegrasp import __version__
    from edgegrasp.models.checkpoint import CODE_VERSION_KEY
    from edgegrasp.utils.provenance import code_version

    _, payload = load_checkpoint(save_checkpoint(tmp_path / "m.pt", create_model("gsnet_tiny")))
    version = payload[CODE_VERSION_KEY]
    assert version == code_version() and version["package_version"] == __version__
    sha = version["git_sha"]
    assert sha is None or (len(sha) == 40 and isinstance(version["git_dirty"], bool))
    with pytest.raises(InputError, match="reserved"):
        save_checkpoint(tmp_path / "x.pt", create_model("gsnet_tiny"), extra={CODE_VERSION_KEY: {}})


def test_shipped_checkpoint_loads_with_a_plain_weights_only_load():
    from edgegrasp.predict.checkpoint import default_checkpoint_path

    path = default_checkpoint_path()
    if not path.is_file():
        pytest.skip("no shipped checkpoint in this install")
    payload = torch.load(path, map_location="cpu", weights_only=True)  # no allowlist needed
    model, _ = load_checkpoint(path)
    assert set(payload["state_dict"]) == set(model.state_dict())  # the state-dict keys are unchanged


V5_GRID_FIELDS = {"num_views": 300, "num_angles": 12, "num_depths": 4, "depth_min": 0.01, "depth_step": 0.01,
                  "max_width": 0.1}
"""The grid as the v5 checkpoint (shipped 2026-12-24) stored it, read from that file."""


def test_a_checkpoint_with_the_old_flat_grid_fields_loads_onto_the_one_grid(tmp_path):
    """Checkpoints written before ``HeadsConfig.grid`` (v1–v5, shipped until 2026-12-25) store the grid as
    flat fields: the shipped checkpoint's config rewritten so loads onto the one grid, strictly."""
    import torch

    from edgegrasp.grasp.grid import GRASPNET_GRID
    from edgegrasp.models.config import LEGACY_GRID_FIELDS
    from edgegrasp.predict.checkpoint import default_checkpoint_path

    path = default_checkpoint_path()
    if not path.is_file():
        pytest.skip("no shipped checkpoint in this install")
    payload = read_checkpoint(path)
    heads = payload["model_config"]["heads"]
    if heads.pop("grid", None) is not None:  # written after the change: the old fields, as v5 stored them
        heads.update(V5_GRID_FIELDS)
    assert set(LEGACY_GRID_FIELDS) <= set(heads) and "grid" not in heads
    old = tmp_path / "legacy.pt"
    torch.save(payload, old)
    model, _ = load_checkpoint(old)
    assert model.cfg.heads.grid is GRASPNET_GRID


def test_a_checkpoint_saved_now_stores_the_grid_and_reloads_it(tmp_path):
    from edgegrasp.grasp.grid import GRASPNET_GRID

    path = save_checkpoint(tmp_path / "m.pt", create_model("gsnet_tiny"))
    heads = read_checkpoint(path)["model_config"]["heads"]
    assert heads["grid"] == {"num_views": 300, "num_angles": 12, "depths": [0.01, 0.02, 0.03, 0.04],
                             "max_width": 0.1} and "num_views" not in heads
    assert load_checkpoint(path)[0].cfg.heads.grid is GRASPNET_GRID
