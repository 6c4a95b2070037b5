"""One HBFS attempt per seed (``run_hbfs``: no retries with new seeds), in-process
(--workers 1) over cases and seeds: solved, actions, CPU seconds.  ``hbfs_seeds.py``
runs the ``hbfs`` planner as ``plan`` does (with its retries).

    python benchmarks/hbfs_single_seeds.py CASE,CASE,... FIRST_SEED END_SEED [key=value ...]
"""
import sys
import time

from remp_robot.config import load_config
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.planning.api import PlanOptions
from remp_robot.planning.hbfs import run_hbfs

cases = sys.argv[1].split(',')
seeds = range(int(sys.argv[2]), int(sys.argv[3]))
cfg = load_config(None, sys.argv[4:])
for c in cases:
    sc = load_scene(f'/work/shared/benchmarks/paper40/{c}.json')
    row = []
    for s in seeds:
        t = time.process_time()
        p = run_hbfs(sc, cfg, PlanOptions(seed=s, workers=1))
        row.append(f"{p.n_actions if p.solved else 'x'}")
        print(c, s, p.solved, p.n_actions, round(time.process_time() - t, 1), flush=True)
    print('SUMMARY', c, ' '.join(row), flush=True)
