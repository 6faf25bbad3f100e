"""``simgrasp --gripper``: the episode's point-cloud check uses the simulated gripper's spec, and a bad
spec is a named error before any work (no dataset needed here)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from edgegrasp.cli.main import main
from edgegrasp.errors import InputError
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, load_gripper

pytest.importorskip("pybullet")

from edgegrasp.sim.episode import EpisodeConfig, choose_grasp  # noqa: E402


def _one_grasp(width: float, depth: float) -> GraspSet:
    row = np.zeros((1, 17))
    row[0, :4] = (0.9, width, 0.02, depth)
    row[0, 4:13] = np.eye(3).reshape(9)
    return GraspSet.from_array(row)


def test_the_episodes_cloud_check_uses_the_simulated_grippers_fingers():
    """Points 12 mm outside the grasp's width: inside the 2F-140's 15 mm thick fingers, beside GraspNet's
    10 mm ones."""
    width, depth = 0.04, 0.02
    grasp = _one_grasp(width, depth)
    y = width / 2 + 0.012
    points = np.array([[depth - dx, y, 0.0] for dx in (0.005, 0.025, 0.045)])
    observation = SimpleNamespace(scene_points=lambda: points)
    config = EpisodeConfig()
    assert choose_grasp(grasp, observation, config, gripper=GRASPNET_GRIPPER).collision_free
    assert not choose_grasp(grasp, observation, config, gripper=load_gripper("robotiq_2f_140")).collision_free


def test_simgrasp_names_a_bad_gripper_before_any_work(tmp_path, capsys):
    code = main(["simgrasp", "--dataset", str(tmp_path / "no_dataset"), "--split", "test_seen", "--predictor",
                 "random", "--gripper", "robotiq", "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "neither a shipped gripper" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_simgrasp_with_the_franka_hand_end_to_end(sim_dataset, tmp_path, capsys):
    """On a dataset: the run records the Franka Hand as its simulated gripper, no executed grasp opens wider
    than its 80 mm, and a resume with another gripper is refused (its scenes would mix two grippers)."""
    import json

    franka = load_gripper("franka_hand")
    out = tmp_path / "franka"
    args = ["simgrasp", "--dataset", str(sim_dataset), "--split", "test_seen", "--out", str(out),
            "--no-progress", "--no-images", "--predictor", "oracle"]
    assert main([*args, "--gripper", "franka_hand"]) == 0
    settings = json.loads((out / "settings.json").read_text())
    assert settings["world"]["gripper"]["spec"]["max_width"] == franka.max_width == 0.08
    assert settings["world"]["gripper"]["spec"]["finger_width"] == franka.finger_width
    attempts = [a for s in json.loads((out / "report.json").read_text())["scenes"] for a in s["attempts"]]
    executed = [a["grasp"] for a in attempts if a["grasp"] is not None]
    assert executed and all(g[1] <= franka.max_width for g in executed)
    capsys.readouterr()
    assert main([*args, "--gripper", "graspnet"]) == 2
    assert "other settings (world)" in capsys.readouterr().err


def test_open_wide_executes_the_widest_opening_the_cloud_check_passes():
    """``EpisodeConfig.open_extra``: a 4 cm grasp (identity rotation: closing along y) with a neighbour's
    face at y = 3.4 cm: opened 5 mm wider its +y finger (1 cm thick: y ∈ 2.25–3.25 cm) still clears it,
    10 mm wider (2.5–3.5 cm) it would not; with nothing near it opens the whole 2 cm; capped where the
    opening stops growing (the face's points each alone in a 1 cm check voxel, so they stay where they
    are)."""
    from edgegrasp.sim.episode import OPEN_WIDE_STEP, opened_wider

    width, depth = 0.04, 0.02
    grasp = _one_grasp(width, depth)
    face = np.array([[depth - dx, 0.034, dz] for dx in (0.005, 0.025, 0.045) for dz in (-0.005, 0.005)])
    config = EpisodeConfig(open_extra=0.02)
    beside = opened_wider(grasp, SimpleNamespace(scene_points=lambda: face), config)
    assert beside.widths[0] == pytest.approx(width + OPEN_WIDE_STEP)
    assert choose_grasp(grasp, SimpleNamespace(scene_points=lambda: face), config).grasp.widths[0] == \
        pytest.approx(width + OPEN_WIDE_STEP)
    alone = opened_wider(grasp, SimpleNamespace(scene_points=lambda: face + [0.0, 0.5, 0.0]), config)
    assert alone.widths[0] == pytest.approx(width + 0.02)
    wide = _one_grasp(0.085, depth)  # opening 0.085 + 0.01 margin: 5 mm left before the 0.10 m cap
    capped = opened_wider(wide, SimpleNamespace(scene_points=lambda: face + [0.0, 0.5, 0.0]), config,
                          open_margin=0.01)
    assert capped.widths[0] == pytest.approx(0.09)
    assert np.array_equal(capped.rotations, wide.rotations)  # only the width changes
    with pytest.raises(InputError, match="open_extra"):
        EpisodeConfig(open_extra=0.0)
