"""The failure geometry of simulated grasps against hand-computed cases, and its pooling."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from edgegrasp.sim.failures import (
    GEOMETRY_FIELDS,
    failure_markdown,
    failure_table,
    grasp_geometry,
    outcomes_by_object,
    outcomes_markdown,
)

DOWN = np.stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], axis=1)
"""Top-down grasp (columns: approach −z, closing +x, height −y)."""
SIDE = np.stack([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], axis=1)
"""Horizontal grasp along +x, closing along y."""


def _box(extents=(0.04, 0.06, 0.10), centre=(0.0, 0.0, 0.05)):
    """A box standing on the table: dense surface samples and its centre of mass (world, m)."""
    mesh = trimesh.creation.box(extents=extents)
    mesh.apply_translation(centre)
    points, _ = trimesh.sample.sample_surface(mesh, 20000, seed=0)
    return np.asarray(points), np.asarray(centre, float)


def test_top_down_grasp_on_a_standing_box_by_hand():
    # centre 8 cm up, fingertips 2 cm deeper: the band |y| <= 1 cm between z = 5 and 9 cm spans x = ±2 cm
    g = grasp_geometry(DOWN, np.array([0.0, 0.0, 0.08]), 0.05, 0.02, {7: _box()}, score_rank=3)
    assert g["object_id"] == 7 and g["score_rank"] == 3
    assert g["com_distance_m"] == pytest.approx(0.03, abs=1e-9)
    assert g["com_offset_approach_m"] == pytest.approx(0.03, abs=1e-9)  # the COM lies 3 cm ahead
    assert g["com_offset_closing_m"] == pytest.approx(0.0, abs=1e-9)
    assert g["extent_between_fingers_m"] == pytest.approx(0.04, abs=1e-3)
    assert g["width_minus_extent_m"] == pytest.approx(0.01, abs=1e-3)
    assert g["approach_from_down_deg"] == pytest.approx(0.0, abs=1e-6)
    assert g["centre_height_m"] == pytest.approx(0.08) and g["depth_m"] == pytest.approx(0.02)


def test_side_grasp_off_centre_and_the_nearest_object():
    # from −x towards +x at 2 cm height and 1.5 cm off the COM along y: closing across the 6 cm side
    far = _box(centre=(0.5, 0.5, 0.05))
    t = np.array([-0.03, 0.015, 0.02])
    g = grasp_geometry(SIDE, t, 0.08, 0.03, {1: far, 2: _box()}, score_rank=0)
    assert g["object_id"] == 2
    assert g["approach_from_down_deg"] == pytest.approx(90.0, abs=1e-6)
    assert g["com_offset_closing_m"] == pytest.approx(0.015, abs=1e-9)
    assert g["com_offset_height_m"] == pytest.approx(0.03, abs=1e-9)
    assert g["extent_between_fingers_m"] == pytest.approx(0.06, abs=1e-3)
    # a grasp beside the box, fingers over nothing: no extent, named as None (JSON null)
    miss = grasp_geometry(SIDE, np.array([-0.03, 0.2, 0.02]), 0.08, 0.02, {2: _box()}, score_rank=0)
    assert miss["extent_between_fingers_m"] is None and miss["width_minus_extent_m"] is None
    assert grasp_geometry(SIDE, t, 0.08, 0.03, {}, 0) == {}


def test_failure_table_pools_per_outcome():
    def attempt(reason, com, rank):
        geometry = {k: 0.0 for k in GEOMETRY_FIELDS} | {"com_distance_m": com, "score_rank": rank}
        return SimpleNamespace(reason=reason, geometry=geometry)

    attempts = [attempt("success", 0.01, 0), attempt("success", 0.03, 2), attempt("slipped", 0.05, 9)]
    attempts.append(SimpleNamespace(reason="no_grasp", geometry={}))
    table = failure_table(attempts)
    assert {k: v["count"] for k, v in table.items()} == {"success": 2, "slipped": 1, "no_grasp": 1}
    assert table["success"]["com_distance_m"]["median"] == pytest.approx(0.02)
    assert table["slipped"]["score_rank"]["median"] == 9
    assert table["no_grasp"]["com_distance_m"] == {"n": 0}
    lines = failure_markdown(table)
    assert lines[2].startswith("| success | 2 | 2.0 [1.5, 2.5]")  # cm, successes first
    assert any(line.startswith("| no_grasp | 1 | –") for line in lines)


def test_outcomes_by_object_counts_per_nearest_object():
    def attempt(reason, obj, name=None):
        geometry = {"object_id": obj} | ({"object_name": name} if name else {})
        return SimpleNamespace(reason=reason, geometry=geometry)

    attempts = [attempt("success", 65, "toy_prism"), attempt("slipped", 65, "toy_prism"),
                attempt("slipped", 65, "toy_prism"), attempt("collided", 7),  # a report from before names
                SimpleNamespace(reason="no_grasp", geometry={})]
    table = outcomes_by_object(attempts)
    assert table == {"7 object_007": {"collided": 1}, "65 toy_prism": {"success": 1, "slipped": 2}}
    lines = outcomes_markdown(table)
    assert lines[0] == "| object | attempts | SR | success | collided | slipped |"
    assert lines[2] == "| 7 object_007 | 1 | 0 % | 0 | 1 | 0 |"
    assert lines[3] == "| 65 toy_prism | 3 | 33 % | 1 | 0 | 2 |"
    assert outcomes_markdown({}) == []
