"""graspnetAPI's own evaluator on the ``tiny`` synthetic dataset: ground-truth label grasps score high,
random poses near zero (needs ``EDGEGRASP_ORACLE_PYTHON``; the tools of ``benchmarks/synth_oracle_ap.py``).

The environment is checked when the module is collected, so a machine without the oracle skips before
the ``tiny_synth`` fixture spends half a minute generating a dataset.
"""

from __future__ import annotations

import pytest
import synth_oracle_ap  # benchmarks/ is on pytest's pythonpath

from helpers.paths import oracle_missing

ORACLE_MISSING = oracle_missing()
pytestmark = [pytest.mark.oracle, pytest.mark.skipif(ORACLE_MISSING is not None, reason=ORACLE_MISSING or "")]

MIN_GT_AP = 80.0
"""Acceptance: ground-truth grasps of a synthetic frame reach AP ≥ 80 (3 objects cap AP at 90.2)."""
MAX_RANDOM_AP = 5.0
"""Random poses score near 0."""


def test_ground_truth_grasps_pass_graspnetapi(tiny_synth, tmp_path):
    gt = synth_oracle_ap.score(tiny_synth, "0-1", "label", 1000, tmp_path)
    rand = synth_oracle_ap.score(tiny_synth, "0-1", "random", 1000, tmp_path)
    assert gt["AP"] >= MIN_GT_AP
    assert rand["AP"] <= MAX_RANDOM_AP
