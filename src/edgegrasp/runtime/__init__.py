"""The runtime layer: running work items (in this process, or a process pool) and stopping on signals.

A low layer, like ``utils``: it imports nothing of the package but ``edgegrasp.errors`` and
``edgegrasp.utils``, and every job (synth, graspness, eval, dump, the pretraining corpus, training and
the study) uses it rather than writing its own pool or signal handlers.

* :mod:`edgegrasp.runtime.items`: :func:`run_items`, :class:`Executor` (local, or Ray past one machine);
* :mod:`edgegrasp.runtime.signals`: :class:`Interrupted`, :func:`stop_on_signals`, :class:`StopSignals`;
* :mod:`edgegrasp.runtime.child`: :func:`~edgegrasp.runtime.child.run_in_child` (the study's stages).
"""

from edgegrasp.runtime.items import Executor, ItemError, ItemErrors, PerProcess, Progress, run_items
from edgegrasp.runtime.signals import Interrupted, StopSignals, exit_code, signal_name, stop_on_signals

__all__ = [
    "Executor",
    "Interrupted",
    "ItemError",
    "ItemErrors",
    "PerProcess",
    "Progress",
    "StopSignals",
    "exit_code",
    "run_items",
    "signal_name",
    "stop_on_signals",
]
