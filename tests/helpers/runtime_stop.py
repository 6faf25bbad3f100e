"""A script for tests/runtime: ``python runtime_stop.py FOLDER WORKERS [EXECUTOR]`` runs slow items until
a signal stops it, then writes what it saw to ``FOLDER/stopped.json`` and exits with the stop's code
(``EXECUTOR`` ``ray``: the items are Ray tasks on the local instance that ``run_items`` starts)."""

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
    executor = sys.argv[3] if len(sys.argv) > 3 else "local"
    try:
        run_items(partial(mark_and_wait, str(folder)), range(8), workers=workers, executor=executor)
    except Interrupted as stop:
        alive = [p.pid for p in multiprocessing.active_children()]
        (folder / "stopped.json").write_text(json.dumps({"signal": stop.signal_number, "alive": alive}))
        sys.exit(stop.exit_code)
    sys.exit(0)
