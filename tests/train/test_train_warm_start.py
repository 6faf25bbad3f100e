"""Warm start from checkpoints of earlier versions: their renamed state-dict keys are mapped first."""

from __future__ import annotations

import torch

from edgegrasp.models.build import create_model
from edgegrasp.models.checkpoint import save_checkpoint
from edgegrasp.train.warm_start import warm_start


def test_warm_start_from_a_checkpoint_with_the_old_image_cnn_keys(tmp_path):
    torch.manual_seed(0)
    old_model = create_model("gsnet_resnet_tiny")
    path = save_checkpoint(tmp_path / "old.pt", old_model)
    payload = torch.load(path, weights_only=False)
    payload["state_dict"] = {  # as an earlier version wrote it (the CNN was the model's image_cnn)
        k.replace("point_features.cnn.", "image_cnn.", 1): v for k, v in payload["state_dict"].items()
    }
    assert any(k.startswith("image_cnn.") for k in payload["state_dict"])
    torch.save(payload, path)
    torch.manual_seed(1)
    fresh = create_model("gsnet_resnet_tiny")
    assert warm_start(fresh, path) == []
    expected = old_model.state_dict()
    assert all(torch.equal(v, expected[k]) for k, v in fresh.state_dict().items())


def test_a_damaged_init_checkpoint_is_a_named_error(tmp_path):
    """A truncated or foreign file as loop.init_checkpoint: an InputError naming the option and the file,
    not torch's KeyError / UnpicklingError (found by scripts/hardening_sweep.py)."""
    import pytest

    from edgegrasp.errors import InputError

    torch.manual_seed(0)
    model = create_model("edgegrasp_tiny", use_pretrained=False)
    good = save_checkpoint(tmp_path / "good.pt", model).read_bytes()
    cases = {"truncated.pt": good[: len(good) // 2], "garbage.pt": b"half a checkpoint", "empty.pt": b""}
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(InputError, match=f"loop.init_checkpoint.*{name}"):
            warm_start(model, tmp_path / name)
