"""Ray as the engine of :func:`edgegrasp.runtime.run_items` past one machine (``executor="ray"``).

Every item becomes a Ray task (one CPU each; the cluster's CPUs decide how many run at once, ``workers``
does not), with the same function, the same error handling and the same results as the local backend:
a job's outputs depend on its seeds, not on where an item ran, so they are the same byte for byte.
A :class:`~edgegrasp.runtime.items.PerProcess` function is built once per Ray worker process.

Ray is an optional extra (``pip install 'edgegrasp[ray]'``). ``run_items(...,
executor=Executor("ray", ray_address=...))`` calls :func:`connect`, which joins a cluster
(``ray.init(address=...)``: ``"auto"`` on a node of a running cluster, ``"ray://HEAD:10001"`` from
outside) unless this process has joined one already; with no address, ``ray.init()`` joins the cluster
that ``RAY_ADDRESS`` names, else starts a local one. Every node
needs the package installed and the job's folders on a shared filesystem (the tasks read and write
them where they run).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator, Sequence
from typing import Any

from edgegrasp.errors import InputError

CACHE_SIZE = 4
"""Per-process functions a Ray worker keeps built (one per recent ``run_items`` call)."""


def ray_module():
    """``ray``, or an ``InputError`` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise InputError(
            "executor 'ray' needs Ray: pip install 'edgegrasp[ray]' (or pip install ray)"
        ) from None
    return ray


def connect(address: str | None = None, **init_kwargs) -> None:
    """Join the Ray cluster at ``address`` (None: ``RAY_ADDRESS``, else a new local instance), unless
    this process is connected already. ``init_kwargs`` go to ``ray.init`` (``num_cpus`` for a local one).

    ``ray.init`` installs its own SIGTERM handler in native code (it prints a stack and aborts, exit
    134): the Python handler in place before (``stop_on_signals``' within ``run_items``) is put back, so
    that SIGTERM stops a job on Ray as it stops a local one (cancelled tasks, exit 143).
    """
    ray = ray_module()
    if not ray.is_initialized():
        main = threading.current_thread() is threading.main_thread()
        handler = signal.getsignal(signal.SIGTERM) if main else None
        ray.init(address=address, **init_kwargs)
        if handler is not None:
            signal.signal(signal.SIGTERM, handler)


_BUILT: dict[str, Any] = {}
"""A Ray worker's per-process functions, by the object id of the function shipped to it."""
_REMOTE: list = []
"""The Ray remote function (made on first use: ``ray`` is imported only then)."""


def _ray_task(key: str, holder: list, label: str, item, errors):
    from edgegrasp.runtime.items import _build, _call_item

    if key not in _BUILT:
        ray = ray_module()
        while len(_BUILT) >= CACHE_SIZE:
            _BUILT.pop(next(iter(_BUILT)))
        _BUILT[key] = _build(ray.get(holder[0]))
    return _call_item(_BUILT[key], label, item, errors)


def in_ray(fn, items: Sequence, labels: Sequence[str], errors, address: str | None = None
           ) -> Iterator[tuple[int, Any]]:
    """``(index, result)`` of every item as its Ray task completes, on the cluster :func:`connect` joins
    (``address``); closing the generator (an error, Ctrl-C, SIGTERM) cancels the tasks not finished."""
    ray = ray_module()
    connect(address)
    if not _REMOTE:
        _REMOTE.append(ray.remote(num_cpus=1)(_ray_task))
    fn_ref = ray.put(fn)  # shipped once, not with every item
    pending = {
        _REMOTE[0].remote(fn_ref.hex(), [fn_ref], labels[i], item, errors): i for i, item in enumerate(items)
    }
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                index = pending.pop(ref)
                yield index, _result(ray, ref, errors)
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)


def _result(ray, ref, errors):
    """The task's result; its exception as it was raised in the task (named errors unchanged); a task
    whose worker or node died as the local backend's dead-worker :class:`ItemError`."""
    from edgegrasp.runtime.items import ItemError

    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, BaseException):
            raise cause from None
        raise
    except ray.exceptions.RayError as exc:  # worker crashed, node died, object lost
        hint = errors.resume_hint if errors else ""
        error = errors.error if errors else ItemError
        raise error(f"a worker process died ({type(exc).__name__}: {exc}; killed, or out of memory?){hint}"
                    ) from None
