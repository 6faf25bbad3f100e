"""Helpers of the model tests (they live in ``helpers/box_frames.py``, shared with other test folders)."""

from helpers.box_frames import (  # noqa: F401
    BOX_COLS,
    BOX_ROWS,
    BOX_TOP_DEPTH_M,
    FRAME_H,
    FRAME_W,
    INTRINSICS,
    TABLE_DEPTH_M,
    batch_inputs,
    box_frame,
    train_batch_from_frames,
)
