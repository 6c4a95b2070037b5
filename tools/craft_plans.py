"""Write crafted cases and plans (valid and invalid variants) for tools/cross_check.py.

Usage: python tools/craft_plans.py SCENE.json PLAN.json OUT_DIR

From one valid case and a valid plan for it (e.g. the shared example) and a built-in
"corridor" case, writes OUT_DIR/scenes/*.json and OUT_DIR/plans/*.json.  Each plan names
its case in ``"scene"``, so ``cross_check.py --checker C OUT_DIR/scenes OUT_DIR/plans``
pairs them.  The expected verdict is in each plan's ``"x-expect"`` key (ignored by readers).
"""
from __future__ import annotations

import copy
import json
import math
import sys
from pathlib import Path


def square(h, cx=0.0, cy=0.0):
    return [[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]]


def rect(hx, hy):
    return [[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]


CORRIDOR = {
    "format": "remp-scene/1", "name": "corridor", "workspace": {"width": 1.0, "depth": 0.5},
    "objects": [
        {"id": "p", "polygon": square(0.03), "height": 0.04, "primitive": "push",
         "start": [0.1, 0.25, 0.0], "goal": [0.9, 0.25, 0.0]},
        {"id": "w", "polygon": rect(0.02, 0.15), "height": 0.05, "primitive": "push",
         "start": [0.5, 0.25, 0.0], "goal": [0.5, 0.25, 0.0]},
        {"id": "k", "polygon": square(0.025), "height": 0.03, "primitive": "pick_place",
         "start": [0.2, 0.08, 0.0], "goal": [0.2, 0.42, 0.0]},
        {"id": "r", "polygon": rect(0.04, 0.02), "height": 0.03, "primitive": "pick_place",
         "start": [0.8, 0.08, 0.0], "goal": [0.8, 0.42, 0.3]},
        {"id": "s", "polygon": square(0.03, cx=0.08), "height": 0.03, "primitive": "push",
         "start": [0.2, 0.2, 0.0], "goal": [0.2, 0.2, 0.0]},
    ],
}
# 's' is a square off its frame origin (centred at (0.08, 0) in its own frame), standing at
# its goal; at (0.36, 0.2, pi) it covers exactly the same footprint.


def act(obj, prim, *path):
    return {"object": obj, "primitive": prim, "path": [list(p) for p in path]}


def plan(scene, expect, *actions):
    return {"format": "remp-plan/1", "scene": scene, "planner": "crafted", "solved": True,
            "actions": list(actions), "x-expect": expect}


def corridor_plans():
    around = act("p", "push", [0.1, 0.25, 0.0], [0.1, 0.45, 0.0], [0.9, 0.45, 0.0], [0.9, 0.25, 0.0])
    k_goal = act("k", "pick_place", [0.2, 0.08, 0.0], [0.2, 0.42, 0.0])
    r_goal = act("r", "pick_place", [0.8, 0.08, 0.0], [0.8, 0.42, 0.3])
    r_goal_pi = act("r", "pick_place", [0.8, 0.08, 0.0], [0.8, 0.42, 0.3 + math.pi])
    c = "corridor"
    return {
        "corridor-solution": plan(c, "valid, reached", around, k_goal, r_goal),
        "corridor-symmetric-pi": plan(c, "valid, reached (r turned by pi)", around, k_goal, r_goal_pi),
        "corridor-offcentre-pi": plan(c, "valid, reached (s turned by pi about its footprint)", around, k_goal,
                                      r_goal, act("s", "push", [0.2, 0.2, 0.0], [0.36, 0.2, math.pi])),
        "corridor-partial": plan(c, "valid, not reached", around),
        "corridor-touching": plan(c, "valid, not reached (k flush with the wall, p with the edge)",
                                  act("k", "pick_place", [0.2, 0.08, 0.0], [0.455, 0.25, 0.0]),
                                  act("p", "push", [0.1, 0.25, 0.0], [0.1, 0.47, 0.0])),
        "corridor-edge-tolerance-in": plan(c, "valid (0.05 mm over the edge)",
                                           act("k", "pick_place", [0.2, 0.08, 0.0], [0.2, 0.47505, 0.0])),
        "corridor-edge-tolerance-out": plan(c, "invalid (0.2 mm over the edge)",
                                            act("k", "pick_place", [0.2, 0.08, 0.0], [0.2, 0.4752, 0.0])),
        "corridor-start-tolerance-in": plan(c, "valid (0.9 mm, 9 mrad off)",
                                            act("k", "pick_place", [0.2009, 0.08, 0.009], [0.2, 0.42, 0.0])),
        "corridor-start-tolerance-out": plan(c, "invalid (1.1 mm off)",
                                             act("k", "pick_place", [0.2, 0.0811, 0.0], [0.2, 0.42, 0.0])),
        "corridor-place-overlap": plan(c, "invalid", act("k", "pick_place", [0.2, 0.08, 0.0], [0.5, 0.3, 0.0])),
        "corridor-push-through-wall": plan(c, "invalid", act("p", "push", [0.1, 0.25, 0.0], [0.9, 0.25, 0.0])),
        "corridor-push-corner-1mm": plan(c, "invalid", act("p", "push", [0.1, 0.25, 0.0], [0.1, 0.429, 0.0]),
                                         act("p", "push", [0.1, 0.429, 0.0], [0.9, 0.429, 0.0])),
        "corridor-push-corner-clear": plan(c, "valid", act("p", "push", [0.1, 0.25, 0.0], [0.1, 0.431, 0.0]),
                                           act("p", "push", [0.1, 0.431, 0.0], [0.9, 0.431, 0.0])),
        "corridor-sweep-off-table": plan(c, "invalid", act("r", "push", [0.8, 0.08, 0.0], [0.955, 0.08, 0.0]),
                                         act("r", "push", [0.955, 0.08, 0.0], [0.975, 0.1, math.pi / 2])),
        "corridor-pick-push-object": plan(c, "invalid",
                                          act("p", "pick_place", [0.1, 0.25, 0.0], [0.9, 0.25, 0.0])),
        "corridor-unknown-object": plan(c, "invalid", act("zz", "pick_place", [0.2, 0.08, 0.0], [0.2, 0.42, 0.0])),
        "corridor-off-table-place": plan(c, "invalid", act("k", "pick_place", [0.2, 0.08, 0.0], [0.2, 0.49, 0.0])),
        "corridor-far-waypoint": plan(c, "invalid", act("p", "push", [0.1, 0.25, 0.0], [1e6, 0.25, 0.0],
                                                        [0.1, 0.45, 0.0])),
    }


def example_plans(scene: dict, base: dict):
    name = scene["name"]
    out = {}

    def variant(key, expect, fn):
        d = copy.deepcopy(base)
        d["scene"] = name
        d["x-expect"] = expect
        fn(d)
        out[f"example-{key}"] = d

    variant("as-is", "valid, reached", lambda d: None)

    def turn(d):
        for a in d["actions"]:
            for p in a["path"]:
                p[2] += 2 * math.pi
    variant("angles-plus-2pi", "valid, reached", turn)
    variant("prefix", "valid, not reached", lambda d: d["actions"].pop())
    variant("extra-keys", "valid, reached",
            lambda d: (d.update({"x-trace": {"n": 1}}), d["actions"][0].update({"x-grasp": [1, 2]})))
    variant("empty", "valid, not reached", lambda d: d.update(actions=[]))
    variant("reversed", "invalid", lambda d: d["actions"].reverse())
    variant("unknown-primitive", "invalid", lambda d: d["actions"][0].update(primitive="lift"))
    variant("pick-with-3-poses", "invalid", lambda d: d["actions"][0]["path"].insert(1, d["actions"][0]["path"][0]))
    variant("pose-with-2-numbers", "invalid", lambda d: d["actions"][0]["path"][1].pop())
    variant("pose-nan", "invalid", lambda d: d["actions"][0]["path"][1].__setitem__(0, float("nan")))
    variant("format-v2", "invalid", lambda d: d.update(format="remp-plan/2"))
    variant("wrong-start", "invalid", lambda d: d["actions"][1]["path"][0].__setitem__(0, 0.5))
    variant("push-object-picked", "invalid", lambda d: d["actions"][2].update(primitive="pick_place"))
    return out


def example_scenes(scene: dict):
    """Case variants, each with the example plan re-targeted at it."""
    out = {}

    def variant(key, fn):
        d = copy.deepcopy(scene)
        d["name"] = f"{scene['name']}-{key}"
        fn(d)
        out[d["name"]] = d

    variant("clockwise", lambda d: [o.update(polygon=o["polygon"][::-1]) for o in d["objects"]])
    variant("closed-rings", lambda d: [o["polygon"].append(o["polygon"][0]) for o in d["objects"]])
    variant("overlap-at-start", lambda d: d["objects"][1].update(start=list(d["objects"][0]["start"])))
    variant("duplicate-id", lambda d: d["objects"][3].update(id=d["objects"][1]["id"]))
    variant("bow-tie", lambda d: d["objects"][0].update(polygon=[[-0.05, -0.05], [0.05, 0.05], [0.05, -0.05],
                                                                  [-0.05, 0.05]]))
    # a 0.05 mm square crumb: formats.md sets no minimum area
    variant("crumb", lambda d: d["objects"].append({"id": "crumb", "polygon": square(0.00005), "height": 0.001,
                                                    "primitive": "pick_place", "start": [0.01, 0.01, 0.0],
                                                    "goal": [0.01, 0.01, 0.0]}))
    return out


def main(argv):
    if len(argv) != 4:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    scene, base, out = json.loads(Path(argv[1]).read_text()), json.loads(Path(argv[2]).read_text()), Path(argv[3])
    (out / "scenes").mkdir(parents=True, exist_ok=True)
    (out / "plans").mkdir(parents=True, exist_ok=True)
    scenes = {scene["name"]: scene, "corridor": CORRIDOR, **example_scenes(scene)}
    plans = {**corridor_plans(), **example_plans(scene, base)}
    for name in example_scenes(scene):
        d = copy.deepcopy(base)
        d["scene"] = name
        d["x-expect"] = "case variant"
        plans[f"case-{name}"] = d
    for name, d in scenes.items():
        (out / "scenes" / f"{name}.json").write_text(json.dumps(d, indent=1))
    for name, d in plans.items():
        (out / "plans" / f"{name}.json").write_text(json.dumps(d, indent=1))
    print(f"wrote {len(scenes)} cases and {len(plans)} plans under {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
