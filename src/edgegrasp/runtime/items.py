"""Run a function over work items: in this process (``workers <= 1``) or in a ``spawn`` process pool.

One code path for both (the same calls, the same error handling, the same bar), used by ``synth``,
``graspness``, ``eval``, ``dump``, ``simgrasp`` and the pretraining corpus:

* **Ctrl-C and SIGTERM** (:mod:`edgegrasp.runtime.signals`): workers ignore SIGINT; the main process
  cancels the items not started, terminates the workers (their items are redone on resume, no
  zombie is left) and raises :class:`~edgegrasp.runtime.signals.Interrupted` (a ``KeyboardInterrupt``
  that knows its signal and exit code).
* **The first error cancels the rest**: named errors (``EdgeGraspError``) pass unchanged; with
  :class:`ItemErrors`, any other exception becomes one line naming the item (its traceback saved in a
  file), without, it passes with a note naming the item. A worker process that dies is an
  :class:`ItemError`.
* **A progress bar** (tqdm: rate and ETA), steps per item or per result (:class:`Progress`).
* **Resume**: ``done(item)`` skips the items whose output exists.
* **Results** in item order; ``on_result(item, result)`` sees them as they complete.
* **Per-process state**: :class:`PerProcess` builds the function once per process (a model, caches).
* **Past one machine**: ``executor="ray"`` (or ``Executor("ray", ray_address=...)``, :class:`Executor`)
  runs every item as a Ray task (:mod:`.ray_backend`), with the same errors, bar and results.

The function and items of a pool must be picklable (module-level functions, ``functools.partial``).
"""

from __future__ import annotations

import multiprocessing
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from edgegrasp.errors import EdgeGraspError, InputError
from edgegrasp.runtime.signals import (
    Interrupted,
    ignore_sigint,
    last_signal,
    sigint_ignored,
    signal_count,
    stop_on_signals,
)
from edgegrasp.utils.atomic import write_text_atomic

EXECUTORS = ("local", "ray")
"""Where items run: this machine (inline or a process pool), or Ray tasks (a cluster)."""
SPAWN = multiprocessing.get_context("spawn")
"""Workers start from a fresh interpreter (no fork: safe with threads, BLAS pools and CUDA)."""
WORKER_JOIN_TIMEOUT_S = 10.0
"""How long a terminated worker may take to exit before the next is joined."""


class ItemError(EdgeGraspError):
    """A work item failed with an unexpected error, or its worker process died; the message names the
    item (and where its traceback was written, when it was)."""


@dataclass(frozen=True)
class ItemErrors:
    """How unexpected item failures are reported.

    Attributes:
        error: the :class:`ItemError` class raised, ``"<label>: <Type>: <message> (traceback in ...)"``.
        traceback_dir: where ``<label's first words>.txt`` receives the traceback (None: not saved).
        resume_hint: appended to the message about a dead worker process (``": rerun to resume"``).
    """

    error: type[ItemError] = ItemError
    traceback_dir: Path | None = None
    resume_hint: str = ""


@dataclass(frozen=True)
class Progress:
    """A tqdm bar over the items (rate, ETA).

    Attributes:
        desc, unit: the bar's label and unit.
        total: its length (default: the items to run).
        steps: bar steps a result is worth (default 1 per item), e.g. the frames a scene held.
        postfix: the bar's postfix after a result (``{"AP": "41.2"}`` or a string), or None.
        smoothing: tqdm's rate smoothing.
        enabled: False shows nothing.
    """

    desc: str
    unit: str = "it"
    total: int | None = None
    steps: Callable[[Any], int] | None = None
    postfix: Callable[[Any], dict | str] | None = None
    smoothing: float = 0.3
    enabled: bool = True


@dataclass(frozen=True)
class Executor:
    """Where :func:`run_items` runs the items; the jobs take it (or its ``kind`` alone) as ``executor=``.

    Attributes:
        kind: ``"local"`` (this machine: inline or a process pool) or ``"ray"`` (a Ray task per item,
            :mod:`edgegrasp.runtime.ray_backend`; ``workers`` is then the cluster's business).
        ray_address: with ``"ray"``, the cluster to join (``ray.init(address=...)``: ``"auto"``,
            ``"ray://HEAD:10001"``); None: the one this process joined already, else ``RAY_ADDRESS``,
            else a new local instance.
    Raises:
        InputError: an unknown kind; a ``ray_address`` for the local kind.
    """

    kind: str = "local"
    ray_address: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in EXECUTORS:
            raise InputError(f"executor must be one of {', '.join(EXECUTORS)}, got {self.kind!r}")
        if self.ray_address is not None and self.kind != "ray":
            raise InputError(f"ray_address {self.ray_address!r} is for executor 'ray', not {self.kind!r}")

    @classmethod
    def of(cls, executor: str | Executor) -> Executor:
        """``executor`` itself, or the executor of that kind (``"ray"``: the default cluster)."""
        return executor if isinstance(executor, Executor) else cls(executor)


@dataclass(frozen=True)
class PerProcess:
    """``factory()`` is called once per process (the main one when inline, each worker otherwise) and
    returns the function applied to that process's items: a model, an evaluator with its caches."""

    factory: Callable[[], Callable]


def run_items(
    fn: Callable | PerProcess,
    items: Iterable,
    *,
    workers: int = 1,
    label: Callable[[Any], str] | None = None,
    progress: Progress | None = None,
    done: Callable[[Any], bool] | None = None,
    on_result: Callable[[Any, Any], None] | None = None,
    errors: ItemErrors | None = None,
    executor: str | Executor = "local",
) -> list:
    """``fn(item)`` for every item not ``done``; the results in item order.

    Args:
        fn: the function, or a :class:`PerProcess` factory of it.
        items: the work items.
        workers: processes; ``<= 1`` runs the items here, one after the other.
        label: an item's name in messages (``"scene 0003"``); default ``"item N"``.
        progress: the bar (None: no bar).
        done: True for an item whose output exists already: it is skipped (resume).
        on_result: called in this process with ``(item, result)`` as each item completes.
        errors: how an unexpected exception is reported (None: it passes unchanged, with a note).
        executor: an :class:`Executor`, or its kind: ``"local"`` (this machine: inline or a process
            pool) or ``"ray"`` (a Ray task per item; ``workers`` is then the cluster's business).
    Returns:
        The results of the items run (the ``done`` ones left out), in item order.
    Raises:
        Interrupted: Ctrl-C or SIGTERM, after the workers are stopped.
        ItemError: with ``errors``, an item failed unexpectedly; always, a worker process died.
        Exception: the first item's error otherwise; the items not started are cancelled.
    """
    executor = Executor.of(executor)
    todo = [item for item in items if done is None or not done(item)]
    labels = [label(item) if label else f"item {i}" for i, item in enumerate(todo)]
    results: list = [None] * len(todo)
    bar = _bar(progress, len(todo))
    signals_before = signal_count()
    try:
        with stop_on_signals(), closing(_execute(fn, todo, labels, workers, errors, executor)) as completed:
            for index, result in completed:
                results[index] = result
                if on_result is not None:
                    on_result(todo[index], result)
                _advance(bar, progress, result)
    except KeyboardInterrupt as exc:
        if not isinstance(exc, Interrupted) and signal_count() > signals_before:
            # our SIGTERM handler's Interrupted, re-raised as a plain KeyboardInterrupt by a library
            # that checks signals itself (Ray's wait does)
            raise Interrupted(last_signal()) from None
        raise Interrupted.from_keyboard_interrupt(exc) from None
    finally:
        if bar is not None:
            bar.close()
    return results


def _bar(progress: Progress | None, count: int):
    if progress is None:
        return None
    from tqdm import tqdm

    total = count if progress.total is None else progress.total
    return tqdm(total=total, desc=progress.desc, unit=progress.unit, disable=not progress.enabled,
                smoothing=progress.smoothing)


def _advance(bar, progress: Progress | None, result) -> None:
    if bar is None:
        return
    bar.update(1 if progress.steps is None else progress.steps(result))
    if progress.postfix is not None:
        postfix = progress.postfix(result)
        if isinstance(postfix, str):
            bar.set_postfix_str(postfix)
        else:
            bar.set_postfix(postfix)


def _execute(fn, items: Sequence, labels: Sequence[str], workers: int, errors: ItemErrors | None,
             executor: Executor = Executor()) -> Iterator[tuple[int, Any]]:
    """``(index, result)`` of every item as it completes (a generator: closing it stops the pool)."""
    if executor.kind == "ray" and items:
        from edgegrasp.runtime.ray_backend import in_ray

        return in_ray(fn, items, labels, errors, executor.ray_address)
    if workers <= 1 or not items:
        return _inline(fn, items, labels, errors)
    return _in_pool(fn, items, labels, min(workers, len(items)), errors)


def _inline(fn, items: Sequence, labels: Sequence[str], errors: ItemErrors | None) -> Iterator[tuple]:
    if not items:
        return  # nothing to build the function for
    call = _build(fn)
    for index, (item, label) in enumerate(zip(items, labels)):
        yield index, _call_item(call, label, item, errors)


def _build(fn) -> Callable:
    return fn.factory() if isinstance(fn, PerProcess) else fn


def _call_item(call: Callable, label: str, item, errors: ItemErrors | None):
    """``call(item)``. A named error passes unchanged; another exception becomes one :class:`ItemError`
    line naming the item when ``errors`` says so (its traceback in a file), else it passes with a note
    naming the item."""
    try:
        return call(item)
    except EdgeGraspError:
        raise  # a named error names its file or field already
    except Exception as exc:
        if errors is None:
            if hasattr(exc, "add_note"):  # Python >= 3.11: shown under the traceback, not in str(exc)
                exc.add_note(f"(while running {label})")
            raise
        raise errors.error(f"{label}: {type(exc).__name__}: {exc} ({_save_traceback(label, errors)})"
                           ) from None


def _save_traceback(label: str, errors: ItemErrors) -> str:
    if errors.traceback_dir is None:
        return "traceback not saved"
    where = Path(errors.traceback_dir) / f"{label.split(' (')[0].replace(' ', '_')}.txt"
    try:
        write_text_atomic(where, traceback.format_exc())
    except OSError:
        return "traceback not saved"
    return f"traceback in {where}"


# ---------------------------------------------------------------------------------------------- pool
_PROCESS_FN: list = []
"""A worker's function (``[fn]`` as given, then ``[fn, built]`` once its first item builds it)."""


def _init_worker(fn) -> None:
    ignore_sigint()
    _PROCESS_FN[:] = [fn]


def _worker_call(index: int, label: str, item, errors: ItemErrors | None) -> tuple[int, Any]:
    if len(_PROCESS_FN) == 1:  # built by the first item, so that a failing factory names it
        _PROCESS_FN.append(_build(_PROCESS_FN[0]))
    return index, _call_item(_PROCESS_FN[1], label, item, errors)


def _in_pool(fn, items: Sequence, labels: Sequence[str], workers: int, errors: ItemErrors | None
             ) -> Iterator[tuple]:
    signals_before = signal_count()
    pool = ProcessPoolExecutor(workers, mp_context=SPAWN, initializer=_init_worker, initargs=(fn,))
    try:
        with sigint_ignored():  # the workers start (spawn, at the first submit) with SIGINT ignored
            futures = [pool.submit(_worker_call, i, labels[i], item, errors) for i, item in enumerate(items)]
        for future in as_completed(futures):
            yield future.result()
    except BrokenProcessPool as exc:
        stop_pool(pool)
        if signal_count() > signals_before:  # a stop signal sent to the whole group killed them too
            raise Interrupted(last_signal()) from None
        hint = errors.resume_hint if errors else ""
        error = errors.error if errors else ItemError
        raise error(f"a worker process died ({exc}; killed, or out of memory?){hint}") from None
    except BaseException:  # an item's error, Ctrl-C, SIGTERM, or the caller closing the generator
        stop_pool(pool)
        raise
    pool.shutdown()


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and terminate the workers (their items are redone on resume).

    On return every worker has exited and been reaped, with its exit code set: the pool's manager
    thread reaps workers too (it may win the race for a worker's exit status, whose code it sets a
    moment later), so it is joined as well.
    """
    table = getattr(pool, "_processes", None) or {}  # shutdown drops the pool's name for it, not the dict
    manager = getattr(pool, "_executor_manager_thread", None)
    processes = list(table.values())
    pool.shutdown(wait=False, cancel_futures=True)
    # and any worker the pool started while it was being shut down
    processes += [p for p in list(table.values()) if p not in processes]
    for proc in processes:
        proc.terminate()
    for proc in processes:
        proc.join(timeout=WORKER_JOIN_TIMEOUT_S)
        if proc.is_alive():  # still starting up (importing) or stuck: SIGKILL, so that none is left
            proc.kill()
            proc.join(timeout=WORKER_JOIN_TIMEOUT_S)
    if manager is not None:  # it sees the workers gone, reaps them and ends
        manager.join(timeout=WORKER_JOIN_TIMEOUT_S)
