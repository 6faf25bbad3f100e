"""Issue 14's faster paths give the grasps of the code path before them, bit for bit: FPS kept over the
candidates only, F_ext's last upsampling channels-last, the collision voxel grid by ``np.bincount``, the
colour image and the collision voxel grid in a second thread."""

from __future__ import annotations

import numpy as np
import pytest

import edgegrasp.geometry.downsample as downsample
import edgegrasp.models.edgegrasp as edgegrasp_model
from edgegrasp.models.sampling import farthest_point_sample_reference
from edgegrasp.predictor import GraspPredictor, external_features_only_gathered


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
    np.testing.assert_array_equal(new, old)


def test_fast_paths_keep_the_small_frame_grasps(predictor, small_frame, monkeypatch):
    new, old = _both_paths(
        predictor, monkeypatch, small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics
    )
    np.testing.assert_array_equal(new, old)


def test_channels_last_f_ext_only_where_it_is_only_gathered(predictor):
    ext = predictor.model.external_edge
    if ext is None:
        pytest.skip("the model under test has no external edge net")
    assert ext.channels_last_output == external_features_only_gathered(predictor.model)


def test_batched_frames_with_the_parallel_numpy(predictor, small_frame, real_frame):
    frames = [predictor.make_frame(small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics),
              predictor.make_frame(real_frame.color, real_frame.depth, real_frame.meta, mask=real_frame.mask)]
    inline = predictor.with_config(parallel_numpy=False)
    for new, old in zip(predictor.predict_frames(frames), inline.predict_frames(frames)):
        np.testing.assert_array_equal(new.to_array(), old.to_array())


def test_no_thread_outlives_a_prediction(predictor, small_frame):
    import threading

    from edgegrasp.errors import InputError

    before = threading.active_count()
    predictor.predict(small_frame.rgb, small_frame.depth_mm, small_frame.intrinsics)
    with pytest.raises(InputError, match="align the depth"):  # a failing call joins its threads too
        predictor.predict(small_frame.rgb, small_frame.depth_mm[:10], small_frame.intrinsics)
    assert threading.active_count() == before
