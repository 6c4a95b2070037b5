"""Merge the ``runs.csv`` of several ``remp-robot bench`` runs into one summary and plot.

Usage: python benchmarks/merge_runs.py OUT_DIR RUNS.csv [RUNS.csv ...]

Writes OUT_DIR/runs.csv (all rows), OUT_DIR/summary.md (Table I and per-case table
over every row) and OUT_DIR/fig4.png — e.g. to join seeds 0–2 and 3–4 run as two
benchmarks into one 5-seed table.  Rows are taken as they are: none is dropped.
"""
from __future__ import annotations

import csv
import sys
from dataclasses import asdict
from pathlib import Path

from remp_robot.bench.plot import plot_fig4
from remp_robot.bench.runner import read_runs
from remp_robot.bench.table import summary_markdown


def main(argv: list[str]) -> int:
    if len(argv) < 3:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    out = Path(argv[1])
    out.mkdir(parents=True, exist_ok=True)
    rows = [r for path in argv[2:] for r in read_runs(path)]
    seeds = sorted({r.seed for r in rows})
    with open(out / "runs.csv", "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(asdict(rows[0]).keys()))
        writer.writeheader()
        for r in rows:
            writer.writerow({k: ("" if v is None else v) for k, v in asdict(r).items()})
    cases = len({r.case for r in rows})
    (out / "summary.md").write_text(summary_markdown(rows, f"Benchmark: {cases} cases, seeds {seeds}"),
                                    encoding="utf-8")
    plot_fig4(rows, out / "fig4.png")
    print(f"{len(rows)} rows -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
