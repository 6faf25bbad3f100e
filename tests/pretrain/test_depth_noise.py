"""The pretraining's extra depth noise: zero noise gives the stored channels back, the plane channel moves
as the noisy points do (a hand-computed table), the field has the σ it is asked for, and the stream
draws nothing for it when it is off."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import ConfigError
from edgegrasp.models.registry import model_config
from edgegrasp.pretrain.config import PretrainConfig
from edgegrasp.pretrain.corpus import corpus_shards, shard_images
from edgegrasp.pretrain.depth_noise import DepthNoise, depth_noise_field, noisy_geometry
from edgegrasp.pretrain.loop import ShardStream

PLANE_INPUTS = model_config("edgegrasp_tiny", ["input.image_channels=rgb_geometry_plane"]).input
FLOAT16_ATOL, FLOAT16_RTOL = 3e-3, 1e-3
"""The stored channels are float16 (11 significant bits): recomputed ones agree to about this."""


def _noise(**kw) -> DepthNoise:
    """The default noise, on every image unless ``probability`` says otherwise."""
    return DepthNoise(**{"probability": 1.0, **kw})


def test_zero_noise_gives_the_stored_channels_back(tiny_corpus):
    _, train, _ = corpus_shards(tiny_corpus[0])
    d = np.load(train[0])
    images = shard_images(d, PLANE_INPUTS)
    rng = np.random.default_rng(0)
    for v in range(len(images)):
        stored = images[v, 3:]
        again = noisy_geometry(d["depth"][v], d["intrinsics"][v], stored, PLANE_INPUTS, _noise(max_scale=0.0),
                               rng)
        np.testing.assert_allclose(again, stored, atol=FLOAT16_ATOL, rtol=FLOAT16_RTOL)
        noisy = noisy_geometry(d["depth"][v], d["intrinsics"][v], stored, PLANE_INPUTS,
                               _noise(max_scale=0.02), rng)
        assert np.abs(noisy[:3] - stored[:3]).mean() > 0.01  # the normals do move


def _table(z0=0.5, h=40, w=60):
    """A fronto-parallel table at ``z0`` with a 5 cm block on it: depth, intrinsics, stored plane channel."""
    depth = np.full((h, w), z0, np.float32)
    depth[10:20, 20:35] = z0 - 0.05
    depth[0, :5] = 0.0  # a hole
    intr = np.array([50.0, 50.0, w / 2, h / 2])
    height = np.where(depth > 0, (z0 - depth) / PLANE_INPUTS.depth_channel_scale, 0.0).astype(np.float32)
    return depth, intr, height


def test_the_plane_channel_moves_with_the_noisy_points_by_hand():
    """Height above a fronto-parallel table at z0 is z0 − z: with noise Δz it is z0 − z − Δz."""
    z0 = 0.5
    depth, intr, height = _table(z0)
    geometry = np.concatenate([np.zeros((4, *depth.shape), np.float32), height[None]])
    noise = _noise(max_scale=0.01)
    out = noisy_geometry(depth, intr, geometry, PLANE_INPUTS, noise, np.random.default_rng(7))
    replay = np.random.default_rng(7)  # the same draws: the level, then the field
    field = depth_noise_field(depth, float(replay.uniform(0.0, noise.max_scale)), noise, replay)
    expected = np.where(depth > 0, (z0 - (depth + field)) / PLANE_INPUTS.depth_channel_scale, 0.0)
    low, high = (v / PLANE_INPUTS.depth_channel_scale for v in PLANE_INPUTS.plane_height_range)
    np.testing.assert_allclose(out[4], np.clip(expected, low, high), atol=1e-4)
    assert out[4][0, 0] == 0.0  # no depth, no height
    # the table's normals still face the camera on average: (0, 0, -1)
    table = (depth == z0) & (np.linalg.norm(out[:3], axis=0) > 0)  # borders and holes have no normal
    assert out[2][table].mean() < -0.9


def test_the_field_has_the_sigma_it_is_asked_for():
    depth = np.ones((240, 320), np.float32)
    depth[:10] = 0.0
    rng = np.random.default_rng(1)
    for fraction in (0.0, 0.5, 1.0):
        field = depth_noise_field(depth, 0.004, _noise(correlated_fraction=fraction), rng)
        assert np.all(field[:10] == 0.0)
        assert field[10:].std() == pytest.approx(0.004, rel=0.1)  # σ(1 m) = s · 1²
        # neighbour correlation: none for white noise, high for the correlated part (cell 4 px)
        a, b = field[10:, :-1].ravel(), field[10:, 1:].ravel()
        corr = np.corrcoef(a, b)[0, 1]
        assert corr == pytest.approx({0.0: 0.0, 0.5: 0.45, 1.0: 0.9}[fraction], abs=0.12)
    quad = depth_noise_field(np.full((100, 100), 0.5, np.float32), 0.004, _noise(), rng)
    assert quad.std() == pytest.approx(0.004 * 0.25, rel=0.15)  # σ grows with z²


def test_stream_with_noise_off_draws_nothing_for_it_and_on_changes_only_geometry(tiny_corpus):
    _, train, _ = corpus_shards(tiny_corpus[0])
    off = ShardStream(train, np.random.default_rng(3), PLANE_INPUTS, _noise(probability=0.0))
    plain = ShardStream(train, np.random.default_rng(3), PLANE_INPUTS)
    a, la = off.batch(5)
    b, lb = plain.batch(5)
    assert np.array_equal(a.numpy(), b.numpy()) and np.array_equal(la.numpy(), lb.numpy())
    assert off.rng.bit_generator.state == plain.rng.bit_generator.state
    on = ShardStream(train, np.random.default_rng(3), PLANE_INPUTS, _noise(max_scale=0.02))
    c, lc = on.batch(5)
    assert np.array_equal(lc.numpy(), la.numpy())  # the same images in the same order (noise draws after)
    assert np.array_equal(c[:, :3].numpy(), a[:, :3].numpy())  # RGB untouched
    assert not np.allclose(c[:, 3:6].numpy(), a[:, 3:6].numpy(), atol=0.01)


def test_bad_noise_settings_are_named():
    with pytest.raises(ConfigError, match="depth_noise.probability"):
        PretrainConfig(depth_noise=DepthNoise(probability=1.5))
    with pytest.raises(ConfigError, match="depth_noise.max_scale"):
        DepthNoise(max_scale=-0.001)
    with pytest.raises(ConfigError, match="depth_noise.cell"):
        DepthNoise(cell=0)


def test_a_run_recorded_with_flat_noise_fields_or_none_resumes_as_it_was():
    """Runs recorded before the setting (no noise) and with it as flat fields (commit f191879) compare
    equal to today's nested form."""
    from dataclasses import asdict

    from edgegrasp.pretrain.loop import _stored_settings

    today = asdict(PretrainConfig(depth_noise=DepthNoise(probability=0.0)))
    before = {k: v for k, v in today.items() if k != "depth_noise"}
    assert _stored_settings(before) == today
    flat = {**before, **{f"depth_noise_{k}": v for k, v in asdict(DepthNoise()).items()}}
    assert _stored_settings(flat) == asdict(PretrainConfig())
