"""``remp-robot sim SCENE (--plan PLAN | --planner P)``: execute in the PyBullet cell."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import typer

from remp_robot.cli.common import check_planners, fail_input, finish, stderr
from remp_robot.cli.main import app
from remp_robot.cli.options import (Budget, CellName, ConfigFile, Json, Live, Overrides, Planner, Seed, Verbose, Workers,
                                    setup)
from remp_robot.geometry.plan_check import check_plan
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.model.files import ensure_file_target
from remp_robot.model.io import read_plan, write_json
from remp_robot.planning.api import Mode, PlanOptions


@app.command("sim")
def sim(
    scene_path: Path = typer.Argument(..., metavar="SCENE", help="remp-scene/1 case"),
    plan_path: Optional[Path] = typer.Option(None, "--plan", help="execute this remp-plan/1 file"),
    planner: Planner = None,
    gui: bool = typer.Option(False, "--gui", help="open a PyBullet window (needs a display)"),
    seed: Seed = None,
    workers: Workers = None,
    budget: Budget = None,
    mode: Mode = typer.Option(Mode.RECEDING, "--mode"),
    report: Optional[Path] = typer.Option(None, "--report", help="write the full run report (JSON) here"),
    live: Live = None,
    cell: CellName = None,
    config: ConfigFile = None,
    overrides: Overrides = [],
    as_json: Json = False,
    verbose: Verbose = 0,
):
    """Execute a plan in the simulated cell, or plan and execute re-reading the true state."""
    from remp_robot.loop.truth import execute_plan, plan_and_execute

    if (plan_path is None) == (planner is None):
        fail_input("give exactly one of --plan PLAN or --planner hbfs|pmmr")
    cfg = setup(verbose, config, overrides, cell=cell)
    scene = load_scene(scene_path)
    if report is not None:  # refuse an unwritable report before the run, not after it
        ensure_file_target(report)

    def show(done) -> None:
        r = done.report
        stderr.print(f"  action {r.index}: {r.object_id} {r.primitive:<10} {r.status.value:<10} "
                     f"{r.robot_time_s:6.2f} s  error {done.final_error.position_m * 1e3:5.2f} mm "
                     f"{math.degrees(done.final_error.angle_rad):5.2f} deg  {r.message}")

    from remp_robot.cli.loop_cmds import announce_live
    from remp_robot.session.feed import live_feed

    plan = None
    if plan_path is not None:
        plan = read_plan(plan_path)
        verdict = check_plan(scene, plan)
        if not verdict.valid:
            fail_input(f"{plan_path}: not a valid plan for {scene_path}: {verdict.errors[0]}")
    else:
        check_planners([planner])
    with live_feed(live, "remp-robot sim", announce_live(as_json)) as feed:
        view = None
        if live is not None:
            from remp_robot.session.truthview import TruthView

            view = TruthView(feed, scene, cfg, plan)

        def progress(done) -> None:
            if not as_json:
                show(done)
            if view is not None:
                view.on_action(done)

        watch = view.watch if view is not None else None
        if plan is not None:
            run = execute_plan(scene, plan, cfg, gui=gui, progress=progress, watch=watch)
        else:
            opts = PlanOptions(seed=cfg.seed if seed is None else seed, workers=workers, budget_s=budget, mode=mode)
            run = plan_and_execute(scene, planner, cfg, opts, gui=gui, progress=progress, watch=watch,
                                   on_phase=view.on_phase if view is not None else None)
    doc = run.to_dict()
    if report is not None:
        write_json(report, doc)
    payload = {k: v for k, v in doc.items() if k != "action_reports"}
    worst = max(run.errors.values(), key=lambda e: e.position_m, default=None)
    human = (f"{scene.name}: {'SUCCESS' if run.success else 'FAILED'}: {len(run.actions)} actions, "
             f"robot time {run.robot_time_s:.1f} s (simulated)"
             + (f", worst error {worst.position_m * 1e3:.2f} mm" if worst else "")
             + (f"; {run.stopped}" if run.stopped else ""))
    finish(payload, as_json, human, run.success)
