"""Push-path queries that need a search: how they are answered and how long they take.

    python tools/push_queries.py CASE.json [...] [--targets 10] [--time 0.3] [--seed 0]
        [--baseline DIR]

For each case's start state and each push object, ``--targets`` random valid target
poses whose straight push is blocked are drawn (seeded); every query is planned with
``PushPathPlanner.plan`` (``--time`` s bound).  ``--baseline DIR``: also plan them with
the ``remp_robot`` found in DIR (e.g. an older commit's tree) and report agreement: a
target the map calls unreachable must never get a path from the baseline.
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys
import time

import numpy as np


def _targets(scene, model, pushes, i, k, rng):
    out = []
    state = scene.start_state
    for _ in range(200):
        p = np.array([rng.uniform(0, model.width), rng.uniform(0, model.depth), rng.uniform(-np.pi, np.pi)])
        if model.valid_poses(state, i, p[None])[0] and not pushes.straight_valid(state, i, state[i], p):
            out.append(p)
            if len(out) >= k:
                break
    return out


def run(paths, k, bound, seed, root=None):
    if root is not None:
        sys.path.insert(0, root)
        for m in [m for m in sys.modules if m.startswith("remp_robot")]:
            del sys.modules[m]
    cfgmod = importlib.import_module("remp_robot.config")
    geo = importlib.import_module("remp_robot.geometry.collision")
    rules = importlib.import_module("remp_robot.geometry.scene_rules")
    pp = importlib.import_module("remp_robot.planning.pushpath")
    rows = []
    for path in paths:
        scene = rules.load_scene(path)
        model = geo.CollisionModel(scene, geo.Rules.planner(0.004))
        pushes = pp.PushPathPlanner(model, cfgmod.PushPathConfig())
        rng = np.random.default_rng(seed)
        for i in np.nonzero(scene.pushed_mask)[0]:
            for t in _targets(scene, model, pushes, int(i), k, rng):
                t0 = time.perf_counter()
                res = pushes.plan(scene.start_state, int(i), t, bound, seed=7)
                rows.append({"case": scene.name, "object": int(i), "how": res.how,
                             "time_s": time.perf_counter() - t0})
    if root is not None:
        sys.path.remove(root)
    return rows


def summary(rows):
    hows = {}
    for r in rows:
        hows.setdefault(r["how"], []).append(r["time_s"])
    return {h: {"n": len(v), "mean_s": round(float(np.mean(v)), 4), "median_s": round(float(np.median(v)), 4)}
            for h, v in sorted(hows.items())} | {"all_mean_s": round(float(np.mean([r["time_s"] for r in rows])), 4),
                                                 "queries": len(rows)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="+")
    ap.add_argument("--targets", type=int, default=10)
    ap.add_argument("--time", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--baseline", help="a folder holding another remp_robot package to compare with")
    args = ap.parse_args()
    new = run(args.cases, args.targets, args.time, args.seed)
    print(json.dumps({"this": summary(new)}))
    if args.baseline:
        old = run(args.cases, args.targets, args.time, args.seed, root=args.baseline)
        print(json.dumps({"baseline": summary(old)}))
        wrong = sum(1 for a, b in zip(new, old) if a["how"] == "unreachable" and b["how"] not in ("no_path",))
        found = sum(1 for a, b in zip(new, old) if b["how"] != "no_path" and a["how"] == "no_path")
        print(json.dumps({"pairs": len(new), "unreachable_but_baseline_found_a_path": wrong,
                          "baseline_found_this_did_not": found}))


if __name__ == "__main__":
    main()
