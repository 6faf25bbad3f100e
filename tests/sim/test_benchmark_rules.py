"""``benchmarks/simgrasp_benchmark.py`` passes every episode rule on: each of ``EPISODE_RULES`` is a benchmark
option, given away from its default it becomes a simgrasp flag, and simgrasp parses it to the same value."""

from __future__ import annotations

from pathlib import Path

import simgrasp_benchmark  # benchmarks/ is on the tests' path (pyproject)

from edgegrasp.cli.main import build_parser

VALUES = {"max_approach_deg": 20.0, "check_executed_opening": True, "collision_clearance": 0.005,
          "collision_voxel": 0.005, "collision_fallback": "least_occupied", "max_contact_angle_deg": 25.0,
          "occlusion_depth": 0.01, "vertical_within_deg": 15.0, "square_within_deg": 10.0,
          "stability_model": Path("/m/stability.json")}


def test_every_rule_reaches_simgrasp_with_its_value():
    assert set(simgrasp_benchmark.EPISODE_RULES) == set(VALUES)  # a new rule needs a value here
    ap = simgrasp_benchmark.build_parser()
    defaults = {name: ap.get_default(name) for name in simgrasp_benchmark.EPISODE_RULES}
    argv = ["--set", "s=/d:test_novel", "--out", "/o"]
    for name, value in VALUES.items():
        flag = "--" + name.replace("_", "-")
        argv += [flag] if value is True else [flag, str(value)]
    args = ap.parse_args(argv)
    flags = simgrasp_benchmark.episode_flags(args, defaults)
    parsed = build_parser(("simgrasp",)).parse_args(["simgrasp", "--dataset", "/d", "--out", "/o", *flags])
    for name, value in VALUES.items():
        assert getattr(parsed, name) == value, name
    assert simgrasp_benchmark.episode_flags(ap.parse_args(argv[:4]), defaults) == []  # defaults: no flag
