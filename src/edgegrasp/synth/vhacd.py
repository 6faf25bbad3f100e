"""pybullet's V-HACD (the convex pieces physics collides with) run in a child process under a memory
and a time limit.

V-HACD is C++: on a flat or very thin solid (a zero-thickness square that the repair made a 0.4 mm
slab) it asks for ever more memory, ~20 GB after 200 s, and aborts the whole process with
``std::bad_alloc``. In a child process with ``RLIMIT_AS`` set it fails alone and fast (0.1 s for that
slab) and the caller gets ``PhysicsShapeError``, a named error: ``synth`` skips the mesh in its table.

Decompositions are kept by the SHA-256 of the input file's bytes (``decomposition_for``), so the one
made while the library is vetted is reused when the object is made, and a mesh that failed within the
limits is not tried again under the same limits (its failure is kept beside them).

Measured (``docs/synth.md``): the worst legit mesh of the shipped libraries and YCB needs 1.3 s and a
210 MB address space (YcbScissors); a 10 cm × 4 mm plate 37 s and 1.6 GB.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from edgegrasp.errors import InputError

VHACD_RESOLUTION = 100_000
"""Voxel resolution of pybullet's V-HACD for meshes that are not convex decompositions already."""
VHACD_TMP_SUFFIX = ".tmp.obj"
"""Suffix of V-HACD's output while it runs (renamed into place when done)."""
VHACD_MEMORY_LIMIT_BYTES = 4 * 1024**3
"""Address space of the V-HACD child process (``RLIMIT_AS``): 19x the 210 MB of the worst legit mesh,
2.5x the 1.6 GB of a 4 mm plate."""
VHACD_TIME_LIMIT_S = 120.0
"""Wall time of one V-HACD run: 90x the 1.3 s of the worst legit mesh, 3x the 37 s of a 4 mm plate."""
FAILED_SUFFIX = ".failed.txt"
"""A decomposition that failed leaves ``<sha>.<limits>.failed.txt`` (its reason) instead of ``<sha>.obj``."""

_CHILD = """
import os, sys
inp, out, log, resolution, limit = sys.argv[1:6]
try:  # Linux: die with the caller (a synth worker stopped by Ctrl-C) instead of running on alone
    import ctypes, signal
    ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
except (OSError, AttributeError, TypeError):
    pass
if int(limit) > 0:
    try:
        import resource
        resource.setrlimit(resource.RLIMIT_AS, (int(limit), int(limit)))
    except (ImportError, ValueError, OSError):
        pass
import pybullet
client = pybullet.connect(pybullet.DIRECT)
pybullet.vhacd(inp, out, log, resolution=int(resolution), physicsClientId=client)
"""


class PhysicsShapeError(InputError):
    """V-HACD cannot decompose a mesh within the limits (or at all); the message says which and why.

    Attributes:
        of_the_mesh: the failure is the mesh's (a limit hit, no pieces), not the environment's (the
            child could not start, pybullet missing): only such a failure is kept and not retried.
    """

    def __init__(self, message: str, of_the_mesh: bool = True) -> None:
        super().__init__(message)
        self.of_the_mesh = of_the_mesh


def run_vhacd(
    mesh_file: str | Path,
    out: str | Path,
    resolution: int = VHACD_RESOLUTION,
    memory_limit: int = VHACD_MEMORY_LIMIT_BYTES,
    time_limit: float = VHACD_TIME_LIMIT_S,
) -> Path:
    """Decompose ``mesh_file`` into ``out`` (written atomically) in a bounded child process.

    The child's output (V-HACD's usage text and progress bars) is discarded. A temporary
    ``.<out name>.XXXX.tmp.obj`` (+ ``.log``) is used while it runs and removed on any failure.

    Raises:
        PhysicsShapeError: more than ``memory_limit`` bytes or ``time_limit`` s, a crash, or no pieces.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=VHACD_TMP_SUFFIX)
    os.close(fd)
    os.unlink(tmp)  # V-HACD writes it: an empty file left would read as "no pieces"
    log_file = tmp + ".log"
    limit_text = f"the {memory_limit / 1024**3:g} GB / {time_limit:g} s limit"
    cmd = [sys.executable, "-c", _CHILD, str(mesh_file), tmp, log_file, str(resolution), str(memory_limit)]
    try:
        try:
            done = subprocess.run(
                cmd,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                timeout=time_limit,
                check=False,
            )
        except subprocess.TimeoutExpired:
            raise PhysicsShapeError(
                f"V-HACD (the physics shape) took more than {time_limit:g} s (stopped; {limit_text}): "
                "a flat or very thin mesh?"
            ) from None
        err = done.stderr.decode("utf-8", "replace")
        if done.returncode != 0:
            out_of_memory = "bad_alloc" in err or "MemoryError" in err or done.returncode == -signal.SIGABRT
            why = (
                f"needed more than {memory_limit / 1024**3:g} GB of memory ({limit_text})"
                if out_of_memory
                else f"failed (exit {done.returncode}: {err.strip().splitlines()[-1] if err.strip() else ''})"
            )
            hint = ": a flat or very thin mesh?" if out_of_memory else ""
            raise PhysicsShapeError(f"V-HACD (the physics shape) {why}{hint}", of_the_mesh=out_of_memory)
        if not os.path.isfile(tmp) or os.path.getsize(tmp) == 0:
            raise PhysicsShapeError(
                "V-HACD (the physics shape) made no convex pieces: a flat or degenerate mesh?"
            )
        os.replace(tmp, out)
    finally:
        for leftover in (tmp, log_file):
            Path(leftover).unlink(missing_ok=True)
    return out


def file_key(data: bytes, resolution: int = VHACD_RESOLUTION) -> str:
    """Cache key of a V-HACD input: SHA-256 of its bytes and the resolution (24 hex digits)."""
    return hashlib.sha256(data + f"\nresolution={resolution}".encode()).hexdigest()[:24]


def decomposition_for(data: bytes, cache_dir: str | Path, resolution: int = VHACD_RESOLUTION) -> Path:
    """``cache_dir/<key>.obj``: the V-HACD decomposition of an OBJ file's bytes, made once (bounded).

    Raises:
        PhysicsShapeError: it failed now or in an earlier run (``<key>.failed.txt`` keeps the reason).
    """
    cache = Path(cache_dir)
    key = file_key(data, resolution)
    # a failure holds for these limits only: raised limits try the mesh again
    limits = f"{VHACD_MEMORY_LIMIT_BYTES // 1024**2}MB-{VHACD_TIME_LIMIT_S:g}s"
    done, failed = cache / f"{key}.obj", cache / f"{key}.{limits}{FAILED_SUFFIX}"
    if done.is_file():
        return done
    if failed.is_file():
        raise PhysicsShapeError(failed.read_text(encoding="utf-8").strip())
    from edgegrasp.utils.atomic import write_text_atomic

    cache.mkdir(parents=True, exist_ok=True)
    # V-HACD reads the format from the name: the input must end in .obj (and be a hidden .tmp.obj, which
    # a killed run's clean-up removes)
    fd, tmp_in = tempfile.mkstemp(dir=cache, prefix=f".{key}.input.", suffix=VHACD_TMP_SUFFIX)
    os.close(fd)
    try:
        Path(tmp_in).write_bytes(data)
        run_vhacd(tmp_in, done, resolution)
    except PhysicsShapeError as exc:
        if exc.of_the_mesh:
            write_text_atomic(failed, str(exc) + "\n")
        raise
    finally:
        Path(tmp_in).unlink(missing_ok=True)
    return done


def copy_decomposition(decomposition: Path, out: Path) -> Path:
    """Copy a cached decomposition to ``out`` atomically."""
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=VHACD_TMP_SUFFIX)
    os.close(fd)
    try:
        shutil.copyfile(decomposition, tmp)
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out
