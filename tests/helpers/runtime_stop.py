"""A script for tests/runtime: ``python runtime_stop.py FOLDER WORKERS`` runs slow items until a
signal stops it, then writes what it saw to ``FOLDER/stopped.json`` and exits with the stop's code."""

from __future__ import annotations

import json
import multiprocessing
import sys
from functools import partial
from pathlib import Path

from edgegrasp.runtime import Interrupted, run_items
from helpers.runtime_jobs import mark_and_wait

if __name__ == "__main__":
    folder, workers = Path(sys.argv[1]), int(sys.argv[2])
    try:
        run_items(partial(mark_and_wait, str(folder)), range(8), workers=workers)
    except Interrupted as stop:
        alive = [p.pid for p in multiprocessing.active_children()]
        (folder / "stopped.json").write_text(json.dumps({"signal": stop.signal_number, "alive": alive}))
        sys.exit(stop.exit_code)
    sys.exit(0)
