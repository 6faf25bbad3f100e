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
