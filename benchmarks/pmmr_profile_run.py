"""CPU profile of one whole PMMR run (warm start included), in-process, with counters.

    python benchmarks/pmmr_profile_run.py CASE SEED [key=value ...]   (cases from shared/benchmarks/paper40)
"""
import cProfile, pstats, sys, time, json, io
from remp_robot.config import load_config
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.planning import hbfs, buffers
from remp_robot.planning.api import PlanOptions, plan_scene
from remp_robot.planning.clock import cpu_time
case, seed = sys.argv[1], int(sys.argv[2])
flags = sys.argv[3:]
cfg = load_config(None, flags)
sc = load_scene(f'/work/shared/benchmarks/paper40/{case}.json')
stats = {"trap_checks": 0, "trapped": 0, "trap_cpu": 0.0, "buffer_calls": 0, "buffer_empty": 0}
real_trap = hbfs._trapped
def trap(*a, **k):
    t = cpu_time(); r = real_trap(*a, **k); stats["trap_cpu"] += cpu_time() - t
    stats["trap_checks"] += 1; stats["trapped"] += int(r); return r
hbfs._trapped = trap
real_buf = buffers.FreeSpace.buffer_poses
def buf(self, *a, **k):
    r = real_buf(self, *a, **k); stats["buffer_calls"] += 1; stats["buffer_empty"] += int(len(r) == 0); return r
buffers.FreeSpace.buffer_poses = buf
from remp_robot.planning import context
prof = cProfile.Profile(cpu_time)
t = cpu_time()
prof.enable()
p = plan_scene(sc, 'pmmr', cfg, PlanOptions(seed=seed, workers=1, time_limit_s=600))
prof.disable()
total = cpu_time() - t
print(case, seed, p.solved, p.n_actions, "cpu", round(total, 1), p.extra.get("status"))
print(json.dumps({k: round(v, 2) if isinstance(v, float) else v for k, v in stats.items()}))
print("decisions", [(d["simulations"], d["stop"]) for d in p.extra["decisions"]])
s = io.StringIO(); pstats.Stats(prof, stream=s).sort_stats("cumulative").print_stats(45); print(s.getvalue()[:9000])
