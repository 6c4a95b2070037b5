"""Time ``perceive`` (default segmenter) in-process on sim frames: wall and CPU seconds a frame.

Frames: start and goal of the given cases, rendered by the sim in one condition
(``sim.appearance``), each perceived ``--repeat`` times after one warm-up.  Wall time
depends on what else the machine runs; CPU time (this process, all its threads) much less.

    .venv/bin/python tools/perception_timing.py shared/benchmarks/paper40 \\
        --case 4.1 --case 8.5 --appearance thin_printed --repeat 3
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from remp_robot.config import Config, with_overrides
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.perception import make_segmenter, perceive

from remp_robot.bench.perception import render  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cases", type=Path)
    ap.add_argument("--case", action="append", required=True)
    ap.add_argument("--appearance", default="thin_printed")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    cfg = with_overrides(Config(), {"sim": {"appearance": args.appearance}})
    seg = make_segmenter(cfg.perception.segmenter, cfg.perception)
    frames = []
    for name in args.case:
        scene = load_scene(args.cases / f"{name}.json")
        for state in (None, scene.goal_state):
            frames.append((render(scene, cfg, state)[0], scene.workspace))
    perceive(frames[0][0], frames[0][1], cfg, seg)
    wall, cpu, stages = [], [], []
    for _ in range(args.repeat):
        for frame, ws in frames:
            t0, c0 = time.perf_counter(), time.process_time()
            ps = perceive(frame, ws, cfg, seg)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            stages.append(ps.timings_s)
    load = os.getloadavg()
    out = {"frames": len(wall), "appearance": args.appearance, "cores": len(os.sched_getaffinity(0)),
           "load_avg_1_5_15": [round(v, 2) for v in load],
           "wall_s": {"mean": float(np.mean(wall)), "p95": float(np.percentile(wall, 95)), "max": float(np.max(wall))},
           "cpu_s": {"mean": float(np.mean(cpu)), "p95": float(np.percentile(cpu, 95)), "max": float(np.max(cpu))},
           "stage_mean_s": {k: float(np.mean([s[k] for s in stages])) for k in stages[0]}}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
