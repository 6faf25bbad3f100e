"""Write ``forward_reference.pt`` and ``shipped_realsense_grasps.npy`` beside this script (see
``tests/models/forward_reference.py``).

Run once, from the repository root, against the code the reference must pin:
``OMP_NUM_THREADS=1 python tests/models/data/make_forward_reference.py``. Rewriting it after a change to
the model code defeats its purpose: only do so for an intended change of the numbers, and say so.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve()
sys.path[:0] = [str(HERE.parents[1]), str(HERE.parents[2])]  # tests/models and tests (pytest's pythonpath)

from forward_reference import write_real_frame_reference, write_reference  # noqa: E402

if __name__ == "__main__":
    print(write_reference())
    print(write_real_frame_reference() or "real RealSense frame not found: no real-frame reference")
