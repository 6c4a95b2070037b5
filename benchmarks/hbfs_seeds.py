"""HBFS in-process (--workers 1) over cases and seeds: solved, actions, CPU seconds.

    python benchmarks/hbfs_seeds.py CASE,CASE,... FIRST_SEED END_SEED [key=value ...]
"""
import sys, time, json, logging
from remp_robot.config import load_config
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.planning.api import PlanOptions, plan_scene
from remp_robot.planning.lower_bound import action_lower_bound
cases = sys.argv[1].split(',')
seeds = range(int(sys.argv[2]), int(sys.argv[3]))
flags = sys.argv[4:]
cfg = load_config(None, flags)
for c in cases:
    sc = load_scene(f'/work/shared/benchmarks/paper40/{c}.json')
    row = []
    for s in seeds:
        t = time.process_time()
        p = plan_scene(sc, 'hbfs', cfg, PlanOptions(seed=s, workers=1))
        row.append(f"{p.n_actions if p.solved else 'x'}")
        print(c, s, p.solved, p.n_actions, round(time.process_time()-t,1), flush=True)
    print('SUMMARY', c, ' '.join(row), flush=True)
