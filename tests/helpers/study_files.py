"""The tiny study of the study tests (two rows, one seed, one split, one step) and a study folder's
files compared without what differs between any two runs (its own path, wall times)."""

from __future__ import annotations

import json
import re
from pathlib import Path

from edgegrasp.study.config import StudyConfig
from edgegrasp.utils.config import config_from_dict


def tiny_study_config(root, **kw) -> StudyConfig:
    """The tiny study on the dataset at ``root``; ``kw`` replaces its top-level keys."""
    data = {
        "dataset": str(root),
        "size": "tiny",
        "variants": ["edgegrasp", "gsnet"],
        "seeds": [0],
        "splits": ["test_seen"],
        "budget": {"epochs": 1, "steps_per_epoch": 1},
    }
    data.update(kw)
    return config_from_dict(StudyConfig, data)


def no_times(value):
    """A report without its wall times (keys ending in ``_s``), which differ between any two runs."""
    if isinstance(value, dict):
        return {k: no_times(v) for k, v in value.items() if not k.endswith("_s")}
    if isinstance(value, list):
        return [no_times(v) for v in value]
    return value


MINUTES = re.compile(r"\| \d+\.\d min \|")
"""A training-time cell of ``tables.md``."""


def study_files(root: Path) -> dict[str, object]:
    """Every file of a study folder, its own path written ``STUDY`` and its wall times left out (keys
    ending in ``_s``, ``time/`` scalars, ``N.N min`` cells); logs are left out (they print step times).
    Checkpoints, dumps, per-frame arrays and charts are their bytes."""
    out: dict[str, object] = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if not p.is_file() or rel.startswith("logs/"):
            continue
        if p.suffix not in (".json", ".md", ".yaml", ".csv"):
            out[rel] = p.read_bytes()
            continue
        text = p.read_text().replace(str(Path(root).resolve()), "STUDY")
        if p.suffix == ".json":
            out[rel] = no_times(json.loads(text))
        else:
            out[rel] = [MINUTES.sub("| T |", line) for line in text.splitlines() if ",time/" not in line]
    return out
