"""Latency of ``edgegrasp serve`` against in-process ``GraspPredictor.predict``, on loopback only.

    PYTHONPATH=src python benchmarks/bench_serve.py [--checkpoint CKPT] [--frames 50] [--clients 1 2 4] \
        [--threads 2] [--memory-requests 0] [--max-seconds 900] [--json out.json]

* Server: ``python -m edgegrasp.cli.main serve`` in its own process on 127.0.0.1 and a free port, the
  same checkpoint and ``--threads``, the default queue (4) raised to the largest client count.
* Frame: the real RealSense frame (``EDGEGRASP_REALSENSE_EXAMPLE`` or ``<repo>/../shared/data/
  realsense_example``): each request uploads its four files' bytes (color.png, depth.png, meta.mat,
  workspace_mask.png) with :class:`edgegrasp.client.GraspClient`; in-process calls read the same files.
* 1 client: ``--frames`` served requests interleaved one by one with ``--frames`` in-process calls in this
  process's main thread and ``--frames`` in a worker thread (as the server calls it; torch ``--threads``
  here too), the order rotating, so that all see the same load on a shared machine; the served latency
  is the client's round trip (upload, queue, decode, model, JSON back). 2 / 4 clients: ``--frames``
  requests spread over that many threads, latency per request and throughput (requests / wall second).
* Memory: the idle server's resident set (``/proc/PID/status`` VmRSS, 0.5 s after the last answer)
  after the warm-up and the latency phases, and every 50 of ``--memory-requests`` further requests from
  2 clients when asked (the issue's floor: 500, growth ≤ 50 MB).
* Bounded: the latency phases together stop at ``--max-seconds``, and the memory phase at as many again;
  a failed request is counted, not retried (``busy_retries=0``: a 503 counts as failed).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FILES = ("color.png", "depth.png", "meta.mat", "workspace_mask.png")
START_TIMEOUT_S = 300.0
WARMUP = 2


def realsense_dir() -> Path:
    env = os.environ.get("EDGEGRASP_REALSENSE_EXAMPLE")
    return Path(env) if env else REPO.parent / "shared" / "data" / "realsense_example"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def percentiles(values: list[float]) -> dict:
    if not values:
        return {}
    q = statistics.quantiles(values, n=100, method="inclusive") if len(values) > 1 else values * 99
    return {"n": len(values), "p50_s": statistics.median(values), "p95_s": q[94], "p99_s": q[98],
            "mean_s": statistics.fmean(values)}


def start_server(args, port: int) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "edgegrasp.cli.main", "serve", "--host", "127.0.0.1", "--port", str(port),
           "--threads", str(args.threads), "--queue", str(max(4, max(args.clients)))]
    if args.checkpoint:
        cmd += ["--checkpoint", str(args.checkpoint)]
    env = {**os.environ, "PYTHONPATH": str(REPO / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def wait_until_up(client, proc: subprocess.Popen) -> None:
    from edgegrasp.client import ServerUnreachableError

    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the server exited with code {proc.returncode}")
        try:
            client.health()
            return
        except ServerUnreachableError:
            time.sleep(0.2)
    raise RuntimeError("the server did not come up")


def served_once(client, files, failures: list) -> float | None:
    t = time.perf_counter()
    try:
        client.predict(*files[:3], mask=files[3])
    except Exception as exc:  # counted, reported
        failures.append(f"{type(exc).__name__}: {exc}")
        return None
    return time.perf_counter() - t


def concurrent_phase(url: str, files, frames: int, clients: int, deadline: float) -> dict:
    from edgegrasp.client import GraspClient

    latencies: list[float] = []
    failures: list[str] = []
    remaining = [frames]
    lock = threading.Lock()

    def worker():
        client = GraspClient(url, busy_retries=0)
        while time.monotonic() < deadline:
            with lock:
                if remaining[0] == 0:
                    return
                remaining[0] -= 1
            dt = served_once(client, files, failures)
            if dt is not None:
                with lock:
                    latencies.append(dt)

    t0 = time.perf_counter()
    threads = [threading.Thread(target=worker) for _ in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    return {"clients": clients, **percentiles(latencies), "failed": len(failures),
            "failures": failures[:5], "throughput_per_s": len(latencies) / wall, "wall_s": wall}


def interleaved_phase(client, predictor, files, frames: int, deadline: float) -> dict:
    """One client: a served request, an in-process call in this (the main) thread and one in a worker
    thread (as the server runs it), ``frames`` times, the order rotating so that none always goes first."""
    from concurrent.futures import ThreadPoolExecutor

    times: dict[str, list[float]] = {"served": [], "in_process": [], "in_process_worker_thread": []}
    failures: list[str] = []

    def local() -> float:
        t = time.perf_counter()
        predictor.predict(*files[:3], mask=files[3])
        return time.perf_counter() - t

    with ThreadPoolExecutor(1) as worker:
        calls = {"served": lambda: served_once(client, files, failures), "in_process": local,
                 "in_process_worker_thread": lambda: worker.submit(local).result()}
        names = list(calls)
        for i in range(frames):
            if time.monotonic() > deadline:
                break
            for name in names[i % 3:] + names[: i % 3]:
                dt = calls[name]()
                if dt is not None:
                    times[name].append(dt)
    return {"clients": 1, **percentiles(times["served"]), "failed": len(failures), "failures": failures[:5],
            "in_process": percentiles(times["in_process"]),
            "in_process_worker_thread": percentiles(times["in_process_worker_thread"])}


IDLE_BEFORE_RSS_S = 0.5
"""Pause before each RSS sample: the server idle, its post-answer memory trim done (an RSS taken while a
frame is in flight measures that frame's working memory, 100–200 MB, not what the server keeps)."""


def idle_rss_mb(pid: int) -> float:
    time.sleep(IDLE_BEFORE_RSS_S)
    return rss_mb(pid)


def memory_phase(url: str, files, requests: int, pid: int, max_seconds: float, chunk: int = 50) -> dict:
    """The idle server's RSS over ``requests`` more requests from 2 clients, sampled every ``chunk``."""
    before = idle_rss_mb(pid)
    deadline = time.monotonic() + max_seconds
    done, failed, curve = 0, 0, []
    while done < requests and time.monotonic() < deadline:
        phase = concurrent_phase(url, files, min(chunk, requests - done), 2, deadline)
        done += phase.get("n", 0) + phase["failed"]
        failed += phase["failed"]
        curve.append((done, round(idle_rss_mb(pid), 1)))
    after = curve[-1][1] if curve else before
    return {"requests": done, "failed": failed, "rss_mb_before": before, "rss_mb_after": after,
            "growth_mb": after - before, "rss_mb_curve": curve}


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, default=None)
    parser.add_argument("--frames", type=int, default=50)
    parser.add_argument("--clients", type=int, nargs="+", default=[1, 2, 4])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--memory-requests", type=int, default=0)
    parser.add_argument("--max-seconds", type=float, default=900.0)
    parser.add_argument("--json", type=Path, default=None)
    return parser.parse_args(argv)


def measure(args: argparse.Namespace, files: list[Path], result: dict) -> None:
    """Start the server, time every phase into ``result``, stop the server."""
    import numpy as np

    from edgegrasp.client import GraspClient
    from edgegrasp.predict.predictor import GraspPredictor

    port = free_port()
    proc = start_server(args, port)
    url = f"http://127.0.0.1:{port}"
    client = GraspClient(url, busy_retries=0)
    try:
        wait_until_up(client, proc)
        predictor = GraspPredictor.from_checkpoint(args.checkpoint)
        result["model"] = client.model()["name"]
        same = None
        for _ in range(WARMUP):
            served = client.predict(*files[:3], mask=files[3])
            local = predictor.predict(*files[:3], mask=files[3])
            a, b = served.to_array(), local.to_array()
            same = bool(a.shape == b.shape and np.allclose(a, b, rtol=0, atol=1e-5))
        result["same_grasps"] = same
        result["rss_mb_after_warmup"] = idle_rss_mb(proc.pid)
        deadline = time.monotonic() + args.max_seconds
        phases = []
        if 1 in args.clients:  # interleaved with in-process calls
            phases.append(interleaved_phase(client, predictor, files, args.frames, deadline))
            result["served_minus_in_process_p50_s"] = phases[-1]["p50_s"] - phases[-1]["in_process"]["p50_s"]
        for n in (c for c in args.clients if c != 1):
            phases.append(concurrent_phase(url, files, args.frames, n, deadline))
        result["phases"] = phases
        result["rss_mb_after_phases"] = idle_rss_mb(proc.pid)
        if args.memory_requests:
            result["memory"] = memory_phase(url, files, args.memory_requests, proc.pid, args.max_seconds)
    finally:
        proc.terminate()
        proc.wait(30)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    root = realsense_dir()
    files = [root / n for n in FILES]
    if not all(f.is_file() for f in files):
        print(f"the real frame is not at {root} (set EDGEGRASP_REALSENSE_EXAMPLE)", file=sys.stderr)
        return 2

    import torch

    from edgegrasp.utils.atomic import write_text_atomic

    torch.set_num_threads(args.threads)
    result: dict = {"frame": str(root), "threads": args.threads, "frames": args.frames,
                    "load_average_start": os.getloadavg()}
    measure(args, files, result)
    result["load_average_end"] = os.getloadavg()
    print(json.dumps(result, indent=2))
    if args.json:
        write_text_atomic(args.json, json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
