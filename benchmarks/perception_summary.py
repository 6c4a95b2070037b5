"""The perception benchmark's results (``results-<segmenter>-<condition>.json``) as one markdown table.

    .venv/bin/python benchmarks/perception_summary.py docs/bench/perception > docs/bench/perception/summary-table.md
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

ORDER = ["plain", "printed", "one_color", "thin", "thin_printed", "lighting"]


def main() -> None:
    folder = Path(sys.argv[1])
    rows = []
    for f in sorted(folder.glob("results-*-*.json")):
        doc = json.loads(f.read_text(encoding="utf-8"))
        rows.append(doc["summary"])
    rows.sort(key=lambda s: ORDER.index(s["condition"]) if s["condition"] in ORDER else 99)
    print("| condition | cases | detected | extra | mis-assoc. (look-alike swaps) | refused | centroid p95 / max mm "
          "| angle p95 / max deg | assoc. angle p95 deg, flips | s a frame mean / p95 |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for s in rows:
        print(f"| {s['condition']} | {s['cases']} | {s['detection_rate'] * 100:.1f} % of {s['objects']} "
              f"| {s['extra_detections']} | {s['mis_associations']} ({s.get('lookalike_swaps', 0)}) "
              f"| {s['refused_cases']} | {s['pos_err_mm']['p95']:.2f} / {s['pos_err_mm']['max']:.2f} "
              f"| {s['ang_err_deg']['p95']:.2f} / {s['ang_err_deg']['max']:.2f} "
              f"| {s['assoc_ang_err_deg']['p95']:.2f}, {s['assoc_flips']} "
              f"| {s['time_per_frame_s']['mean']:.2f} / {s['time_per_frame_s']['p95']:.2f} |")


if __name__ == "__main__":
    main()
