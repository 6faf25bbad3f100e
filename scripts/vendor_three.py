"""Vendor the pinned three.js into the package (``src/edgegrasp/assets/three/``) for the HTML viewer.

    python scripts/vendor_three.py [--check]

Fetches ``three@THREE_VERSION`` with ``npm pack`` (the npm registry, through npm itself), checks the
tarball against the registry's pinned sha512 integrity (``edgegrasp.viz.html_viewer.THREE_INTEGRITY``),
and copies its ``build/three.min.js`` (checked against ``THREE_MIN_JS_SHA256``) and ``LICENSE`` (MIT)
into the package. ``--check`` only compares the shipped files with the tarball's. To move to another
release, change the three pins in ``edgegrasp/viz/html_viewer.py`` first (a release after 0.159 has no
single-file ``build/three.min.js``: the viewer would have to load ES modules).
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from edgegrasp.utils.atomic import write_bytes_atomic  # noqa: E402
from edgegrasp.viz.html_viewer import THREE_INTEGRITY, THREE_MIN_JS_SHA256, THREE_VERSION  # noqa: E402

DEST = REPO / "src" / "edgegrasp" / "assets" / "three"
MEMBERS = {"package/build/three.min.js": "three.min.js", "package/LICENSE": "LICENSE"}


def fetch(workdir: Path) -> dict[str, bytes]:
    """The pinned tarball's files (``MEMBERS``), after checking its integrity and three.min.js's hash."""
    subprocess.run(["npm", "pack", f"three@{THREE_VERSION}", "--silent"], cwd=workdir, check=True,
                   stdout=subprocess.DEVNULL)
    tarball = workdir / f"three-{THREE_VERSION}.tgz"
    integrity = "sha512-" + base64.b64encode(hashlib.sha512(tarball.read_bytes()).digest()).decode()
    if integrity != THREE_INTEGRITY:
        raise SystemExit(f"{tarball.name}: integrity {integrity} is not the pinned {THREE_INTEGRITY}")
    with tarfile.open(tarball) as tar:
        files = {MEMBERS[m.name]: tar.extractfile(m).read() for m in tar.getmembers() if m.name in MEMBERS}
    if hashlib.sha256(files["three.min.js"]).hexdigest() != THREE_MIN_JS_SHA256:
        raise SystemExit("three.min.js of the pinned tarball does not have the pinned sha256")
    return files


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare the shipped files, write nothing")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        files = fetch(Path(tmp))
    if args.check:
        same = all((DEST / name).is_file() and (DEST / name).read_bytes() == data
                   for name, data in files.items())
        print(f"{DEST}: {'matches' if same else 'DIFFERS from'} three@{THREE_VERSION}")
        return 0 if same else 1
    DEST.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        write_bytes_atomic(DEST / name, data)
        print(f"wrote {DEST / name} ({len(data)} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
