"""``edgegrasp serve`` as a process: SIGTERM lets the requests in flight (running and queued) finish with
their grasps, refuses new connections, and ends the process."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from edgegrasp.client import GraspClient, ServerUnreachableError
from edgegrasp.geometry.camera import CameraIntrinsics

REPO = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 300.0
"""Longest wait for the process to import torch and load the model (a busy 2-core machine)."""
BIG_W, BIG_H = 1280, 720
"""A frame large enough that the tiny model takes a while on it (~1 s here)."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _big_frame():
    rng = np.random.default_rng(0)
    depth = np.full((BIG_H, BIG_W), 700, np.uint16)
    depth[200:400, 300:600] = 620
    depth[380:560, 700:900] = 600
    rgb = rng.integers(0, 255, (BIG_H, BIG_W, 3), dtype=np.uint8)
    return rgb, depth, CameraIntrinsics(631.5, 631.2, 639.5, 359.5, BIG_W, BIG_H)


def _start(checkpoint: Path, *options: str) -> tuple[subprocess.Popen, GraspClient]:
    """``edgegrasp serve`` on a free loopback port, once it answers ``/v1/health``."""
    port = _free_port()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO / "src"), os.environ.get("PYTHONPATH", "")])}
    command = [sys.executable, "-m", "edgegrasp.cli.main", "serve", "--port", str(port), "--checkpoint",
               str(checkpoint), "--collision-thresh", "-1", "--threads", "1", *options]
    log = tempfile.TemporaryFile()  # not a pipe: uvicorn's access log must never block on a full one
    proc = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT)
    client = GraspClient(f"http://127.0.0.1:{port}", timeout_s=120, busy_retries=0)
    deadline = time.monotonic() + START_TIMEOUT_S
    while True:
        if proc.poll() is not None:
            log.seek(0)
            raise AssertionError(log.read().decode(errors="replace"))
        try:
            client.health()
            return proc, client
        except ServerUnreachableError:
            if time.monotonic() > deadline:
                proc.kill()
                raise AssertionError("the server did not start") from None
            time.sleep(0.2)


def _stop(proc: subprocess.Popen) -> None:
    """SIGTERM first (uvicorn's supervisor then stops its workers), SIGKILL if it hangs."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(30)


@pytest.mark.skipif(sys.platform == "win32", reason="SIGTERM")
def test_sigterm_finishes_requests_in_flight_then_exits(tiny_checkpoint):
    proc, client = _start(tiny_checkpoint)
    try:
        frame = _big_frame()
        results: list = []

        def call():
            try:
                results.append(client.predict(*frame, top_k=5))
            except Exception as exc:  # reported by the assertion below
                results.append(exc)

        threads = [threading.Thread(target=call) for _ in range(2)]
        for t in threads:
            t.start()
        while client.health()["pending"] < 2:  # one running, one queued
            assert all(t.is_alive() for t in threads), results
            time.sleep(0.01)
        proc.send_signal(signal.SIGTERM)
        time.sleep(0.3)
        if any(t.is_alive() for t in threads):  # still draining: a new connection is refused already
            with pytest.raises(ServerUnreachableError):
                GraspClient(client.url, timeout_s=5).health()
        for t in threads:
            t.join(120)
        assert len(results) == 2, results
        assert all(not isinstance(r, Exception) and len(r) == 5 for r in results), results
        # uvicorn re-raises the signal after its graceful shutdown: the process ends "killed by SIGTERM",
        # which systemd and docker count as a clean stop
        assert proc.wait(60) in (0, -signal.SIGTERM)
        with pytest.raises(ServerUnreachableError):
            client.health()
    finally:
        _stop(proc)


def test_workers_each_load_a_model_and_answer(tiny_checkpoint):
    proc, client = _start(tiny_checkpoint, "--workers", "2", "--gripper", "robotiq_2f_85")
    try:
        pids = set()
        # the kernel hands connections to either worker that is accepting; the second may still be
        # loading torch and its model when the first answers (a busy 2-core machine): ask until both have
        deadline = time.monotonic() + START_TIMEOUT_S
        while len(pids) < 2 and time.monotonic() < deadline:
            info = client.model()  # urllib: a new connection each time
            assert info["gripper"] == "robotiq_2f_85"  # the parent's --gripper, in every worker
            assert info["settings"]["gripper"]["max_width"] == 0.085
            pids.add(info["worker_pid"])
            time.sleep(0.05)
        assert len(pids) == 2 and proc.pid not in pids
        rgb, depth, k = _big_frame()
        small = (rgb[::4, ::4].copy(), depth[::4, ::4].copy(), k.scaled(320, 180))
        assert len(client.predict(*small, top_k=3)) == 3
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(60) in (0, -signal.SIGTERM)
    finally:
        _stop(proc)
