"""Summarise sim_bench.py rows (JSON lines) into a markdown table, listing every case
of the case folder: cases without a row are listed as not run."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


def main(rows_path: str, cases_dir: str, out: str) -> None:
    rows = [json.loads(l) for l in Path(rows_path).read_text().splitlines() if l.startswith("{")]
    done = {r["case"] for r in rows}
    cases = sorted(json.loads(p.read_text())["name"] for p in Path(cases_dir).glob("*.json"))
    missing = [c for c in cases if c not in done]
    ok = [r for r in rows if r["all_actions_ok"]]
    solved = [r for r in rows if r["solved"]]
    lines = [
        f"cases run: {len(rows)} of {len(cases)}; every action succeeded in {len(ok)} of {len(rows)}; "
        f"at goal (5 mm / 3 deg) in {sum(r['success'] for r in rows)} of {len(rows)}; the planner's plan "
        f"reached the goal in {len(solved)} of {len(rows)}, and of those the sim did in "
        f"{sum(r['success'] for r in solved)}",
        "",
        f"- over the solved plans: final object error, mean over cases of the per-case mean: {np.mean([r['pos_err_mean_mm'] for r in solved]):.2f} mm, "
        f"{np.mean([r['ang_err_mean_deg'] for r in solved]):.2f} deg",
        f"- over the solved plans: worst object in any case: {max(r['pos_err_max_mm'] for r in solved):.2f} mm, "
        f"{max(r['ang_err_max_deg'] for r in solved):.2f} deg; p95 of per-case worst: "
        f"{np.percentile([r['pos_err_max_mm'] for r in solved], 95):.2f} mm, "
        f"{np.percentile([r['ang_err_max_deg'] for r in solved], 95):.2f} deg",
        f"- every executed action's object against the action's target pose: worst "
        f"{max(r['action_err_max_mm'] for r in rows):.2f} mm, {max(r['action_err_max_deg'] for r in rows):.2f} deg",
        f"- simulated robot time / model prediction: mean "
        f"{np.mean([r['robot_time_sim_s'] / r['robot_time_model_s'] for r in rows]):.3f} "
        f"(range {min(r['robot_time_sim_s'] / r['robot_time_model_s'] for r in rows):.3f}–"
        f"{max(r['robot_time_sim_s'] / r['robot_time_model_s'] for r in rows):.3f})",
        "",
        "| case | plan solved | actions | all ok | at goal | err mean mm | err max mm | err max deg | robot time sim s | model s | wall s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(f"| {r['case']} | {r['solved']} | {r['actions']} | {r['all_actions_ok']} | {r['success']} | {r['pos_err_mean_mm']} | "
                     f"{r['pos_err_max_mm']} | {r['ang_err_max_deg']} | {r['robot_time_sim_s']} | "
                     f"{r['robot_time_model_s']} | {r['wall_s']} |")
    for c in missing:
        lines.append(f"| {c} | not run | | | | | | | | | |")
    Path(out).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main(*sys.argv[1:4])
