"""Outputs of ``edgegrasp simgrasp``: ``report.md`` (the paper's table layout), ``report.json`` and a
contact sheet of every attempt (``contact_sheet.png``), plus each attempt's picture.

Table layout (paper Tables IV / V): ``Scene | Number of objects | Attempt | SR | CR`` per scene and an
``Average`` row (means over the scenes, as the paper's), then a ``Pooled`` row (Σ successes / Σ attempts,
Σ successes / Σ objects, each with its 95 % Wilson score interval) and the failure reasons.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.sim.episode import Choice, EpisodeResult
from edgegrasp.sim.failures import failure_markdown, failure_table, outcomes_by_object, outcomes_markdown
from edgegrasp.sim.gripper import FAILURE_REASONS, GraspOutcome
from edgegrasp.sim.world import Observation
from edgegrasp.utils.atomic import write_text_atomic
from edgegrasp.utils.stats import wilson_interval

THUMB_WIDTH = 320
"""Width of an attempt's picture, px."""
SHEET_COLUMNS = 6
"""Pictures per row of the contact sheet."""
SHEET_MAX_ATTEMPTS = 120
"""Largest number of attempts drawn on the contact sheet (the first ones)."""
SUCCESS_RGB = (40, 200, 40)
FAILURE_RGB = (230, 40, 40)
BANNER_PX = 18
"""Height of the text banner under each picture, px."""


def attempt_picture(
    observation: Observation, choice: Choice, outcome: GraspOutcome, title: str
) -> Image.Image:
    """The frame with the executed grasp drawn (green: success, red: failure) and a banner line."""
    from edgegrasp.viz.overlay import draw_grasps

    color = SUCCESS_RGB if outcome.success else FAILURE_RGB
    grasp = choice.grasp if choice.grasp is not None else GraspSet.empty()
    image = draw_grasps(
        observation.rgb,
        grasp,
        observation.intrinsics,
        line_width=3,
        colors=np.array([color] * len(grasp), np.uint8) if len(grasp) else None,
    )
    scale = THUMB_WIDTH / image.width
    image = image.resize((THUMB_WIDTH, max(1, int(round(image.height * scale)))))
    canvas = Image.new("RGB", (image.width, image.height + BANNER_PX), (255, 255, 255))
    canvas.paste(image, (0, 0))
    ImageDraw.Draw(canvas).text((4, image.height + 3), f"{title}: {outcome.reason}", fill=color)
    return canvas


def contact_sheet(root: Path, results: list[EpisodeResult], path: Path) -> Path | None:
    """Tile the attempts' pictures (``root``-relative paths in the results) into one PNG."""
    files = [root / a.image for r in results for a in r.attempts if a.image and (root / a.image).is_file()]
    files = files[:SHEET_MAX_ATTEMPTS]
    if not files:
        return None
    thumbs = [Image.open(f).convert("RGB") for f in files]
    w, h = max(t.width for t in thumbs), max(t.height for t in thumbs)
    cols = min(SHEET_COLUMNS, len(thumbs))
    rows = int(np.ceil(len(thumbs) / cols))
    sheet = Image.new("RGB", (cols * w, rows * h), (255, 255, 255))
    for k, thumb in enumerate(thumbs):
        sheet.paste(thumb, ((k % cols) * w, (k // cols) * h))
    path.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(path)
    return path


def summary(results: list[EpisodeResult]) -> dict:
    """Average (per-scene means, the paper's) and pooled SR / CR, and failure counts."""
    if not results:
        return {"scenes": 0}
    attempts = sum(len(r.attempts) for r in results)
    successes = sum(r.successes for r in results)
    objects = sum(r.num_objects for r in results)
    reasons = Counter(a.reason for r in results for a in r.attempts)
    return {
        "scenes": len(results),
        "mean_objects": float(np.mean([r.num_objects for r in results])),
        "mean_attempts": float(np.mean([len(r.attempts) for r in results])),
        "mean_sr": float(np.mean([r.success_rate for r in results])),
        "mean_cr": float(np.mean([r.completion_rate for r in results])),
        "attempts": attempts,
        "successes": successes,
        "objects": objects,
        "pooled_sr": successes / attempts if attempts else 0.0,
        "pooled_cr": min(1.0, successes / objects) if objects else 0.0,
        "pooled_sr_ci95": list(wilson_interval(successes, attempts)),
        "pooled_cr_ci95": list(wilson_interval(min(successes, objects), objects)),
        "failures": {k: int(reasons.get(k, 0)) for k in FAILURE_REASONS},
        "left_table": int(sum(len(r.left_table) for r in results)),
        "failure_geometry": failure_table([a for r in results for a in r.attempts]),
        "outcomes_by_object": outcomes_by_object([a for r in results for a in r.attempts]),
        "mean_wall_s": float(np.mean([r.wall_s for r in results])),
    }


def _pct(x: float) -> str:
    return f"{100 * x:.2f}%"


def _ci(interval) -> str:
    return f"[{100 * interval[0]:.1f}, {100 * interval[1]:.1f}]"


def markdown(results: list[EpisodeResult], header: dict) -> str:
    """``report.md``: the run's settings, the paper-layout table, failure reasons."""
    mode = results[0].mode if results else header.get("mode", "clutter")
    table = "IV (clutter removal)" if mode == "clutter" else "V (ordered grasping)"
    lines = [f"# simgrasp: {header.get('predictor', '?')} — paper Table {table}", ""]
    lines += [f"- {k}: `{v}`" for k, v in header.items()]
    lines += ["", "| Scene | Number of objects | Attempt | SR | CR |", "|---|---|---|---|---|"]
    for r in results:
        lines.append(
            f"| scene_{r.scene_id:04d} | {r.num_objects} | {len(r.attempts)} | "
            f"{_pct(r.success_rate)} | {_pct(r.completion_rate)} |"
        )
    s = summary(results)
    if results:
        lines.append(
            f"| **Average** | {s['mean_objects']:.2f} | {s['mean_attempts']:.2f} | "
            f"{_pct(s['mean_sr'])} | {_pct(s['mean_cr'])} |"
        )
        lines.append(
            f"| Pooled | {s['objects']} | {s['attempts']} "
            f"| {_pct(s['pooled_sr'])} {_ci(s['pooled_sr_ci95'])} "
            f"| {_pct(s['pooled_cr'])} {_ci(s['pooled_cr_ci95'])} |"
        )
        failures = ", ".join(f"{k} {v}" for k, v in s["failures"].items())
        lines += [
            "",
            f"Failures: {failures}. Objects that left the table (not counted): {s['left_table']}. "
            f"Mean episode wall time {s['mean_wall_s']:.1f} s.",
            "",
        ]
        geometry = failure_markdown(s["failure_geometry"])
        if any(row.get("com_distance_m", {}).get("n") for row in s["failure_geometry"].values()):
            lines += [
                "Where the grasps closed, per outcome: median [quartiles] of the grasp centre's distance "
                "from the nearest object's centre of mass, the COM's offset from the grasp plane, the "
                "opening width minus the object's extent between the fingers, the approach's angle from "
                "straight down, the depth and the score rank (`sim/failures.py`).",
                "",
                *geometry,
                "",
            ]
        by_object = outcomes_markdown(s["outcomes_by_object"])
        if by_object:
            lines += ["Outcomes by the object nearest each executed grasp:", "", *by_object, ""]
        lines += [
            "SR = successful attempts / attempts; CR = successful attempts / objects (targets in "
            "ordered grasping), as in the paper. Average = mean over scenes (the paper's row); "
            "Pooled = sums over all scenes, with its 95 % Wilson score interval in brackets (attempts "
            "counted as independent trials)."
        ]
    return "\n".join(lines) + "\n"


def write_reports(root: Path, results: list[EpisodeResult], header: dict) -> dict[str, Path]:
    """Write ``report.md``, ``report.json`` and ``contact_sheet.png`` into ``root``."""
    root = Path(root)
    paths = {"markdown": root / "report.md", "json": root / "report.json"}
    write_text_atomic(paths["markdown"], markdown(results, header))
    data = {"settings": header, "summary": summary(results), "scenes": [r.to_dict() for r in results]}
    write_text_atomic(paths["json"], json.dumps(data, indent=1))
    sheet = contact_sheet(root, results, root / "contact_sheet.png")
    if sheet is not None:
        paths["contact_sheet"] = sheet
    return paths
