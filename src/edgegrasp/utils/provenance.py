"""Which code wrote a file: the package version and, in a git checkout, the commit and whether the tree
had uncommitted changes (in every checkpoint: :func:`edgegrasp.models.checkpoint.save_checkpoint`)."""

from __future__ import annotations

import functools
import subprocess
from pathlib import Path

GIT_TIMEOUT_S = 10.0
"""Longest wait for a ``git`` call; past it (or without git, or outside a checkout) the SHA is None."""


def _git(*args: str) -> str | None:
    here = Path(__file__).resolve().parent
    try:
        done = subprocess.run(["git", "-C", str(here), *args], capture_output=True, text=True,
                              timeout=GIT_TIMEOUT_S, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


@functools.lru_cache(maxsize=1)
def code_version() -> dict[str, str | bool | None]:
    """``{"package_version", "git_sha", "git_dirty"}`` of the code this process runs (computed once).

    ``git_sha`` is the HEAD commit of the checkout the package is imported from (None for an installed
    wheel or without git); ``git_dirty`` is True when tracked files differ from it (None without a SHA).
    """
    from edgegrasp._version import __version__

    sha = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no") if sha else None
    dirty = None if status is None else bool(status)
    return {"package_version": __version__, "git_sha": sha, "git_dirty": dirty}
