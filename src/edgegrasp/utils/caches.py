"""Per-instance LRU caches of methods that survive pickling.

A ``functools.lru_cache`` wrapper of a bound method cannot be pickled, so an object holding one cannot be
sent to a ``spawn`` or ``forkserver`` worker (DataLoader workers in a spawned process, the default start
method from Python 3.14 on). :class:`InstanceCaches` keeps the wrappers out of the pickled state and
rebuilds them, empty, when the object is unpickled: each process fills its own cache, as forked workers
already did.
"""

from __future__ import annotations

import functools
from typing import Any

CACHE_SPECS_ATTR = "_instance_cache_specs"
"""Instance attribute mapping each cache's attribute name to (method name, maxsize)."""


class InstanceCaches:
    """Mixin: :meth:`add_cache` binds an LRU-cached method to the instance; pickling drops the cached
    values (never the settings) and unpickling starts each cache empty."""

    def add_cache(self, name: str, method: str, maxsize: int | None) -> None:
        """``self.<name>`` becomes ``functools.lru_cache(maxsize)(self.<method>)``."""
        specs = self.__dict__.setdefault(CACHE_SPECS_ATTR, {})
        specs[name] = (method, maxsize)
        setattr(self, name, functools.lru_cache(maxsize)(getattr(self, method)))

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        for name in state.get(CACHE_SPECS_ATTR, {}):
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        for name, (method, maxsize) in state.get(CACHE_SPECS_ATTR, {}).items():
            setattr(self, name, functools.lru_cache(maxsize)(getattr(self, method)))
