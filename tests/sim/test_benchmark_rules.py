"""``benchmarks/simgrasp_benchmark.py`` passes every episode rule on: each of ``EPISODE_RULES`` is a benchmark
option, given away from its default it becomes a simgrasp flag, and simgrasp parses it to the same value."""

from __future__ import annotations

from pathlib import Path

import simgrasp_benchmark  # benchmarks/ is on the tests' path (pyproject)

from edgegrasp.cli.main import build_parser

VALUES = {"max_approach_deg": 20.0, "check_executed_opening": True, "collision_clearance": 0.005,
          "collision_voxel": 0.005, "collision_fallback": "least_occupied", "max_contact_angle_deg": 25.0,
          "occlusion_depth": 0.01, "vertical_within_deg": 15.0, "square_within_deg": 10.0,
          "centre_between_fingers": 0.02, "centre_across_view_deg": 30.0,
          "stability_model": Path("/m/stability.json"), "lift_above_table": 0.006, "oracle_candidates": 500,
          "lift_turn_within_deg": 20.0, "open_wide": 0.02, "rules": "recommended"}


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


def test_compare_sets_finished_runs_side_by_side(tmp_path):
    import json

    import pytest
    import simgrasp_compare

    for name, (succ, att, objs) in {"a": (8, 10, 9), "b": (5, 10, 4)}.items():
        (tmp_path / name).mkdir()
        summary = {"scenes": 2, "attempts": att, "successes": succ, "objects": objs,
                   "failures": {"slipped": att - succ}}
        report = {"settings": {"order": None}, "summary": summary}
        (tmp_path / name / "report.json").write_text(json.dumps(report))
    out = tmp_path / "cmp"
    assert simgrasp_compare.main([f"tuning v5={tmp_path / 'a'}", f"tuning cand R0.8={tmp_path / 'b'}",
                                  "--out", str(out)]) == 0
    text = (out / "compare.md").read_text()
    # 8 / 10: Wilson 95 % [49.0, 94.3] (hand: (p + z²/2n ± z sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n), z = 1.96)
    assert "| tuning | clutter | v5 | 2 | 9 | 10 | 80.0 % [49.0, 94.3]" in text
    # 5 successes for 4 objects: CR capped at 100 %
    assert "| tuning | clutter | cand R0.8 | 2 | 4 | 10 | 50.0 % [23.7, 76.3] | 100.0 %" in text
    assert (out / "compare.png").stat().st_size > 0
    with pytest.raises(SystemExit, match="SET PREDICTOR=RUN_DIR"):
        simgrasp_compare.main(["justadir", "--out", str(out)])
    with pytest.raises(SystemExit, match="not found"):
        simgrasp_compare.main([f"x y={tmp_path / 'missing'}", "--out", str(out)])
