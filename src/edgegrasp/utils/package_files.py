"""Files installed inside the ``edgegrasp`` package (shipped checkpoints, encoders, samples, models)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def package_path(*parts: str) -> Path:
    """The filesystem path of ``edgegrasp/<parts…>`` in this installation (it may not exist)."""
    return Path(str(resources.files("edgegrasp").joinpath(*parts)))
