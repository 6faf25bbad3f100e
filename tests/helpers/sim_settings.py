"""The resume check of episode settings added after runs were recorded (``sim.runner.EPISODE_FIELDS_ADDED``),
shared by the tests of each episode rule."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import pytest

from edgegrasp.errors import InputError
from edgegrasp.sim.episode import EpisodeConfig
from edgegrasp.sim.runner import SETTINGS_FILE, _check_settings


def check_old_run_resumes(folder: Path, added: tuple[str, ...], **other) -> None:
    """A run recorded without the ``added`` episode fields resumes under today's defaults, and one with
    the ``other`` values (``EpisodeConfig`` fields) is refused as other settings."""
    record = {"episode": asdict(EpisodeConfig()), "seed": 0}
    old = {"episode": {k: v for k, v in record["episode"].items() if k not in added}, "seed": 0}
    (folder / SETTINGS_FILE).write_text(json.dumps(old))
    _check_settings(folder, json.loads(json.dumps(record)))  # resumes: the fields had their old values
    changed = {"episode": asdict(EpisodeConfig(**other)), "seed": 0}
    with pytest.raises(InputError, match="other settings"):
        _check_settings(folder, json.loads(json.dumps(changed)))
