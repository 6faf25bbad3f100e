"""What V-HACD costs on the legit meshes (issue 25): wall time and peak address space (VmPeak, what
``RLIMIT_AS`` limits) of one bounded child run per mesh, for the packaged named meshes, a household
folder (YCB: ``--household DIR``, loaded merged, the safe path) and flat plates of 10, 4, 2 and 1 mm.
The limits in ``edgegrasp.synth.vhacd`` are set well above the worst legit row (``docs/synth.md``).
``--open-spheres 5,6,7`` also times ``clean_mesh`` (the in-process repair) on 5 cm icospheres of those
subdivisions with a small hole, each in a child process (wall time, peak RSS), for
``objects.MAX_USER_MESH_FACES``.

    python benchmarks/bench_vhacd_limits.py --household /work/shared/data/ycb_objects --open-spheres 5,6,7
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import trimesh

from edgegrasp.synth.objects import NAMED_MESHES, SkippedObject, clean_mesh, named_source, user_sources
from edgegrasp.synth.vhacd import VHACD_MEMORY_LIMIT_BYTES, VHACD_RESOLUTION, VHACD_TIME_LIMIT_S

CHILD = """
import os, sys, resource
inp, out, limit = sys.argv[1:4]
resource.setrlimit(resource.RLIMIT_AS, (int(limit), int(limit)))
import pybullet
c = pybullet.connect(pybullet.DIRECT)
os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
pybullet.vhacd(inp, out, out + ".log", resolution=RESOLUTION, physicsClientId=c)
peak = [line.split()[1] for line in open("/proc/self/status") if line.startswith("VmPeak")]
sys.stderr.write("VMPEAK " + peak[0] + "\\n")
""".replace("RESOLUTION", str(VHACD_RESOLUTION))


def measure(name: str, mesh: trimesh.Trimesh, work: Path) -> None:
    f = work / f"{name}.obj"
    f.write_text(trimesh.exchange.obj.export_obj(mesh, include_texture=False))
    t0 = time.perf_counter()
    try:
        r = subprocess.run(
            [
                sys.executable,
                "-c",
                CHILD,
                str(f),
                str(work / f"{name}.vhacd.obj"),
                str(VHACD_MEMORY_LIMIT_BYTES),
            ],
            capture_output=True,
            text=True,
            timeout=VHACD_TIME_LIMIT_S,
        )
        wall = time.perf_counter() - t0
        peak = [line.split()[1] for line in r.stderr.splitlines() if line.startswith("VMPEAK")]
        what = f"{int(peak[0]) / 1024:.0f} MB" if peak else f"failed (exit {r.returncode})"
    except subprocess.TimeoutExpired:
        wall, what = time.perf_counter() - t0, "stopped at the time limit"
    print(f"{name:22s} {len(mesh.faces):6d} faces  {wall:6.2f} s  {what}", flush=True)


OPEN_SPHERE = """
import resource, sys, time
import numpy as np, trimesh
import edgegrasp.synth.objects as objects
objects.MAX_USER_MESH_FACES = 10**9  # measure past the limit
sub, path = int(sys.argv[1]), sys.argv[2]
m = trimesh.creation.icosphere(subdivisions=sub, radius=0.05)
c = m.triangles_center
trimesh.Trimesh(m.vertices, m.faces[np.linalg.norm(c - c[0], axis=1) > 0.004]).export(path)
t = time.perf_counter()
clean = objects.clean_mesh(objects.ObjectSource("sphere", "user", path, (1.0, 1.0, 1.0)))
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024
print(f"open sphere, subdivisions {sub}: {len(clean.mesh.faces)} faces after repair, "
      f"{time.perf_counter() - t:.1f} s, peak RSS {rss} MB")
"""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--household", help="a household mesh folder (YCB)")
    ap.add_argument("--open-spheres", default="", help="icosphere subdivisions to time clean_mesh on")
    args = ap.parse_args()
    sources = [named_source(n) for n in NAMED_MESHES]
    if args.household:
        for split_sources in user_sources(args.household, 1.0, "household", auto_split=True).values():
            sources += split_sources
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for src in sources:
            try:
                measure(src.name, clean_mesh(src).mesh, work)
            except SkippedObject as exc:
                print(f"{src.name:22s} skipped by the library: {str(exc)[:60]}")
        for mm in (10, 4, 2, 1):
            measure(f"plate_100x100x{mm}mm", trimesh.creation.box((0.1, 0.1, mm / 1000)), work)
        for sub in filter(None, args.open_spheres.split(",")):
            path = str(work / f"open_sphere_{sub}.ply")
            subprocess.run([sys.executable, "-c", OPEN_SPHERE, sub, path], check=False)


if __name__ == "__main__":
    main()
