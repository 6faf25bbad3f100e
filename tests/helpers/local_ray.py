"""The local Ray instance of the Ray tests: 2 CPUs, started by the test module, shut down after."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def local_ray_instance(num_cpus: int = 2) -> Iterator[None]:
    """A local instance whose workers import what this process imports (the package, tests/helpers)."""
    import ray

    before = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    try:
        ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
        yield
    finally:
        ray.shutdown()
        if before is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = before
