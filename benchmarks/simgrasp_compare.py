"""Set finished ``edgegrasp simgrasp`` runs side by side: pooled SR and CR with 95 % Wilson intervals.

    python benchmarks/simgrasp_compare.py "tuning v5=RUNS/v5/similar" "tuning candidate=RUNS/v6/similar" \
        --out COMPARE

Each argument is ``SET PREDICTOR=RUN_DIR`` (the first word the set, the rest the predictor's label; the
bars of ``--highlight`` are blue, the rest grey) and RUN_DIR an ``edgegrasp simgrasp --out`` folder
holding ``report.json``. Writes ``COMPARE/compare.md`` (the table of ``simgrasp_benchmark.py``) and
``COMPARE/compare.png`` (its chart) — for runs made one by one, as when a rule compares checkpoints or
decodes on the same scenes, rather than by the benchmark's own loop.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from simgrasp_benchmark import BenchSet, chart, markdown, row  # noqa: E402

from edgegrasp.utils.atomic import write_text_atomic  # noqa: E402


def parse_run(text: str) -> tuple[str, str, Path]:
    """``"SET PREDICTOR=DIR"`` → (set, predictor, dir)."""
    label, sep, folder = text.partition("=")
    words = label.split()
    if not sep or len(words) < 2 or not folder:
        raise SystemExit(f"simgrasp_compare: expected 'SET PREDICTOR=RUN_DIR', got {text!r}")
    return words[0], " ".join(words[1:]), Path(folder)


def load_row(set_name: str, predictor: str, folder: Path) -> dict:
    report = folder / "report.json"
    if not report.is_file():
        raise SystemExit(f"simgrasp_compare: {report} not found (a finished simgrasp --out folder?)")
    data = json.loads(report.read_text())
    settings = data.get("settings", {})
    bench_set = BenchSet(set_name, Path(settings.get("dataset", "")), "", settings.get("order"))
    return row(bench_set, predictor, data["summary"])  # row() labels it with the predictor given


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", help="'SET PREDICTOR=RUN_DIR'")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--highlight", default=None, help="predictor label drawn in blue (default: the last one)")
    args = ap.parse_args(argv)
    rows = [load_row(*parse_run(text)) for text in args.runs]
    args.out.mkdir(parents=True, exist_ok=True)
    header = {"runs": ", ".join(f"{r['set']} {r['predictor']}" for r in rows)}
    write_text_atomic(args.out / "compare.md", markdown(rows, header))
    chart(rows, args.out / "compare.png", highlight=args.highlight or rows[-1]["predictor"])
    print((args.out / "compare.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
