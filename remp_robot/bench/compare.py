"""Several benchmark folders side by side (ablations: one folder per variant).

``python -m remp_robot.bench.compare NAME=DIR [NAME=DIR ...] [--common]`` prints, in
Markdown, one Table-I row per folder (each folder's runs, every planner in it merged
under NAME) and a per-case table.  ``--common`` keeps only the (case, seed) pairs that
every folder has, so that the rows compare the same runs.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from remp_robot.bench.rows import RUNS_CSV, RunRow, read_runs
from remp_robot.bench.table import (
    TABLE_ONE_HEADER, markdown_table, per_case, per_case_header, per_case_rows, summarize, table_one_rows,
)


def load_variants(specs: Sequence[str]) -> dict[str, list[RunRow]]:
    """``NAME=DIR`` → the rows of ``DIR/runs.csv``, their planner renamed NAME."""
    out: dict[str, list[RunRow]] = {}
    for spec in specs:
        name, sep, folder = spec.rpartition("=")  # names may hold "=" (D=3)
        if not sep or not name or not folder:
            raise ValueError(f"{spec!r}: expected NAME=DIR")
        out[name] = [replace(r, planner=name) for r in read_runs(Path(folder) / RUNS_CSV)]
    return out


def common_runs(variants: dict[str, list[RunRow]]) -> dict[str, list[RunRow]]:
    """Only the (case, seed) pairs present in every variant."""
    keys = [{(r.case, r.seed) for r in rows} for rows in variants.values()]
    shared = set.intersection(*keys) if keys else set()
    return {n: [r for r in rows if (r.case, r.seed) in shared] for n, rows in variants.items()}


def compare_markdown(variants: dict[str, list[RunRow]]) -> str:
    rows = [r for rs in variants.values() for r in rs]
    names = list(variants)
    return "\n".join([
        markdown_table(TABLE_ONE_HEADER, table_one_rows(summarize(rows))), "",
        markdown_table(per_case_header(names), per_case_rows(per_case(rows), names)),
    ]) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m remp_robot.bench.compare", description=__doc__.split("\n\n")[0])
    ap.add_argument("variants", nargs="+", metavar="NAME=DIR")
    ap.add_argument("--common", action="store_true", help="only the (case, seed) pairs every folder has")
    args = ap.parse_args(argv)
    try:
        variants = load_variants(args.variants)
    except (ValueError, OSError) as e:
        print(f"compare: error: {e}", file=sys.stderr)
        return 2
    if args.common:
        variants = common_runs(variants)
    sys.stdout.write(compare_markdown(variants))
    return 0


if __name__ == "__main__":
    sys.exit(main())
