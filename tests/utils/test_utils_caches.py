"""Per-instance method caches that survive pickling (spawn / forkserver workers)."""

from __future__ import annotations

import pickle

from edgegrasp.utils.caches import InstanceCaches


class Squares(InstanceCaches):
    def __init__(self, maxsize: int) -> None:
        self.calls = 0
        self.add_cache("square", "_square", maxsize)

    def _square(self, x: int) -> int:
        self.calls += 1
        return x * x


def test_cache_caches_and_survives_a_pickle_round_trip_empty():
    s = Squares(maxsize=2)
    assert s.square(3) == 9 and s.square(3) == 9 and s.calls == 1
    t = pickle.loads(pickle.dumps(s))
    assert t.square.cache_info().currsize == 0 and t.square.cache_info().maxsize == 2
    assert t.square(3) == 9 and t.calls == 2  # recomputed in the copy: its cache started empty
    assert s.square.cache_info().currsize == 1  # the original keeps its values
