"""``remp-robot plan SCENE --planner hbfs|pmmr -o PLAN``: plan a case, write ``remp-plan/1``."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from remp_robot.cli.common import check_planners, finish
from remp_robot.cli.main import app
from remp_robot.cli.options import Budget, ConfigFile, Json, Overrides, PlannerName, Seed, Verbose, Workers, setup
from remp_robot.cli.plan_status import PlanStatus, wanted
from remp_robot.geometry.plan_check import check_plan
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.model.files import ensure_file_target
from remp_robot.model.io import plan_from_dict, plan_to_dict, write_json
from remp_robot.planning.api import Mode, PlanOptions, plan_scene
from remp_robot.planning.lower_bound import dependency_graph


@app.command("plan")
def plan(
    scene_path: Path = typer.Argument(..., metavar="SCENE", help="remp-scene/1 case"),
    planner: PlannerName = typer.Option(PlannerName.hbfs, "--planner", "-p", help="the planner"),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="where to write the remp-plan/1 file"),
    seed: Seed = None,
    workers: Workers = None,
    budget: Budget = None,
    mode: Mode = typer.Option(Mode.RECEDING, "--mode", help="receding (one action per decision) or once"),
    max_actions: Optional[int] = typer.Option(None, "--max-actions", min=1,
                                             help="stop after this many actions (default: planning.max_actions)"),
    time_limit: Optional[float] = typer.Option(None, "--time-limit", min=0.001,
                                               help="bound on the whole plan in s (default: planning.time_limit_s)"),
    max_depth: Optional[int] = typer.Option(None, "--max-depth", min=1,
                                            help="PMMR tree depth D (default 2N+2; Table II: 3)"),
    no_base_reward: bool = typer.Option(False, "--no-base-reward", help="PMMR without R_b (Table II ablation)"),
    no_warm_start: bool = typer.Option(False, "--no-warm-start",
                                       help="PMMR as in the paper, without the HBFS or park-then-order seed"),
    config: ConfigFile = None,
    overrides: Overrides = [],
    draw: Optional[Path] = typer.Option(None, "--draw", help="also draw the case and the plan to this PNG"),
    as_json: Json = False,
    verbose: Verbose = 0,
):
    """Plan a rearrangement case and write the plan (remp-plan/1)."""
    check_planners([planner])
    flags = {f"pmmr.max_depth={max_depth}": max_depth is not None, "pmmr.base_reward=false": no_base_reward,
             "pmmr.warm_start=none": no_warm_start, "pmmr.ordered_start=false": no_warm_start}
    cfg = setup(verbose, config, overrides, *(flag for flag, given in flags.items() if given))
    scene = load_scene(scene_path)
    for target in (out, draw):  # refuse an unwritable output before planning, not after
        if target is not None:
            ensure_file_target(target)
    status = PlanStatus(scene.name, planner, dependency_graph(scene).lower_bound, wanted(as_json))
    opts = PlanOptions(seed=cfg.seed if seed is None else seed, workers=workers, budget_s=budget, mode=mode,
                       max_actions=max_actions, time_limit_s=time_limit, on_plan=status.found)
    with status:
        result = plan_scene(scene, planner, cfg, opts)
    doc = plan_to_dict(result)
    verdict = check_plan(scene, plan_from_dict(doc))  # the plan as written (rounded), not in memory
    if not verdict.valid:  # a planner bug, never expected: say so loudly and do not claim success
        raise RuntimeError(f"planner {planner} produced an invalid plan: {verdict.errors[0]}")
    if out is not None:
        write_json(out, doc)
    if draw is not None:
        from remp_robot.session.draw import plan_figure

        plan_figure(scene, result, draw)
    payload = {
        "solved": result.solved,
        "actions": result.n_actions,
        "plan_time_s": round(result.plan_time_s, 4),
        "robot_time_s": round(result.robot_time_s, 3),
        "planner": planner,
        "scene": scene.name,
        "plan": str(out) if out else None,
        "drawing": str(draw) if draw else None,
        "status": result.extra.get("status"),
    }
    human = (f"{scene.name}: {'solved' if result.solved else 'NOT solved'} with {result.n_actions} actions "
             f"in {result.plan_time_s:.2f} s (robot time {result.robot_time_s:.1f} s)"
             + (f" -> {out}" if out else ""))
    finish(payload, as_json, human, result.solved)
