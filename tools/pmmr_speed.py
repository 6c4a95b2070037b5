"""PMMR search speed: simulations per second and where the time goes.

    python tools/pmmr_speed.py CASE.json [CASE.json ...] [--budget 3] [--decisions 3]
        [--seed 0] [--profile out.prof]

Runs the paper's PMMR (no warm start) in-process (one worker, so the profile sees
every simulation) for a few decisions of ``--budget`` seconds from each case's start,
and prints simulations per second of wall time and of the process's CPU time (the
latter is the fairer yardstick on a shared machine), push-path queries and how they
were answered.
"""
from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import time

import numpy as np

from remp_robot.config import load_config
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.planning.parallel import JobPool
from remp_robot.planning.pmmr.search import Search


def measure(path: str, budget: float, decisions: int, seed: int, flags: list[str]) -> dict:
    scene = load_scene(path)
    cfg = load_config(None, flags)
    rng = np.random.default_rng(seed)
    sims = 0
    search_s = cpu_s = 0.0
    with JobPool(scene, cfg, 1) as pool:
        search = Search(pool.ctx, pool, rng, scene.start_state)
        for _ in range(decisions):
            if search.root.terminal:
                break
            t0, c0 = time.perf_counter(), time.process_time()
            stats = search.run(budget)
            search_s += time.perf_counter() - t0
            cpu_s += time.process_time() - c0
            sims += stats.simulations
            child = search.solution_child() if search.best is not None else search.best_child()
            if child is None:
                break
            search.commit(child)
        pp = pool.ctx.pushes
        return {"case": scene.name, "simulations": sims, "search_s": round(search_s, 2),
                "sims_per_s": round(sims / max(search_s, 1e-9), 1),
                "cpu_s": round(cpu_s, 2), "sims_per_cpu_s": round(sims / max(cpu_s, 1e-9), 1), "push_calls": pp.calls,
                "ompl_calls": pp.ompl_calls, "answers": dict(getattr(pp, "answers", {}))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="+")
    ap.add_argument("--budget", type=float, default=3.0)
    ap.add_argument("--decisions", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", action="append", default=[], dest="flags")
    ap.add_argument("--profile", help="write a cProfile of the whole run here (and print the top)")
    args = ap.parse_args()
    flags = ["pmmr.warm_start=none", *args.flags]
    prof = cProfile.Profile() if args.profile else None
    if prof:
        prof.enable()
    rows = [measure(c, args.budget, args.decisions, args.seed, flags) for c in args.cases]
    if prof:
        prof.disable()
        prof.dump_stats(args.profile)
        pstats.Stats(prof).sort_stats("cumulative").print_stats(25)
    for r in rows:
        print(json.dumps(r))
    sims = sum(r["simulations"] for r in rows)
    print(json.dumps({"all": True, "sims_per_s": round(sims / max(sum(r["search_s"] for r in rows), 1e-9), 1),
                      "sims_per_cpu_s": round(sims / max(sum(r["cpu_s"] for r in rows), 1e-9), 1)}))


if __name__ == "__main__":
    main()
