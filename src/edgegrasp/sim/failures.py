"""Where a simulated grasp closes, and what the failures have in common (issue 22's taxonomy).

Before each executed grasp :func:`grasp_geometry` measures it against the scene as it is then (world =
table frame, z up, metres): the object nearest the grasp centre, the centre's distance from that object's
centre of mass (and its offsets along the gripper's approach x, closing y and height z axes), the
object's extent between the fingers (its surface samples within the gripper's height band, depth reach
and opening, each with a margin, projected on the closing axis) against the opening width, the
approach's angle from straight down, the depth, the centre's height above the table and the score
rank among the frame's grasps.
:func:`failure_table` pools them per outcome, so a run's report says *how* its failures differ from
its successes (and a model's from the oracle's); :func:`outcomes_by_object` counts the outcomes per
nearest object, so it also says *on what* they fail.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

GRASP_BAND_HALF_HEIGHT = 0.01
"""Half of the band around the grasp plane (along the height axis z) whose surface counts as "between
the fingers", m: the height of GraspNet's gripper box is 0.02 m."""
REACH_MARGIN = 0.01
"""Surface up to this far past the fingertips (and before the grasp centre) along the approach, and
beyond the open fingers along the closing axis, still counts as between the fingers, m (so an object
wider than the opening shows as a negative width − extent)."""
SURFACE_SAMPLES = 4000
"""Surface points sampled per object (seeded) for the extent measure."""
SAMPLE_SEED = 0
"""Seed of those samples: the same object gives the same numbers in every run."""
GEOMETRY_FIELDS = (
    "com_distance_m",
    "com_offset_approach_m",
    "com_offset_closing_m",
    "com_offset_height_m",
    "extent_between_fingers_m",
    "width_minus_extent_m",
    "approach_from_down_deg",
    "depth_m",
    "contact_angle_min_deg",
    "contact_angle_max_deg",
    "clusters_between_fingers",
    "centre_height_m",
    "score_rank",
)
"""The numbers of :func:`grasp_geometry` pooled by :func:`failure_table` (plus ``object_id``)."""


def surface_samples(mesh_path: str) -> np.ndarray:
    """(S, 3) float64 seeded surface samples of a mesh file, model frame, m."""
    import trimesh

    mesh = trimesh.load(str(mesh_path), force="mesh", process=False)
    points, _ = trimesh.sample.sample_surface(mesh, SURFACE_SAMPLES, seed=SAMPLE_SEED)
    return np.asarray(points, np.float64)


def grasp_geometry(
    rotation: np.ndarray,
    translation: np.ndarray,
    width: float,
    depth: float,
    objects: dict[int, tuple[np.ndarray, np.ndarray]],
    score_rank: int,
) -> dict:
    """One grasp against the objects as they stand.

    Args:
        rotation: (3, 3) grasp → world, columns approach x, closing y, height z.
        translation: (3,) grasp centre, world, m.
        width, depth: opening width and approach depth, m.
        objects: object id → ((S, 3) world surface samples, (3,) world centre of mass), m.
        score_rank: the grasp's place among the frame's grasps by score (0 = the best).
    Returns:
        ``object_id`` (nearest surface to the centre) and :data:`GEOMETRY_FIELDS` (extent None when no
        surface lies between the fingers); {} when there is no object.
    """
    if not objects:
        return {}
    t = np.asarray(translation, np.float64)
    r = np.asarray(rotation, np.float64)
    nearest = min(objects, key=lambda i: float(np.min(np.linalg.norm(objects[i][0] - t, axis=1))))
    surface, com = objects[nearest]
    local = (surface - t) @ r  # grasp-frame coordinates: approach, closing, height
    between = (
        (np.abs(local[:, 2]) <= GRASP_BAND_HALF_HEIGHT)
        & (local[:, 0] >= -REACH_MARGIN)
        & (local[:, 0] <= depth + REACH_MARGIN)
        & (np.abs(local[:, 1]) <= width / 2 + REACH_MARGIN)
    )
    extent = float(np.ptp(local[between, 1])) if between.any() else None  # None: JSON's null, not NaN
    offset = (np.asarray(com, np.float64) - t) @ r
    down = float(np.degrees(np.arccos(np.clip(-r[2, 0], -1.0, 1.0))))  # approach x against −z
    return {
        "object_id": int(nearest),
        "com_distance_m": float(np.linalg.norm(offset)),
        "com_offset_approach_m": float(offset[0]),
        "com_offset_closing_m": float(abs(offset[1])),
        "com_offset_height_m": float(abs(offset[2])),
        "extent_between_fingers_m": extent,
        "width_minus_extent_m": None if extent is None else float(width) - extent,
        "approach_from_down_deg": down,
        "depth_m": float(depth),
        "centre_height_m": float(t[2]),
        "score_rank": int(score_rank),
    }


def failure_table(attempts) -> dict[str, dict]:
    """Per outcome (``success``, ``slipped``, ...): the count and the median (and quartiles) of every
    :data:`GEOMETRY_FIELDS` value over the attempts that carry it (None and NaN left out)."""
    values: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    counts: dict[str, int] = defaultdict(int)
    for a in attempts:
        counts[a.reason] += 1
        for key in GEOMETRY_FIELDS:
            v = (a.geometry or {}).get(key)
            if v is not None and math.isfinite(v):
                values[a.reason][key].append(float(v))
    out = {}
    for reason, n in counts.items():
        row: dict = {"count": n}
        for key in GEOMETRY_FIELDS:
            v = values[reason][key]
            row[key] = (
                {
                    "n": len(v),
                    "median": float(np.median(v)),
                    "q1": float(np.quantile(v, 0.25)),
                    "q3": float(np.quantile(v, 0.75)),
                }
                if v
                else {"n": 0}
            )
        out[reason] = row
    return out


def outcomes_by_object(attempts) -> dict[str, dict[str, int]]:
    """Per object nearest the executed grasp (``"<id> <name>"``, by id; attempts without a measured grasp
    left out): how many attempts ended in each outcome."""
    counts: dict[tuple[int, str], dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for a in attempts:
        g = a.geometry or {}
        if "object_id" in g:
            key = (int(g["object_id"]), str(g.get("object_name") or f"object_{int(g['object_id']):03d}"))
            counts[key][a.reason] += 1
    return {f"{i} {name}": dict(counts[(i, name)]) for i, name in sorted(counts)}


def outcomes_markdown(table: dict[str, dict[str, int]]) -> list[str]:
    """:func:`outcomes_by_object` as markdown lines: one row per object, its attempts and SR, then every
    outcome that occurs in the table."""
    if not table:
        return []
    reasons = sorted({r for row in table.values() for r in row}, key=lambda r: (r != "success", r))
    lines = ["| object | attempts | SR | " + " | ".join(reasons) + " |", "|---" * (3 + len(reasons)) + "|"]
    for name, row in table.items():
        n = sum(row.values())
        cells = " | ".join(str(row.get(r, 0)) for r in reasons)
        lines.append(f"| {name} | {n} | {100 * row.get('success', 0) / n:.0f} % | {cells} |")
    return lines


TABLE_COLUMNS = (
    ("com_distance_m", "centre–COM cm", 100.0),
    ("com_offset_height_m", "COM off plane cm", 100.0),
    ("width_minus_extent_m", "width − extent cm", 100.0),
    ("approach_from_down_deg", "from down °", 1.0),
    ("depth_m", "depth cm", 100.0),
    ("score_rank", "rank", 1.0),
)
"""The columns of the markdown table: field, header, unit factor."""


def failure_markdown(table: dict[str, dict]) -> list[str]:
    """The table as markdown lines: one row per outcome, medians [quartiles]."""
    if not table:
        return []
    head = "| outcome | n | " + " | ".join(h for _, h, _ in TABLE_COLUMNS) + " |"
    lines = [head, "|---" * (2 + len(TABLE_COLUMNS)) + "|"]
    for reason in sorted(table, key=lambda r: (r != "success", r)):
        row = table[reason]
        cells = []
        for key, _, f in TABLE_COLUMNS:
            s = row[key]
            cells.append(
                f"{f * s['median']:.1f} [{f * s['q1']:.1f}, {f * s['q3']:.1f}]" if s.get("n") else "–"
            )
        lines.append(f"| {reason} | {row['count']} | " + " | ".join(cells) + " |")
    return lines
