"""``edgegrasp.runtime.run_items``: inline and pool give the same results; the first error cancels the
rest and names the item; Ctrl-C / SIGTERM stop the workers (none left behind); resume skips done items."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from functools import partial
from pathlib import Path

import pytest

from edgegrasp.errors import EdgeGraspError
from edgegrasp.runtime import Executor, Interrupted, ItemError, ItemErrors, PerProcess, Progress, run_items
from helpers.runtime_jobs import Offset, fail_at, mark_and_fail_at, pid_and_square, square

HELPERS = Path(__file__).resolve().parents[1] / "helpers"


def _alive(pid: int) -> bool:
    """Whether ``pid`` is a live process (a zombie counts as alive: nobody reaped it)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_inline_and_pool_give_the_same_results_in_item_order():
    items = list(range(7))
    seen = []
    inline = run_items(square, items, workers=1)
    pooled = run_items(square, items, workers=2, on_result=lambda item, r: seen.append(item))
    assert inline == pooled == [x * x for x in items]
    assert sorted(seen) == items  # every result was reported as it came


def test_a_per_process_function_is_built_once_per_process():
    inline = run_items(PerProcess(partial(Offset, 10)), range(4), workers=1)
    assert [r for _, r in inline] == [10, 11, 12, 13] and {p for p, _ in inline} == {os.getpid()}
    pooled = run_items(PerProcess(partial(Offset, 10)), range(6), workers=2)
    assert [r for _, r in pooled] == [10, 11, 12, 13, 14, 15]
    assert os.getpid() not in {p for p, _ in pooled}


def test_the_first_error_names_the_item_and_cancels_the_rest(tmp_path):
    errors = ItemErrors(traceback_dir=tmp_path / "errors")
    for workers in (1, 2):
        started = tmp_path / f"started_{workers}"
        started.mkdir()
        with pytest.raises(ItemError, match=r"scene 0001: ZeroDivisionError: boom at 1 \(traceback in "):
            run_items(partial(mark_and_fail_at, str(started), 1), range(40), workers=workers,
                      label=lambda x: f"scene {x:04d}", errors=errors)
        ran = len(list(started.iterdir()))
        assert ran == 2 if workers == 1 else 2 <= ran < 20  # the rest were cancelled (each item takes 0.2 s)
        assert "Traceback" in (tmp_path / "errors" / "scene_0001.txt").read_text()


def test_without_item_errors_the_error_passes_unchanged_with_a_note():
    for workers in (1, 2):
        with pytest.raises(ZeroDivisionError) as failed:
            run_items(partial(fail_at, 2), range(6), workers=workers, label=lambda x: f"frame {x}")
        assert str(failed.value) == "boom at 2"
        if sys.version_info >= (3, 11):  # exception notes
            assert failed.value.__notes__ == ["(while running frame 2)"]


def test_named_errors_pass_unchanged():
    class Named(EdgeGraspError):
        pass

    def named(x):
        raise Named("a named error")

    with pytest.raises(Named, match="^a named error$"):
        run_items(named, [1], errors=ItemErrors())


def test_resume_skips_the_items_that_are_done():
    ran = []
    results = run_items(lambda x: ran.append(x) or x, range(6), done=lambda x: x % 2 == 0)
    assert ran == results == [1, 3, 5]


def test_the_bar_counts_steps_per_result(capsys):
    run_items(square, [1, 2, 3], progress=Progress("squares", "sq", total=14, steps=lambda r: r))
    err = capsys.readouterr().err
    assert "squares" in err and "14/14" in err


def test_ctrl_c_in_the_parent_stops_the_workers_and_leaves_no_zombie():
    pids = []

    def interrupt(item, result):
        pids.append(result[0])
        raise KeyboardInterrupt

    with pytest.raises(Interrupted) as stopped:
        run_items(pid_and_square, range(20), workers=2, on_result=interrupt)
    assert stopped.value.signal_number == signal.SIGINT and stopped.value.exit_code == 130
    assert not multiprocessing.active_children()  # terminated and reaped, their exit codes set
    assert not [p for p in pids if _alive(p)]


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_a_run_stops_it_with_its_exit_code_and_no_worker_left(tmp_path, signum):
    env = {**os.environ, "OMP_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join([str(HELPERS.parent), *sys.path])}
    proc = subprocess.Popen(
        [sys.executable, str(HELPERS / "runtime_stop.py"), str(tmp_path), "2"], env=env,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # a background job ignores it
    )
    deadline = time.time() + 60
    while time.time() < deadline and len(list(tmp_path.glob("*.pid"))) < 2 and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    workers = [int(p.read_text()) for p in tmp_path.glob("*.pid")]
    if signum == signal.SIGINT:
        os.killpg(proc.pid, signum)  # a terminal's Ctrl-C reaches the whole group; the workers ignore it
    else:
        proc.send_signal(signum)  # a scheduler's stop: the main process only
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum, stderr
    assert "Traceback" not in stderr
    stopped = json.loads((tmp_path / "stopped.json").read_text())
    assert stopped == {"signal": signum, "alive": []}
    assert not [p for p in workers if _alive(p)]


def test_no_items_build_nothing():
    def factory():
        raise AssertionError("built for no item")

    for workers in (1, 2):
        assert run_items(PerProcess(factory), [], workers=workers) == []
        assert run_items(square, range(3), workers=workers, done=lambda x: True) == []


def test_stop_on_signals_leaves_an_enclosing_stop_in_charge():
    from edgegrasp.runtime import StopSignals, stop_on_signals

    before = signal.getsignal(signal.SIGTERM)
    with stop_on_signals("outer"):
        outer = signal.getsignal(signal.SIGTERM)
        with stop_on_signals("inner"):
            assert signal.getsignal(signal.SIGTERM) is outer
        with pytest.raises(Interrupted, match="^outer stopped by SIGTERM$") as stopped:
            run_items(lambda x: os.kill(os.getpid(), signal.SIGTERM) or time.sleep(1), [1])
        assert stopped.value.exit_code == 143
    assert signal.getsignal(signal.SIGTERM) is before
    with StopSignals() as stop:
        with stop_on_signals():
            assert getattr(signal.getsignal(signal.SIGTERM), "__self__", None) is stop


def test_an_unknown_executor_is_a_named_error():
    from edgegrasp.errors import InputError

    with pytest.raises(InputError, match="executor must be one of local, ray, got 'dask'"):
        run_items(square, [1], executor="dask")
    with pytest.raises(InputError, match="ray_address 'auto' is for executor 'ray', not 'local'"):
        run_items(square, [1], executor=Executor("local", ray_address="auto"))
    assert run_items(square, [1, 2], executor=Executor()) == [1, 4]


@pytest.mark.parametrize("command", ["synth", "graspness", "eval", "pretrain corpus"])
def test_workers_below_one_is_refused_by_the_parser(command, tmp_path, capsys):
    from edgegrasp.cli.main import main

    with pytest.raises(SystemExit) as refused:
        main([*command.split(), str(tmp_path), "--workers", "0"])
    assert refused.value.code == 2 and "argument --workers: must be >= 1, got 0" in capsys.readouterr().err


def test_without_ray_the_ray_executor_says_how_to_install_it(monkeypatch):
    from edgegrasp.errors import InputError

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails
    with pytest.raises(InputError, match=r"pip install 'edgegrasp\[ray\]'"):
        run_items(square, [1], executor="ray")


def test_a_sigterm_that_a_library_turns_into_a_plain_keyboard_interrupt_stays_a_sigterm():
    """Ray's wait checks signals itself and raises a bare KeyboardInterrupt for our handler's."""

    def swallowing(x):
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)
        except Interrupted:
            raise KeyboardInterrupt from None

    with pytest.raises(Interrupted) as stopped:
        run_items(swallowing, [1])
    assert stopped.value.signal_number == signal.SIGTERM and stopped.value.exit_code == 143
    with pytest.raises(Interrupted) as stopped:  # a later plain Ctrl-C is a Ctrl-C again
        run_items(lambda x: (_ for _ in ()).throw(KeyboardInterrupt()), [1])
    assert stopped.value.signal_number == signal.SIGINT
