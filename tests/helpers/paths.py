"""Where the tests find data that is not in the repository."""

from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
REALSENSE_ENV = "EDGEGRASP_REALSENSE_EXAMPLE"
"""Environment variable naming the real RealSense frame's folder."""
REALSENSE_FILES = ("color.png", "depth.png", "meta.mat", "workspace_mask.png")
"""The frame's files (GraspNet layout)."""


def realsense_example_dir() -> Path:
    """The real RealSense frame's folder: ``$EDGEGRASP_REALSENSE_EXAMPLE``, else
    ``<repo>/../shared/data/realsense_example``."""
    env = os.environ.get(REALSENSE_ENV)
    return Path(env) if env else REPO.parent / "shared" / "data" / "realsense_example"


def realsense_example_missing(root: Path | None = None) -> str | None:
    """Why the frame cannot be used (a skip reason), or None when all its files are there."""
    root = root or realsense_example_dir()
    missing = [name for name in REALSENSE_FILES if not (root / name).is_file()]
    if missing:
        return f"real RealSense example not found ({root / missing[0]}); set {REALSENSE_ENV}"
    return None


ORACLE_PYTHON_ENV = "EDGEGRASP_ORACLE_PYTHON"
"""Environment variable naming an interpreter that has graspnetAPI (the oracle's side environment)."""
ORACLE_TOOLS_ENV = "EDGEGRASP_ORACLE_TOOLS"
"""Environment variable naming the oracle tools' folder (default: ``<repo>/../shared/tools/...``)."""


def oracle_tools_dir() -> Path:
    env = os.environ.get(ORACLE_TOOLS_ENV)
    return Path(env) if env else REPO.parent / "shared" / "tools" / "graspnet_oracle"


def oracle_missing() -> str | None:
    """Why the graspnetAPI oracle cannot run here (a skip reason), or None when it can."""
    if not os.environ.get(ORACLE_PYTHON_ENV):
        return f"set {ORACLE_PYTHON_ENV} to run the graspnetAPI oracle"
    if not (oracle_tools_dir() / "graspnet_oracle.py").is_file():
        return f"oracle tools not found in {oracle_tools_dir()} (set {ORACLE_TOOLS_ENV})"
    return None
