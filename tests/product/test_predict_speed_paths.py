"""Issue 14's faster paths give the grasps of the code path before them: FPS kept over the candidates
only, F_ext's last upsampling channels-last, the collision voxel grid by ``np.bincount``, the colour
image and the collision voxel grid in a second thread.

FPS (float64, elementwise), the voxel grid (integers) and the second thread do the float operations of
the path before them (their own tests compare them bit for bit); the channels-last transposed
convolution may not: oneDNN picks its kernel by memory format and CPU and may sum the input channels in
another order (equal on the AVX2 machine it was written on, not guaranteed elsewhere, issue 26). So the
grasps of both paths are compared by :func:`grasp_differences`: the same grasps up to float32 rounding.
"""

from __future__ import annotations

import numpy as np
import pytest

import edgegrasp.geometry.downsample as downsample
import edgegrasp.models.edgegrasp as edgegrasp_model
from edgegrasp.models.sampling import farthest_point_sample_reference
from edgegrasp.predict.predictor import GraspPredictor

GRASP_RTOL = 1e-4
"""Relative tolerance of every grasp column between the two paths: F_ext rounded differently (float32,
~1e-7 of its scale) moves the scores and widths that ESEA's attention derives from it by far less."""
GRASP_ATOL = 1e-6
"""Absolute tolerance (m, or score) for columns near 0 (translations, rotation entries)."""
BOUNDARY_SWAPS = 1
"""Grasps that may be in one path's output only, each with a score within :data:`GRASP_RTOL` of the
lowest one: a top-k cut or NMS tie that another rounding swaps."""


def grasp_differences(new: np.ndarray, old: np.ndarray) -> list[str]:
    """(K, 17) graspnetAPI arrays that must hold the same grasps, in any order among near-equal scores,
    each column within :data:`GRASP_RTOL` / :data:`GRASP_ATOL`. One line per grasp not found in the other."""
    if np.array_equal(new, old):
        return []
    close = np.isclose(new[:, None], old[None], rtol=GRASP_RTOL, atol=GRASP_ATOL).all(axis=2)  # (Kn, Ko)
    bad = []
    for name, rows, found in (("new", new, close.any(axis=1)), ("old", old, close.any(axis=0))):
        lowest = rows[:, 0].min(initial=np.inf)
        at_boundary = rows[:, 0] - lowest <= GRASP_RTOL * np.abs(rows[:, 0]).max(initial=0.0)
        missing = np.flatnonzero(~found)
        if len(missing) > BOUNDARY_SWAPS or not at_boundary[missing].all():
            bad += [f"{name} grasp {k} (score {rows[k, 0]:.6f}) has no match" for k in missing]
    return bad


def test_grasp_differences_bite():
    rng = np.random.default_rng(0)
    g = np.zeros((6, 17))
    g[:, 0] = np.linspace(0.9, 0.4, 6)
    g[:, 1:4] = 0.05, 0.02, 0.02
    g[:, 4:13] = np.eye(3).reshape(-1)
    g[:, 13:16] = rng.uniform(-0.2, 0.2, (6, 3))
    rounded = g * (1 + 1e-6)
    assert grasp_differences(rounded, g) == []
    assert grasp_differences(rounded[[1, 0, 2, 3, 4, 5]], g) == []  # order is not compared
    moved = g.copy()
    moved[2, 13] += 1e-4
    assert len(grasp_differences(moved, g)) == 2  # the moved grasp is missing from both sides
    assert len(grasp_differences(g[:-1], g)) == 0  # the lowest grasp cut off: a boundary swap
    assert len(grasp_differences(g[1:], g)) == 1  # the best one lost


def _both_paths(predictor: GraspPredictor, monkeypatch, *args, **kwargs) -> tuple[np.ndarray, np.ndarray]:
    new = predictor.predict(*args, **kwargs).to_array()
    ext = predictor.model.external_edge
    with monkeypatch.context() as m:
        m.setattr(edgegrasp_model, "farthest_point_sample", farthest_point_sample_reference)
        m.setattr(downsample, "DENSE_GRID_CELLS_PER_POINT", 0)
        if ext is not None:
            m.setattr(ext, "channels_last_output", False)
        old = predictor.with_config(parallel_numpy=False).predict(*args, **kwargs).to_array()
    return new, old


def test_fast_paths_keep_the_real_frame_grasps(predictor, real_frame, monkeypatch):
    new, old = _both_paths(
        predictor, monkeypatch, real_frame.color, real_frame.depth, real_frame.meta, mask=real_frame.mask
    )
    assert len(new) > 0
    assert grasp_differences(new, old) == []


def test_fast_paths_keep_the_small_frame_grasps(predictor, small_frame, monkeypatch):
    new, old = _both_paths(
        predictor, monkeypatch, small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics
    )
    assert grasp_differences(new, old) == []


def test_channels_last_f_ext_only_where_it_is_only_gathered(predictor):
    ext = predictor.model.external_edge
    if ext is None:
        pytest.skip("the model under test has no external edge net")
    assert ext.channels_last_output == predictor.model.external_features_only_gathered()


def test_batched_frames_with_the_parallel_numpy(predictor, small_frame, real_frame):
    frames = [predictor.make_frame(small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics),
              predictor.make_frame(real_frame.color, real_frame.depth, real_frame.meta, mask=real_frame.mask)]
    inline = predictor.with_config(parallel_numpy=False)
    for new, old in zip(predictor.predict_frames(frames), inline.predict_frames(frames)):
        np.testing.assert_array_equal(new.to_array(), old.to_array())  # the same operations in a thread


def test_no_thread_outlives_a_prediction(predictor, small_frame):
    import threading

    from edgegrasp.errors import InputError

    before = threading.active_count()
    predictor.predict(small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics)
    with pytest.raises(InputError, match="align the depth"):  # a failing call joins its threads too
        predictor.predict(small_frame.rgb, small_frame.depth_mm[:10], small_frame.intrinsics)
    assert threading.active_count() == before
