"""Summarise loop_bench.py rows (JSON lines) into markdown; every case of the folder is a
row (cases without a row are listed as not run)."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


def main(rows_path: str, cases_dir: str, out: str) -> None:
    rows = [json.loads(l) for l in Path(rows_path).read_text().splitlines() if l.startswith("{")]
    done = {r["case"] for r in rows}
    cases = sorted(json.loads(p.read_text())["name"] for p in Path(cases_dir).glob("*.json"))
    ok = [r for r in rows if r["success"]]
    ran = [r for r in rows if not r.get("error")]
    lines = [
        f"cases: {len(cases)}; run: {len(rows)}; completed (every object within 5 mm / 3 deg of its true goal): "
        f"{len(ok)} of {len(cases)} = {100 * len(ok) / len(cases):.1f} %; loop refused or raised: "
        f"{sum(1 for r in rows if r.get('error'))}",
        "",
        f"- actions, mean over completed cases: {np.mean([r['actions'] for r in ok]):.2f}; plans made per case, mean: "
        f"{np.mean([r['replans'] for r in ran]):.2f}",
        f"- final errors over completed cases: worst object {max(r['pos_err_max_mm'] for r in ok):.2f} mm, "
        f"{max(r['ang_err_max_deg'] for r in ok):.2f} deg; mean of per-case worst "
        f"{np.mean([r['pos_err_max_mm'] for r in ok]):.2f} mm",
        f"- perception time per look, mean over cases: {np.mean([r['perceive_mean_s'] for r in ran]):.3f} s",
        "",
        "| case | completed | actions | plans | err max mm | err max deg | stopped / error | trace |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(f"| {r['case']} | {r['success']} | {r.get('actions', '')} | {r.get('replans', '')} | "
                     f"{r.get('pos_err_max_mm', '')} | {r.get('ang_err_max_deg', '')} | "
                     f"{r.get('stopped') or r.get('error', '')} | {r.get('trace', '')} |")
    for c in cases:
        if c not in done:
            lines.append(f"| {c} | not run | | | | | | |")
    Path(out).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main(*sys.argv[1:4])
