"""graspnetAPI (side environment, ``EDGEGRASP_ORACLE_PYTHON``) reads ``edgegrasp predict``'s grasps.npy."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from PIL import Image

from edgegrasp.cli.main import main

ORACLE_SCRIPT = textwrap.dedent(
    """
    import sys
    import numpy as np
    from graspnetAPI import GraspGroup
    g = GraspGroup().from_npy(sys.argv[1])
    np.save(sys.argv[2], np.concatenate([g.scores[:, None], g.widths[:, None], g.depths[:, None],
                                         g.rotation_matrices.reshape(-1, 9), g.translations], axis=1))
    """
)


@pytest.mark.oracle
def test_graspnetapi_grasp_group_reads_predict_output(model_under_test, small_frame, tmp_path):
    python = os.environ.get("EDGEGRASP_ORACLE_PYTHON")
    if not python:
        pytest.skip("EDGEGRASP_ORACLE_PYTHON is not set (graspnetAPI side environment)")
    rgb, depth, k = tmp_path / "c.png", tmp_path / "d.png", tmp_path / "K.json"
    Image.fromarray(small_frame.rgb).save(rgb)
    Image.fromarray(small_frame.depth_mm).save(depth)
    small_frame.intrinsics.to_json(k)
    out = tmp_path / "out"
    assert main(["predict", "--rgb", str(rgb), "--depth", str(depth), "--intrinsics", str(k),
                 *model_under_test.cli_args(), "--out", str(out)]) == 0
    mine = np.load(out / "grasps.npy")
    assert len(mine) > 0
    seen = tmp_path / "seen.npy"
    subprocess.run([python, "-c", ORACLE_SCRIPT, str(out / "grasps.npy"), str(seen)], check=True,
                   capture_output=True, timeout=120, stdin=subprocess.DEVNULL)
    expected = np.concatenate([mine[:, [0, 1, 3]], mine[:, 4:16]], axis=1)
    np.testing.assert_allclose(np.load(seen), expected, atol=1e-7)
    assert sys.executable != python
