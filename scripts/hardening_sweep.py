"""Bad inputs against the command line and the API, tried as a new user would (issue 25), each outcome
classified.

    python scripts/hardening_sweep.py [--quick] [--json REPORT.json] [--keep DIR] [--only GROUP,...]

OK is a named error (exit code 2, an ``error:`` line naming the problem, no ``Traceback`` in stderr;
for the API an :class:`~edgegrasp.errors.EdgeGraspError`) or a correct result (what the case expects is
written and whole). WRONG is a traceback, an exit code other than 0 / 2 (1, 134, a signal, a time or
memory limit), exit 0 with nothing written where something was expected, a message that does not name
the problem, a mixed output folder, or a staging / temporary file left behind.

The inputs are made in a temporary folder: a ``tiny`` network with its seed gates opened (so every stage
runs), a small frame (the shared RealSense frame when ``/work/shared/data/realsense_example`` is there,
else the fuzz test's synthetic one), the bundled demo sample and a ``synth --preset tiny`` dataset. The
case tables of ``tests/test_fuzz_inputs.py`` (corrupt frame and dump folders, every command's output-path
faults) and ``tests/serve/test_serve.py`` (the server's bad requests) are imported, not copied; the cases
of issue 25's text are spelled out below. Every command line runs as its own process
(``python -m edgegrasp.cli.main``, ``--threads 1``, one at a time, under a memory limit); "read-only"
folders are made immutable (``chattr +i``) when the sweep runs as root, whom mode bits do not stop.

Prints a table (group, case, outcome, detail) and writes a JSON report; exit code 1 when any case is
WRONG. ``--quick`` runs a subset (a few cases of each random table, every hand-written case).
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
TESTS = REPO / "tests"
SOURCES = [REPO / "src"]
"""The ``edgegrasp`` sources the command lines run (``--src``: another checkout's, for a baseline)."""
for path in (TESTS, TESTS / "serve"):  # the case tables live beside the tests
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

SHARED_FRAME = Path("/work/shared/data/realsense_example")
"""A real RealSense frame (color.png, depth.png, meta.mat, workspace_mask.png), used when present."""
CLI_TIMEOUT_S = 240
"""Wall-clock limit of one command line (the slowest cases train or synthesise a few seconds' worth)."""
MEMORY_LIMIT_BYTES = 12 * 2**30
"""Address-space limit of each command line (issue 25's flat mesh grew to ~20 GB before it died)."""
STAGING_GLOBS = (".edgegrasp-staging-*", ".*.tmp", "*.partial")
"""Names of what an interrupted or failed write may leave: staging folders and temporaries."""
OK, WRONG = "OK", "WRONG"


@dataclass
class Outcome:
    """The verdict on one case."""

    group: str
    case: str
    verdict: str
    detail: str
    exit_code: int | None = None
    seconds: float = 0.0


@dataclass
class Run:
    """What a command line did."""

    code: int
    out: str
    err: str
    seconds: float
    timed_out: bool = False

    @property
    def text(self) -> str:
        return self.out + self.err


@dataclass
class Context:
    """The inputs every case may use, made once in ``root``."""

    root: Path
    checkpoint: Path
    checkpoint_b: Path
    frame: Path
    frame_files: dict[str, str]
    sample: Path
    synth: Path
    quick: bool
    threads: int = 1
    immutable: list[Path] = field(default_factory=list)
    counter: int = 0

    def folder(self, name: str) -> Path:
        """A fresh, empty folder for one case."""
        self.counter += 1
        path = self.root / "cases" / f"{self.counter:04d}_{_slug(name)}"
        path.mkdir(parents=True)
        return path


def _slug(text: str) -> str:
    keep = "".join(c if c.isalnum() else "_" for c in text)
    return keep[:40].strip("_") or "case"


# ------------------------------------------------------------------------------------------- runners
def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT_BYTES, MEMORY_LIMIT_BYTES))


def cli(ctx: Context, args: list[str], timeout: float = CLI_TIMEOUT_S, env: dict | None = None) -> Run:
    """``edgegrasp ARGS`` as its own process (one thread, under the memory limit)."""
    environ = {
        **os.environ,
        "OMP_NUM_THREADS": str(ctx.threads),
        "PYTHONWARNINGS": "ignore",
        "PYTHONPATH": str(SOURCES[0]) + os.pathsep + os.environ.get("PYTHONPATH", ""),
        **(env or {}),
    }
    start = time.perf_counter()
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "edgegrasp.cli.main", *args],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=environ,
            preexec_fn=_limit_memory,
            cwd=ctx.root,
        )
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode(errors="replace") if isinstance(exc.stdout, bytes) else exc.stdout or ""
        err = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else exc.stderr or ""
        return Run(-1, out, err, time.perf_counter() - start, timed_out=True)
    return Run(proc.returncode, proc.stdout, proc.stderr, time.perf_counter() - start)


def leftovers(folder: Path) -> list[str]:
    """Staging folders and temporaries under ``folder``."""
    found = set()
    for pattern in STAGING_GLOBS:
        found.update(str(p.relative_to(folder)) for p in folder.rglob(pattern))
    return sorted(found)


def judge_cli(
    run: Run,
    names: tuple[str, ...] = (),
    on_success: Callable[[], str | None] | None = None,
    expect_error: bool = False,
    folder: Path | None = None,
) -> tuple[str, str]:
    """(verdict, detail) of a command line.

    Args:
        names: what an error message must contain (e.g. the path or argument at fault).
        on_success: checks an exit-0 result; returns a reason when it is wrong.
        expect_error: exit 0 is wrong here (the input cannot give a correct result).
        folder: checked for staging folders and temporaries left behind.
    """
    last = run.err.strip().splitlines()[-1] if run.err.strip() else ""
    if run.timed_out:
        return WRONG, f"no answer within {run.seconds:.0f} s (the time limit)"
    if "Traceback" in run.err:
        return WRONG, f"traceback (exit {run.code}): {last[:160]}"
    left = leftovers(folder) if folder is not None else []
    if left:
        return WRONG, f"left behind: {', '.join(left[:3])}"
    if run.code == 2:
        line = next((ln for ln in run.err.splitlines() if "error:" in ln), "")
        if not line:
            return WRONG, f"exit 2 without an error line: {last[:160]}"
        missing = [n for n in names if n not in run.err]
        if missing:
            return WRONG, f"the message does not name {missing[0]!r}: {line[:160]}"
        return OK, f"named error: {line[:160]}"
    if run.code == 0:
        if expect_error:
            return WRONG, f"exit 0 where a named error was expected: {last[:160]}"
        reason = on_success() if on_success is not None else None
        if reason:
            return WRONG, f"exit 0 but {reason}"
        return OK, "result"
    return WRONG, f"exit {run.code}: {last[:160]}"


def judge_api(
    call: Callable[[], object],
    check: Callable[[object], str | None] | None = None,
    names: tuple[str, ...] = (),
    expect_error: bool = False,
) -> tuple[str, str]:
    """(verdict, detail) of an API call: an EdgeGraspError naming ``names``, or a result ``check`` accepts."""
    from edgegrasp.errors import EdgeGraspError

    try:
        result = call()
    except EdgeGraspError as exc:
        message = str(exc)
        missing = [n for n in names if n not in message]
        if not message or missing:
            return WRONG, f"{type(exc).__name__} does not name {missing[:1]}: {message[:160]}"
        if ".tmp" in message or ".edgegrasp-staging" in message:
            return WRONG, f"{type(exc).__name__} names a temporary file: {message[:160]}"
        return OK, f"{type(exc).__name__}: {message[:160]}"
    except Exception as exc:  # noqa: BLE001 - what the sweep looks for
        where = traceback.extract_tb(exc.__traceback__)[-1]
        return WRONG, f"{type(exc).__name__}: {str(exc)[:120]} ({Path(where.filename).name}:{where.lineno})"
    if expect_error:
        return WRONG, "a result where a named error was expected"
    reason = check(result) if check is not None else None
    return (WRONG, reason) if reason else (OK, "result")


# ------------------------------------------------------------------------------------------- inputs
@contextlib.contextmanager
def immutable(path: Path) -> Iterator[Path]:
    """``path`` (a folder) read-only for this user: mode 555, and immutable when running as root."""
    path.mkdir(parents=True, exist_ok=True)
    path.chmod(0o555)
    frozen = False
    if os.geteuid() == 0 and shutil.which("chattr"):
        frozen = subprocess.run(["chattr", "+i", str(path)], capture_output=True).returncode == 0
    try:
        yield path
    finally:
        if frozen:
            subprocess.run(["chattr", "-i", str(path)], capture_output=True)
        path.chmod(0o755)


def read_only_works(root: Path) -> bool:
    probe = root / "probe_ro"
    with immutable(probe):
        try:
            (probe / "x").write_text("x")
        except OSError:
            return True
    (probe / "x").unlink()
    return False


def make_context(root: Path, quick: bool) -> Context:
    """The tiny checkpoints, the frame, the demo sample copy and the tiny synthetic dataset."""
    import torch

    import test_fuzz_inputs as fuzz
    from edgegrasp.models.checkpoint import save_checkpoint
    from edgegrasp.predict.demo import demo_sample_root
    from helpers.models import fallback_model

    root.mkdir(parents=True, exist_ok=True)
    checkpoint = save_checkpoint(root / "tiny.pt", fallback_model())
    other = fallback_model()
    with torch.no_grad():  # a second checkpoint with other weights (a different weights hash)
        next(other.parameters()).add_(0.01)
    checkpoint_b = save_checkpoint(root / "tiny_b.pt", other)
    frame = root / "frame"
    frame.mkdir()
    if SHARED_FRAME.is_dir() and (SHARED_FRAME / "color.png").is_file():
        for name in ("color.png", "depth.png", "meta.mat", "workspace_mask.png"):
            if (SHARED_FRAME / name).is_file():
                shutil.copy(SHARED_FRAME / name, frame / name)
        files = {"rgb": "color.png", "depth": "depth.png", "intrinsics": "meta.mat"}
    else:
        fuzz.write_files(frame, fuzz.clean_files())
        files = {"rgb": fuzz.RGB, "depth": fuzz.DEPTH, "intrinsics": fuzz.K_JSON}
    sample = root / "sample"
    shutil.copytree(demo_sample_root(), sample)
    ctx = Context(root, checkpoint, checkpoint_b, frame, files, sample, root / "synth", quick)
    made = cli(ctx, ["synth", str(ctx.synth), "--preset", "tiny", "--workers", "1", "--quiet"])
    if made.code != 0:
        raise SystemExit(f"could not make the tiny synthetic dataset: {made.err[-2000:]}")
    return ctx


def frame_args(ctx: Context, folder: Path | None = None) -> list[str]:
    folder = folder or ctx.frame
    f = ctx.frame_files
    return [
        "--rgb",
        str(folder / f["rgb"]),
        "--depth",
        str(folder / f["depth"]),
        "--intrinsics",
        str(folder / f["intrinsics"]),
    ]


def model_args(ctx: Context, checkpoint: Path | None = None) -> list[str]:
    return ["--checkpoint", str(checkpoint or ctx.checkpoint), "--threads", str(ctx.threads)]


def files_of(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# --------------------------------------------------------------------------------- random case tables
def frame_cases_api(ctx: Context) -> Iterator[tuple[str, Callable[[], tuple[str, str]]]]:
    """The fuzz test's corrupt frame folders through ``GraspPredictor.predict``."""
    import test_fuzz_inputs as fuzz
    from edgegrasp.grasp.grasp_set import GraspSet
    from edgegrasp.predict.config import PredictorConfig
    from edgegrasp.predict.predictor import GraspPredictor
    from helpers.models import fallback_model

    predictor = GraspPredictor(fallback_model(), config=PredictorConfig())
    count = 40 if ctx.quick else fuzz.FRAME_CASES
    for seed in fuzz.case_seeds(count, 0):
        what, files, depth_file, k_file = fuzz.frame_case(np.random.default_rng(seed))

        def run(seed=seed, files=files, depth_file=depth_file, k_file=k_file):
            folder = fuzz.write_files(ctx.folder(f"frame{seed}"), files)

            def check(grasps) -> str | None:
                if not isinstance(grasps, GraspSet):
                    return f"returned {type(grasps).__name__}"
                return None if np.isfinite(grasps.to_array()).all() else "non-finite grasps"

            paths = (folder / fuzz.RGB, folder / depth_file, folder / k_file, folder / fuzz.MASK)
            return judge_api(lambda: predictor.predict(*paths), check)

        yield f"{what} (seed {seed})", run


def frame_cases_cli(ctx: Context) -> Iterator[tuple[str, Callable[[], tuple[str, str]]]]:
    """Corrupt frame folders through ``edgegrasp predict`` (exit 0 with outputs, or exit 2)."""
    import test_fuzz_inputs as fuzz

    count = 3 if ctx.quick else 24
    for seed in fuzz.case_seeds(count, 1):
        what, files, depth_file, k_file = fuzz.frame_case(np.random.default_rng(seed))

        def run(seed=seed, files=files, depth_file=depth_file, k_file=k_file):
            folder = fuzz.write_files(ctx.folder(f"cliframe{seed}"), files)
            out = folder / "out"
            r = cli(
                ctx,
                [
                    "predict",
                    "--rgb",
                    str(folder / fuzz.RGB),
                    "--depth",
                    str(folder / depth_file),
                    "--intrinsics",
                    str(folder / k_file),
                    "--mask",
                    str(folder / fuzz.MASK),
                    *model_args(ctx),
                    "--collision-thresh",
                    "-1",
                    "--out",
                    str(out),
                ],
            )
            return judge_cli(r, on_success=lambda: predict_outputs_missing(out), folder=folder)

        yield f"predict: {what} (seed {seed})", run


def predict_outputs_missing(out: Path) -> str | None:
    expected = ("grasps.npy", "grasps.json", "overlay.png", "scene.glb")
    missing = [n for n in expected if not (out / n).is_file()]
    return f"{out} lacks {', '.join(missing)}" if missing else None


def dump_cases_api(ctx: Context) -> Iterator[tuple[str, Callable[[], tuple[str, str]]]]:
    """The fuzz test's corrupt dump files and dump_info.json through the readers."""
    import test_fuzz_inputs as fuzz
    from edgegrasp.eval.runner import load_dump
    from edgegrasp.grasp.grasp_set import GraspSet
    from edgegrasp.predict.dump import DUMP_INFO, read_dump_info

    count = 20 if ctx.quick else 150
    for seed in fuzz.case_seeds(count, 2):

        def run(seed=seed):
            rng = np.random.default_rng(seed)
            root = ctx.folder(f"dump{seed}")
            path = root / "scene_0000" / "realsense" / "0000.npy"
            path.parent.mkdir(parents=True)
            clean = GraspSet.from_array(fuzz.good_rows(rng)).save_npy(path).read_bytes()
            path.write_bytes(fuzz.dump_array(rng) if rng.random() < 0.5 else fuzz.corrupt_bytes(clean, rng))
            for read in (load_dump, GraspSet.load_npy):
                verdict, detail = judge_api(lambda read=read: read(path))
                if verdict == WRONG:
                    return verdict, f"{read.__qualname__}: {detail}"
            info = root / DUMP_INFO
            info.write_bytes(fuzz.dump_info_content(rng))
            return judge_api(lambda: read_dump_info(info))

        yield f"corrupt dump file + dump_info.json (seed {seed})", run


def dump_cases_cli(ctx: Context) -> Iterator[tuple[str, Callable[[], tuple[str, str]]]]:
    """Corrupt dump files through ``edgegrasp eval`` on the demo sample."""
    import test_fuzz_inputs as fuzz
    from edgegrasp.data.graspnet import GraspNetDataset, dump_path
    from edgegrasp.predict.demo import DEMO_CAMERA

    sample = GraspNetDataset(ctx.sample, camera=DEMO_CAMERA)
    (scene,) = sample.scenes_on_disk()
    ann = sample.ann_ids(scene)[0]
    count = 2 if ctx.quick else 8
    for seed in fuzz.case_seeds(count, 3):

        def run(seed=seed):
            dump = ctx.folder(f"evaldump{seed}")
            path = dump_path(dump, scene, DEMO_CAMERA, ann)
            path.parent.mkdir(parents=True)
            path.write_bytes(fuzz.dump_array(np.random.default_rng(seed)))
            r = cli(
                ctx,
                [
                    "eval",
                    "--dataset",
                    str(ctx.sample),
                    "--dump",
                    str(dump),
                    "--split",
                    "all",
                    "--no-progress",
                ],
            )
            report = dump / f"eval_all_{DEMO_CAMERA}.json"
            return judge_cli(r, folder=dump, on_success=lambda: None if report.is_file() else f"no {report}")

        yield f"eval of a corrupt dump file (seed {seed})", run


def output_path_cases(ctx: Context) -> Iterator[tuple[str, Callable[[], tuple[str, str]]]]:
    """Every writing command (the fuzz test's table) with an output that is a file / a folder, lies
    under a file, or is in a read-only folder: exit 2 naming the path, nothing created or left."""
    import test_fuzz_inputs as fuzz

    base = ctx.folder("outputs")
    (base / "blocker_file").write_text("a file above the output")
    commands = fuzz._output_commands(base, ctx.sample, ctx.checkpoint)
    for name, kind, make in commands:
        for fault in fuzz.FOLDER_FAULTS if kind == "folder" else fuzz.FILE_FAULTS:

            def run(name=name, make=make, fault=fault):
                out = fuzz._blocked(base, fault, name.replace(" ", "_").replace("-", ""))
                with contextlib.ExitStack() as stack:
                    if fault == "read-only":
                        stack.enter_context(immutable(out.parent))
                    if name in fuzz.API_SAVERS:
                        verdict, detail = judge_api(lambda: make(out), names=(str(out),), expect_error=True)
                    else:
                        verdict, detail = judge_cli(cli(ctx, make(out)), names=(str(out),), expect_error=True)
                if verdict == OK and fault in ("under a file", "read-only") and out.exists():
                    return WRONG, f"{out} was created"
                left = leftovers(base)
                if verdict == OK and left:
                    return WRONG, f"left behind: {', '.join(left[:3])}"
                return verdict, detail

            yield f"{name}: output {fault}", run


def serve_cases(ctx: Context) -> Iterator[tuple[str, Callable[[], tuple[str, str]]]]:
    """The server's bad requests (``tests/serve/test_serve.py``'s table, issue 24: NaN depth, wrong
    shapes, unknown units, ...) through FastAPI's in-process client: a 4xx JSON naming the error, never a
    500 or a traceback, and the server answers the next good request."""
    try:
        from fastapi.testclient import TestClient
        from serve_helpers import frame_data, frame_files, small_frame
        from test_serve import BAD_REQUESTS
    except ImportError as exc:  # the serve extra is not installed
        yield f"skipped: {exc}", lambda: (OK, "skipped")
        return
    from edgegrasp.predict.config import PredictorConfig
    from edgegrasp.predict.predictor import GraspPredictor
    from edgegrasp.serve.app import create_app
    from helpers.models import fallback_model

    frame = small_frame()
    state: dict = {}

    def client():
        if "client" not in state:
            predictor = GraspPredictor(fallback_model(), config=PredictorConfig())
            state["cm"] = TestClient(create_app(predictor))
            state["client"] = state["cm"].__enter__()
        return state["client"]

    for name, (make, status, error, message) in BAD_REQUESTS.items():

        def run(make=make, status=status, error=error, message=message):
            c = client()
            new_files, new_data = make(frame)
            files = {**frame_files(frame), **new_files}
            data = {**frame_data(frame), **new_data}
            params = data.pop("__params", None)
            r = c.post(
                "/v1/grasps",
                files={k: v for k, v in files.items() if v is not None},
                data={k: v for k, v in data.items() if v is not None},
                params=params,
            )
            if "Traceback" in r.text or r.status_code >= 500:
                return WRONG, f"HTTP {r.status_code}: {r.text[:160]}"
            if r.status_code == 200:
                return WRONG, "HTTP 200 for a bad request"
            body = r.json()
            if not body.get("error") or not body.get("message"):
                return WRONG, f"HTTP {r.status_code} without a named error: {r.text[:160]}"
            good = c.post("/v1/grasps", files=frame_files(frame), data=frame_data(frame, top_k=3))
            if good.status_code != 200:
                return WRONG, f"the next good request got HTTP {good.status_code}"
            return OK, f"HTTP {r.status_code} {body['error']}: {body['message'][:120]}"

        yield f"serve: {name}", run


# ------------------------------------------------------------------------ the cases of issue 25's text
def flat_square(folder: Path) -> Path:
    """A zero-thickness mesh: one 10 cm square, two triangles."""
    folder.mkdir(parents=True, exist_ok=True)
    obj = folder / "flat_square.obj"
    obj.write_text("v 0 0 0\nv 0.1 0 0\nv 0.1 0.1 0\nv 0 0.1 0\nf 1 2 3\nf 1 3 4\n")
    return folder


def case_synth_flat_mesh(ctx: Context) -> tuple[str, str]:
    folder = ctx.folder("flat_mesh")
    meshes = flat_square(folder / "meshes")
    out = folder / "out"
    r = cli(
        ctx,
        [
            "synth",
            str(out),
            "--preset",
            "tiny",
            "--views",
            "1",
            "--points-per-object",
            "32",
            "--mesh-dir",
            str(meshes),
            "--workers",
            "1",
            "--quiet",
        ],
    )
    return judge_cli(r, folder=folder, expect_error=True)


def case_dump_overwrite_subset(ctx: Context) -> tuple[str, str]:
    folder = ctx.folder("dump_overwrite")
    dump = folder / "dump"
    base = ["dump", "--dataset", str(ctx.synth), "--split", "all", "--no-progress", "--out", str(dump)]
    first = cli(ctx, [*base, *model_args(ctx)])
    if first.code != 0:
        return WRONG, f"the first dump failed (exit {first.code}): {first.err.strip()[-160:]}"
    before = files_of(dump)
    scenes = sorted({k.split("/")[0] for k in before if k.startswith("scene_")})
    subset = scenes[0].split("_")[1].lstrip("0") or "0"
    r = cli(
        ctx,
        [
            "dump",
            "--dataset",
            str(ctx.synth),
            "--scenes",
            subset,
            "--no-progress",
            "--out",
            str(dump),
            "--overwrite",
            *model_args(ctx, ctx.checkpoint_b),
        ],
    )
    after = files_of(dump)
    frames = [k for k in after if k.endswith(".npy")]
    changed = [k for k in frames if after[k] != before.get(k)]
    if r.code == 0 and len(changed) < len(frames):
        info = after.get("dump_info.json", b"").decode(errors="replace")
        names_b = ctx.checkpoint_b.name in info or "tiny_b" in info
        kept = len(frames) - len(changed)
        return WRONG, f"mixed dump: {kept} of {len(frames)} frames still checkpoint A's" + (
            ", dump_info.json names B" if names_b else ""
        )
    if r.code == 2 and after != before:
        return WRONG, "refused, but the dump changed"
    return judge_cli(r, folder=folder)


def case_predict_unreplaceable(ctx: Context) -> tuple[str, str]:
    folder = ctx.folder("predict_unreplaceable")
    out = folder / "out"
    args = ["predict", *frame_args(ctx), *model_args(ctx), "--collision-thresh", "-1", "--out", str(out)]
    first = cli(ctx, args)
    if first.code != 0:
        return WRONG, f"the first prediction failed (exit {first.code}): {first.err.strip()[-160:]}"
    (out / "overlay.png").unlink()
    (out / "overlay.png").mkdir()  # a folder (with a file) where a file goes: cannot be replaced
    (out / "overlay.png" / "keep").write_text("x")
    before = files_of(out)
    r = cli(ctx, [*args[:-2], "--top-k", "3", "--out", str(out)])
    after = files_of(out)
    if after != before:
        return WRONG, f"exit {r.code} and the earlier set changed (a mixed folder)"
    return judge_cli(r, names=("overlay.png",), folder=folder, expect_error=True)


def case_watch_fixed_frame(ctx: Context) -> tuple[str, str]:
    import test_fuzz_inputs as fuzz

    folder = ctx.folder("watch_fixed")
    watch, out = folder / "in", folder / "out"
    clean = fuzz.clean_files()
    good = {fuzz.RGB: clean[fuzz.RGB], fuzz.DEPTH: clean[fuzz.DEPTH], fuzz.K_JSON: clean[fuzz.K_JSON]}
    fuzz.write_files(watch / "f1", {**good, fuzz.DEPTH: b"garbage", "READY": b""})
    out.mkdir()
    (out / "f2").write_text("a file where frame f2's outputs go")
    fuzz.write_files(watch / "f2", {**good, "READY": b""})
    fuzz.write_files(watch / "f3", {**good, "READY": b""})
    args = [
        "predict",
        "--watch",
        str(watch),
        *model_args(ctx),
        "--collision-thresh",
        "-1",
        "--out",
        str(out),
        "--poll",
        "0.05",
    ]
    first = cli(ctx, [*args, "--max-frames", "3"])
    if first.code not in (0, 2) or "Traceback" in first.err:
        return judge_cli(first, folder=folder)
    if not (out / "f3" / "grasps.npy").is_file():
        return WRONG, f"frame f3 after the blocked f2 was never answered (exit {first.code})"
    if not (out / "f1" / "error.txt").is_file():
        return WRONG, "the garbage frame f1 has no error.txt"
    (out / "f2").unlink()
    for name in ("f1", "f2"):
        shutil.rmtree(watch / name)
        fuzz.write_files(watch / name, {**good, "READY": b""})
    again = cli(ctx, [*args, "--max-frames", "2"])
    if again.code != 0 or "Traceback" in again.err:
        return judge_cli(again, folder=folder)
    stale = [n for n in ("f1", "f2") if (out / n / "error.txt").exists()]
    missing = [n for n in ("f1", "f2") if not (out / n / "grasps.npy").is_file()]
    if stale or missing:
        return WRONG, f"after the restart: stale error.txt in {stale}, no grasps in {missing}"
    return judge_cli(again, folder=folder)


def case_synth_range_beyond(ctx: Context) -> tuple[str, str]:
    out = ctx.folder("synth_range") / "out"
    r = cli(ctx, ["synth", str(out), "--preset", "tiny", "--scene-range", "5:9", "--workers", "1", "--quiet"])
    return judge_cli(r, names=("--scene-range",), expect_error=True, folder=out.parent)


def case_synth_too_few_scenes(ctx: Context) -> tuple[str, str]:
    """Issue 25: the hint named ``--scenes 2 or more`` when 2 were given; it must name a count that gives
    every split a scene (a warning at the end of the run, or a named error). Small objects and images keep
    the run short."""
    out = ctx.folder("synth_few") / "out"
    r = cli(
        ctx,
        [
            "synth",
            str(out),
            "--preset",
            "small",
            "--scenes",
            "2",
            "--views",
            "2",
            "--objects",
            "3",
            "--points-per-object",
            "32",
            "--resolution",
            "160x120",
            "--workers",
            "1",
            "--quiet",
        ],
    )
    if r.code == 0 and "no test scenes" not in r.err:
        return WRONG, "exit 0 without saying that there are no test scenes"
    if "--scenes 2 or more" in r.err:
        return WRONG, "names --scenes 2 or more, the count given"
    return judge_cli(r, folder=out.parent)


def case_graspness_empty_split(ctx: Context) -> tuple[str, str]:
    import json as _json

    folder = ctx.folder("graspness_empty")
    root = folder / "ds"
    shutil.copytree(ctx.synth, root)
    splits = _json.loads((root / "splits.json").read_text())
    if isinstance(splits, dict):
        splits = {k: ([] if k == "test_seen" else v) for k, v in splits.items()}
        (root / "splits.json").write_text(_json.dumps(splits))
    r = cli(ctx, ["graspness", "--dataset", str(root), "--split", "test_seen", "--no-progress"])
    return judge_cli(r, names=("test_seen",), expect_error=True, folder=folder)


def case_graspness_read_only(ctx: Context) -> tuple[str, str]:
    folder = ctx.folder("graspness_ro")
    root = folder / "ds"
    shutil.copytree(ctx.synth, root)
    shutil.rmtree(root / "graspness", ignore_errors=True)
    with immutable(root):
        r = cli(ctx, ["graspness", "--dataset", str(root), "--split", "all", "--no-progress"])
    return judge_cli(r, names=(str(root),), expect_error=True, folder=folder)


def case_simgrasp_out(ctx: Context, fault: str) -> tuple[str, str]:
    folder = ctx.folder(f"simgrasp_{fault}")
    args = [
        "simgrasp",
        "--dataset",
        str(ctx.sample),
        *model_args(ctx),
        "--max-scenes",
        "1",
        "--no-images",
        "--no-progress",
    ]
    if fault == "file":
        out = folder / "out"
        out.write_text("a file")
        return judge_cli(
            cli(ctx, [*args, "--out", str(out)]), names=(str(out),), expect_error=True, folder=folder
        )
    locked = folder / "locked"
    with immutable(locked):
        out = locked / "out"
        r = cli(ctx, [*args, "--out", str(out)])
    return judge_cli(r, names=(str(out),), expect_error=True, folder=folder)


def case_api_save(ctx: Context, what: str, fault: str) -> tuple[str, str]:
    import test_fuzz_inputs as fuzz
    from edgegrasp.grasp.export import save_json
    from edgegrasp.grasp.grasp_set import GraspSet

    grasps = GraspSet.from_array(fuzz.good_rows(np.random.default_rng(0)))
    folder = ctx.folder(f"api_{what}_{fault}")
    if fault == "parent is a file":
        (folder / "parent").write_text("a file")
        out = folder / "parent" / "g.out"
    else:
        out = folder / "g.out"
        out.mkdir()
    call = (lambda: grasps.save_npy(out)) if what == "save_npy" else (lambda: save_json(grasps, out))
    verdict, detail = judge_api(call, names=(str(out),), expect_error=True)
    left = leftovers(folder)
    return (WRONG, f"left behind: {left[:3]}") if verdict == OK and left else (verdict, detail)


def case_eval_dump_is_file(ctx: Context) -> tuple[str, str]:
    folder = ctx.folder("eval_dump_file")
    dump = folder / "dump.npy"
    dump.write_text("a file")
    r = cli(ctx, ["eval", "--dataset", str(ctx.sample), "--dump", str(dump), "--no-progress"])
    verdict, detail = judge_cli(r, names=("--dump",), expect_error=True, folder=folder)
    if r.code == 2 and "--out" in r.err:
        return WRONG, f"names --out, which was not given: {detail}"
    return verdict, detail


def case_api_depth_scale_string(ctx: Context) -> tuple[str, str]:
    from edgegrasp.predict.config import PredictorConfig
    from edgegrasp.predict.predictor import GraspPredictor
    from helpers.models import fallback_model

    predictor = GraspPredictor(fallback_model(), config=PredictorConfig())
    f = ctx.frame_files
    return judge_api(
        lambda: predictor.predict(
            ctx.frame / f["rgb"], ctx.frame / f["depth"], ctx.frame / f["intrinsics"], depth_scale="1000"
        ),
        names=("depth_scale",),
        expect_error=True,
    )


def case_depth_scale_100(ctx: Context) -> tuple[str, str]:
    folder = ctx.folder("depth_scale_100")
    out = folder / "out"
    f = ctx.frame_files
    args = [
        "predict",
        "--rgb",
        str(ctx.frame / f["rgb"]),
        "--depth",
        str(ctx.frame / f["depth"]),
        "--depth-scale",
        "100",
        *model_args(ctx),
        "--out",
        str(out),
    ]
    # a meta.mat's factor_depth must match --depth-scale: give its K as JSON
    k = intrinsics_json(ctx, folder) if f["intrinsics"] == "meta.mat" else ctx.frame / f["intrinsics"]
    args[args.index("--depth-scale") : args.index("--depth-scale")] = ["--intrinsics", str(k)]
    r = cli(ctx, args)
    if r.code == 0 and "outside the" not in r.err and "median depth" not in r.err:
        return WRONG, "exit 0 without a warning about the implausible median depth"
    return judge_cli(r, folder=folder, on_success=lambda: predict_outputs_missing(out))


def intrinsics_json(ctx: Context, folder: Path) -> Path:
    """K.json of the context frame's intrinsics."""
    from PIL import Image

    from edgegrasp.predict.inputs import load_intrinsics

    width, height = Image.open(ctx.frame / ctx.frame_files["rgb"]).size
    k = load_intrinsics(ctx.frame / ctx.frame_files["intrinsics"], width, height)
    path = folder / "K.json"
    path.write_text(
        json.dumps({"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width, "height": k.height})
    )
    return path


def train_sigterm_case(ctx: Context, threads: int = 0, resume_threads: int = 0) -> tuple[str, str]:
    """An uninterrupted tiny run against one stopped by SIGTERM after its first logged step and resumed:
    the same weights (bit for bit, same machine) and the same epoch/* rows.

    ``threads`` / ``resume_threads``: ``OMP_NUM_THREADS`` of the runs and of the resume (0: the sweep's,
    with ``loop.num_threads`` pinned to it); another count for the resume is issue 25's drift.
    """
    import torch

    folder = ctx.folder("train_sigterm")
    pin = [] if threads else [f"loop.num_threads={ctx.threads}"]
    env = {"OMP_NUM_THREADS": str(threads or ctx.threads)}
    base = [
        "train",
        "--config",
        "tiny",
        "--dataset",
        str(ctx.synth),
        "--no-progress",
        "data.val_splits=[]",
        "optim.epochs=2",
        "data.max_train_frames=4",
        *pin,
    ]
    straight = cli(ctx, [*base, "--out", str(folder / "straight")], env=env)
    if straight.code != 0:
        return judge_cli(straight)
    stopped = folder / "stopped"
    environ = {
        **os.environ,
        **env,
        "PYTHONPATH": str(SOURCES[0]) + os.pathsep + os.environ.get("PYTHONPATH", ""),
    }
    proc = subprocess.Popen([sys.executable, "-m", "edgegrasp.cli.main", *base, "--out", str(stopped)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=environ,
                            cwd=ctx.root)  # fmt: skip
    scalars, deadline = stopped / "scalars.csv", time.monotonic() + CLI_TIMEOUT_S
    while proc.poll() is None and time.monotonic() < deadline:
        if scalars.is_file() and "train/loss" in scalars.read_text():
            proc.send_signal(signal.SIGTERM)
            break
        time.sleep(0.02)
    _, err = proc.communicate(timeout=CLI_TIMEOUT_S)
    if proc.returncode not in (143, 0) or "Traceback" in err:
        return WRONG, f"SIGTERM: exit {proc.returncode}: {err.strip()[-160:]}"
    resume_env = {"OMP_NUM_THREADS": str(resume_threads)} if resume_threads else env
    resumed = cli(ctx, ["train", "--dataset", str(ctx.synth), "--out", str(stopped), "--resume",
                        "--no-progress"], env=resume_env)  # fmt: skip
    if resumed.code != 0:
        return judge_cli(resumed)
    a = torch.load(folder / "straight/checkpoints/last.pt", map_location="cpu", weights_only=False)
    b = torch.load(stopped / "checkpoints/last.pt", map_location="cpu", weights_only=False)
    differ = [k for k in a["state_dict"] if not torch.equal(a["state_dict"][k], b["state_dict"][k])]
    rows = [lines_of(folder / "straight/scalars.csv", "epoch/"), lines_of(stopped / "scalars.csv", "epoch/")]
    if differ:
        n = len(a["state_dict"])
        return WRONG, f"{len(differ)} of {n} weight tensors differ (SIGTERM exit {proc.returncode})"
    if rows[0] != rows[1]:
        return WRONG, "epoch/* rows differ from the uninterrupted run's"
    return OK, f"identical weights and epoch/* rows (SIGTERM exit {proc.returncode})"


def lines_of(csv_path: Path, prefix: str) -> list[tuple[str, str, str]]:
    import csv

    with csv_path.open() as f:
        return [(r["step"], r["tag"], r["value"]) for r in csv.DictReader(f) if r["tag"].startswith(prefix)]


API_SAVER_NAMES = {"save_npy": "GraspSet.save_npy", "save_json": "edgegrasp.grasp.export.save_json"}
ISSUE_CASES: list[tuple[str, Callable[..., tuple[str, str]], dict]] = [
    ("synth --mesh-dir with one flat square (zero thickness)", case_synth_flat_mesh, {}),
    ("dump --overwrite of a subset with another checkpoint", case_dump_overwrite_subset, {}),
    (
        "predict --out over an earlier prediction with one file that cannot be replaced",
        case_predict_unreplaceable,
        {},
    ),
    (
        "predict --watch: a fixed frame re-dropped, a frame whose output name is a file",
        case_watch_fixed_frame,
        {},
    ),
    (
        "train: SIGTERM mid-epoch, then --resume (weights and epoch/loss as uninterrupted)",
        train_sigterm_case,
        {},
    ),
    (
        "train: SIGTERM at OMP_NUM_THREADS=2, --resume at OMP_NUM_THREADS=1 (issue 25's drift)",
        train_sigterm_case,
        {"threads": 2, "resume_threads": 1},
    ),
    ("synth --preset tiny --scene-range 5:9 (beyond the recipe's scenes)", case_synth_range_beyond, {}),
    ("synth --preset small --scenes 2 --views 2", case_synth_too_few_scenes, {}),
    ("graspness --split test_seen on a dataset whose split has no frames", case_graspness_empty_split, {}),
    ("graspness on a read-only dataset", case_graspness_read_only, {}),
    ("simgrasp --out onto a file", case_simgrasp_out, {"fault": "file"}),
    ("simgrasp --out under a read-only folder", case_simgrasp_out, {"fault": "read-only"}),
    *[
        (f"API {API_SAVER_NAMES[what]}: {fault}", case_api_save, {"what": what, "fault": fault})
        for what in ("save_npy", "save_json")
        for fault in ("parent is a file", "onto a folder")
    ],
    ("eval --dump FILE without --out", case_eval_dump_is_file, {}),
    ("API predict(..., depth_scale='1000')", case_api_depth_scale_string, {}),
    ("predict --depth-scale 100 on a millimetre PNG (a scene 10x too far)", case_depth_scale_100, {}),
]
"""The cases of issue 25's text: (name, case, its arguments besides the context)."""


def issue_cases(ctx: Context) -> Iterator[tuple[str, Callable[[], tuple[str, str]]]]:
    for name, case, kwargs in ISSUE_CASES:
        yield name, functools.partial(case, ctx, **kwargs)


def npy_bytes(array: np.ndarray) -> bytes:
    import io

    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def argument_cases(ctx: Context) -> Iterator[tuple[str, Callable[[], tuple[str, str]]]]:
    """Arguments a new user gets wrong on each command (beyond issue 25's list): a named error (or a
    correct result), never a traceback. ``{frame}`` / ``{ckpt}`` / ``{sample}`` / ``{synth}`` / ``{tmp}``
    are filled in; ``expect_error`` cases cannot give a correct result."""
    import test_fuzz_inputs as fuzz

    broken = ctx.folder("args_inputs")
    (broken / "last.pt").write_bytes(b"half a checkpoint")
    (broken / "run" / "checkpoints").mkdir(parents=True)
    (broken / "run" / "checkpoints" / "last.pt").write_bytes(b"PK\x03\x04 truncated")
    (broken / "gripper.yaml").write_text("finger_width: [1, 2]\n")
    (broken / "cloud.npy").write_bytes(b"\x93NUMPY garbage")
    (broken / "empty_view").mkdir()
    (broken / "grasps.json").write_text("{not json")
    (broken / "bad_view").mkdir()
    (broken / "bad_view" / "grasps.json").write_text("{not json")
    (broken / "camK.npy").write_bytes(npy_bytes(np.eye(2)))
    (broken / "mask.png").write_bytes(b"not a png")
    (broken / "a_file").write_text("a file")
    (broken / "no_meshes").mkdir()
    cached = broken / "synth_cached"  # every frame's graspness map in the dataset (the --cache-dir case)
    shutil.copytree(ctx.synth, cached)
    filled = cli(ctx, ["graspness", "--dataset", str(cached), "--split", "all", "--no-progress"])
    if filled.code != 0:
        raise RuntimeError(f"graspness of {cached} failed: {filled.err[-500:]}")
    no_xml = broken / "sample_no_xml"  # the demo sample without its pose annotations (.xml)
    shutil.copytree(ctx.sample, no_xml)
    for xml in no_xml.rglob("*.xml"):
        xml.unlink()
    one_dump = broken / "one_dump"  # a dump of the demo sample's frame (five plausible grasps)
    one_dump_file = one_dump / "scene_0000" / "realsense" / "0000.npy"
    one_dump_file.parent.mkdir(parents=True)
    one_dump_file.write_bytes(npy_bytes(fuzz.good_rows(np.random.default_rng(0))))
    fill = {
        "frame": " ".join(frame_args(ctx)),
        "ckpt": " ".join(model_args(ctx)),
        "sample": str(ctx.sample),
        "synth": str(ctx.synth),
        "tmp": str(broken),
        "ckpt_file": str(ctx.checkpoint),
        "rgb": str(ctx.frame / ctx.frame_files["rgb"]),
        "depth": str(ctx.frame / ctx.frame_files["depth"]),
    }
    table = [
        ("predict --top-k -1", "predict {frame} {ckpt} --top-k -1 --out {tmp}/o1", True),
        (
            "predict --collision-thresh nan",
            "predict {frame} {ckpt} --collision-thresh nan --out {tmp}/o2",
            True,
        ),
        ("predict --depth-preference 0", "predict {frame} {ckpt} --depth-preference 0 --out {tmp}/o3", True),
        ("predict --box with x0 > x1", "predict {frame} {ckpt} --box 1 0 0 0 1 1 --out {tmp}/o4", True),
        (
            "predict --gripper unknown name",
            "predict {frame} {ckpt} --gripper robotiq_3f --out {tmp}/o5",
            True,
        ),
        (
            "predict --gripper malformed YAML",
            "predict {frame} {ckpt} --gripper {tmp}/gripper.yaml --out {tmp}/o6",
            True,
        ),
        ("predict --cloud garbage .npy", "predict --cloud {tmp}/cloud.npy {ckpt} --out {tmp}/o7", True),
        (
            "predict --cloud and --depth",
            "predict {frame} --cloud {tmp}/cloud.npy {ckpt} --out {tmp}/o8",
            True,
        ),
        ("predict without --depth", "predict --rgb {sample} {ckpt} --out {tmp}/o9", True),
        (
            "predict --checkpoint truncated",
            "predict {frame} --checkpoint {tmp}/last.pt --out {tmp}/o10",
            True,
        ),
        ("predict --checkpoint missing", "predict {frame} --checkpoint {tmp}/nope.pt --out {tmp}/o11", True),
        ("predict --device cuda:7", "predict {frame} {ckpt} --device cuda:7 --out {tmp}/o12", True),
        ("predict --threads 0", "predict {frame} {ckpt} --threads 0 --out {tmp}/o13", False),
        (
            "predict --watch a missing folder",
            "predict --watch {tmp}/nowhere {ckpt} --max-frames 1 --out {tmp}/o14",
            True,
        ),
        (
            "predict --watch --poll -1",
            "predict --watch {tmp} {ckpt} --poll -1 --max-frames 1 --out {tmp}/o15",
            True,
        ),
        (
            "dump --scenes 999 (not on disk)",
            "dump --dataset {synth} --scenes 999 {ckpt} --out {tmp}/d1",
            True,
        ),
        ("dump --scenes garbage", "dump --dataset {synth} --scenes x-y {ckpt} --out {tmp}/d2", True),
        (
            "dump --batch-size 0",
            "dump --dataset {synth} --split all --batch-size 0 {ckpt} --out {tmp}/d3",
            True,
        ),
        ("dump --dataset missing", "dump --dataset {tmp}/nowhere {ckpt} --out {tmp}/d4", True),
        (
            "dump --camera kinect (absent)",
            "dump --dataset {synth} --split all --camera kinect {ckpt} --out {tmp}/d5",
            True,
        ),
        ("eval --dump missing", "eval --dataset {sample} --dump {tmp}/nodump --no-progress", True),
        (
            "eval --edge-px -3",
            "eval --dataset {sample} --dump {tmp}/empty_view --edge-only --edge-px -3 --no-progress",
            True,
        ),
        (
            "eval --workers 0",
            "eval --dataset {sample} --dump {tmp}/empty_view --workers 0 --no-progress",
            True,
        ),
        ("graspness --scenes 5-2", "graspness --dataset {synth} --scenes 5-2 --no-progress", True),
        ("graspness --workers 0", "graspness --dataset {synth} --split all --workers 0 --no-progress", True),
        ("synth --views 0", "synth {tmp}/s1 --views 0 --quiet", True),
        ("synth --resolution 0x0", "synth {tmp}/s2 --resolution 0x0 --quiet", True),
        ("synth --resolution garbage", "synth {tmp}/s3 --resolution wide --quiet", True),
        ("synth --scene-range 3:1", "synth {tmp}/s4 --scene-range 3:1 --quiet", True),
        ("synth --mesh-scale -1", "synth {tmp}/s5 --mesh-dir {tmp} --mesh-scale -1 --quiet", True),
        ("synth --mesh-dir missing", "synth {tmp}/s6 --mesh-dir {tmp}/nowhere --quiet", True),
        ("synth --objects 0", "synth {tmp}/s7 --objects 0 --quiet", True),
        ("train --config unknown", "train --config nonsense --dataset {synth} --out {tmp}/t1", True),
        (
            "train an unknown override key",
            "train --config tiny --dataset {synth} --out {tmp}/t2 optim.nope=1",
            True,
        ),
        (
            "train an override of the wrong type",
            "train --config tiny --dataset {synth} --out {tmp}/t3 optim.epochs=many",
            True,
        ),
        (
            "train an override that is not key=value",
            "train --config tiny --dataset {synth} --out {tmp}/t4 epochs",
            True,
        ),
        ("train --resume without a run", "train --dataset {synth} --out {tmp}/t5 --resume", True),
        ("train --resume a truncated last.pt", "train --dataset {synth} --out {tmp}/run --resume", True),
        ("train --dataset missing", "train --config tiny --dataset {tmp}/nowhere --out {tmp}/t6", True),
        (
            "simgrasp --max-scenes 0",
            "simgrasp --dataset {sample} --split all {ckpt} --max-scenes 0 --out {tmp}/g1",
            True,
        ),
        (
            "simgrasp --predictor oracle on a dataset without models",
            "simgrasp --dataset {tmp} --predictor oracle --out {tmp}/g2",
            True,
        ),
        ("view a folder without outputs", "view {tmp}/empty_view", True),
        ("view a corrupt grasps.json", "view {tmp}/bad_view", True),
        ("serve --port 99999", "serve --port 99999 --checkpoint {ckpt_file}", True),
        ("serve --workers 0", "serve --workers 0 --checkpoint {ckpt_file}", True),
        ("study an unknown config", "study nonsense --dataset {synth} --out {tmp}/st1", True),
        (
            "train loop.init_checkpoint truncated",
            "train --config tiny --dataset {synth} --out {tmp}/t7 loop.init_checkpoint={tmp}/last.pt",
            True,
        ),
        (
            "train --extra-dataset missing",
            "train --config tiny --dataset {synth} --extra-dataset {tmp}/nowhere --out {tmp}/t8",
            True,
        ),
        (
            "train --cache-dir is a file (every map in the dataset)",
            "train --config tiny --dataset {tmp}/synth_cached --cache-dir {tmp}/a_file --out {tmp}/t9",
            True,
        ),
        ("predict --mask garbage", "predict {frame} {ckpt} --mask {tmp}/mask.png --out {tmp}/o16", True),
        (
            "predict --intrinsics camK.npy 2x2",
            "predict --rgb {rgb} --depth {depth} --intrinsics {tmp}/camK.npy {ckpt} --out {tmp}/o17",
            True,
        ),
        ("predict --html --out onto a file", "predict {frame} {ckpt} --html --out {tmp}/a_file", True),
        (
            "dump --gripper unknown",
            "dump --dataset {synth} --split all --gripper nope {ckpt} --out {tmp}/d6",
            True,
        ),
        (
            "eval --poses xml without xml files",
            "eval --dataset {tmp}/sample_no_xml --dump {tmp}/one_dump --split all --poses xml --no-progress",
            True,
        ),
        (
            "eval of a dump folder that holds no dump file",
            "eval --dataset {sample} --dump {tmp}/empty_view --split all --no-progress",
            True,
        ),
        (
            "graspness --camera kinect (absent)",
            "graspness --dataset {synth} --split all --camera kinect --no-progress",
            True,
        ),
        (
            "simgrasp --order an unknown object",
            "simgrasp --dataset {sample} --split all {ckpt} --order no_such_object --out {tmp}/g3",
            True,
        ),
        ("synth --household-dir missing", "synth {tmp}/s8 --household-dir {tmp}/nowhere --quiet", True),
        ("synth --mesh-dir without meshes", "synth {tmp}/s9 --mesh-dir {tmp}/no_meshes --quiet", True),
        ("synth into another recipe's dataset", "synth {synth} --preset small --quiet", True),
        ("view --out onto a folder", "view {tmp}/bad_view --out {tmp}/empty_view", True),
        ("study small --dataset missing", "study small --dataset {tmp}/nowhere --out {tmp}/st2", True),
        ("demo --device cuda", "demo {ckpt} --device cuda --out {tmp}/demo1", True),
        ("demo --sample missing", "demo {ckpt} --sample {tmp}/nowhere --out {tmp}/demo2", True),
        ("pretrain corpus --scenes 0", "pretrain corpus {tmp}/pc1 --scenes 0", True),
        ("pretrain train without a corpus", "pretrain train --corpus {tmp}/nowhere --out {tmp}/p1", True),
    ]
    for name, template, expect_error in table:

        def run(template=template, expect_error=expect_error):
            argv = template.format(**fill).split()
            return judge_cli(cli(ctx, argv, timeout=120), expect_error=expect_error, folder=broken)

        yield name, run


GROUPS: dict[str, Callable[[Context], Iterator[tuple[str, Callable[[], tuple[str, str]]]]]] = {
    "issue25": issue_cases,
    "outputs": output_path_cases,
    "args": argument_cases,
    "frames-cli": frame_cases_cli,
    "dumps-cli": dump_cases_cli,
    "frames-api": frame_cases_api,
    "dumps-api": dump_cases_api,
    "serve": serve_cases,
}
"""Case groups in the order they run (command lines first: the API groups import torch in-process)."""


# --------------------------------------------------------------------------------------------- main
def run_cases(ctx: Context, groups: list[str]) -> list[Outcome]:
    outcomes: list[Outcome] = []
    for group in groups:
        for name, run in GROUPS[group](ctx):
            start = time.perf_counter()
            try:
                verdict, detail = run()
            except Exception as exc:  # noqa: BLE001 - a broken case is reported, the sweep goes on
                verdict, detail = WRONG, f"the case itself failed: {type(exc).__name__}: {exc}"
            outcome = Outcome(group, name, verdict, detail, seconds=round(time.perf_counter() - start, 2))
            outcomes.append(outcome)
            mark = "  " if verdict == OK else "!!"
            print(f"{mark} {group:<10} {verdict:<5} {name[:70]:<70} {detail[:110]}", flush=True)
    return outcomes


def summary(outcomes: list[Outcome]) -> dict:
    groups: dict[str, dict[str, int]] = {}
    for o in outcomes:
        counts = groups.setdefault(o.group, {OK: 0, WRONG: 0})
        counts[o.verdict] += 1
    return {
        "cases": len(outcomes),
        OK: sum(o.verdict == OK for o in outcomes),
        WRONG: sum(o.verdict == WRONG for o in outcomes),
        "groups": groups,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a subset: a few cases of each random table")
    parser.add_argument("--json", type=Path, default=Path("hardening_sweep.json"), help="report path")
    parser.add_argument("--keep", type=Path, help="make the inputs and run the cases here (kept)")
    parser.add_argument("--only", help=f"comma-separated groups ({', '.join(GROUPS)})")
    parser.add_argument("--threads", type=int, default=1, help="torch threads of each command (default 1)")
    parser.add_argument(
        "--src",
        type=Path,
        help="edgegrasp sources the command lines run (default: this "
        "checkout's src/; put the same first on PYTHONPATH for the API cases)",
    )
    args = parser.parse_args(argv)
    groups = args.only.split(",") if args.only else list(GROUPS)
    unknown = [g for g in groups if g not in GROUPS]
    if unknown:
        parser.error(f"unknown group(s) {unknown}; choose from {list(GROUPS)}")
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    if args.src:
        SOURCES[0] = args.src.resolve()
    import torch

    torch.set_num_threads(args.threads)
    with contextlib.ExitStack() as stack:
        root = args.keep or Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="edgegrasp-sweep-")))
        start = time.perf_counter()
        ctx = make_context(root / "inputs" if args.keep else root, args.quick)
        ctx.threads = args.threads
        if not read_only_works(ctx.root):
            print("note: read-only folders cannot be made here (root without chattr): those cases are weak")
        outcomes = run_cases(ctx, groups)
        report = {
            "summary": summary(outcomes),
            "quick": args.quick,
            "seconds": round(time.perf_counter() - start),
            "python": sys.version.split()[0],
            "outcomes": [asdict(o) for o in outcomes],
        }
        args.json.write_text(json.dumps(report, indent=1) + "\n")
        for path in ctx.root.rglob("*"):  # nothing immutable stays behind the temporary folder
            if path.is_dir() and not os.access(path, os.W_OK):
                path.chmod(0o755)
    s = report["summary"]
    print(f"\n{s['cases']} cases: {s[OK]} OK, {s[WRONG]} WRONG   (report: {args.json})")
    for group, counts in s["groups"].items():
        print(f"  {group:<10} {counts[OK]:>4} OK  {counts[WRONG]:>3} WRONG")
    return 1 if s[WRONG] else 0


if __name__ == "__main__":
    sys.exit(main())
