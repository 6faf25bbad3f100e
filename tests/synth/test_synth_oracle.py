"""graspnetAPI's own evaluator on the ``tiny`` synthetic dataset: ground-truth label grasps score high,
random poses near zero (needs ``EDGEGRASP_ORACLE_PYTHON``; the tools of ``benchmarks/synth_oracle_ap.py``)."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import pytest

pytestmark = pytest.mark.oracle

MIN_GT_AP = 80.0
"""Acceptance: ground-truth grasps of a synthetic frame reach AP ≥ 80 (3 objects cap AP at 90.2)."""
MAX_RANDOM_AP = 5.0
"""Random poses score near 0."""


def _load_bench():
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "synth_oracle_ap.py"
    spec = importlib.util.spec_from_file_location("synth_oracle_ap", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_ground_truth_grasps_pass_graspnetapi(tiny_synth, tmp_path):
    if not os.environ.get("EDGEGRASP_ORACLE_PYTHON"):
        pytest.skip("set EDGEGRASP_ORACLE_PYTHON to run the graspnetAPI oracle")
    bench = _load_bench()
    gt = bench.score(tiny_synth, "0-1", "label", 1000, tmp_path)
    rand = bench.score(tiny_synth, "0-1", "random", 1000, tmp_path)
    assert gt["AP"] >= MIN_GT_AP
    assert rand["AP"] <= MAX_RANDOM_AP
