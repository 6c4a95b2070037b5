"""``capture``, ``run`` and ``demo``: the goal photo and the percept-plan-act loop."""
from __future__ import annotations

import contextlib
import json
import logging
import tempfile
from importlib import resources
from pathlib import Path
from typing import Annotated, Optional

import typer

from remp_robot.cli.common import EXIT_FAILED, check_planners, emit, fail_input, finish, log_to_file, stderr
from remp_robot.cli.main import app
from remp_robot.cli.options import (Backend, BackendOpt, Budget, CellName, ConfigFile, Json, Live, Overrides,
                                    Planner, PushRule, RobotIp, Scene, Seed, Segmenter, State, Verbose, Workers, Yes,
                                    setup_loaded)
from remp_robot.config import Config
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.session.resume import RESUME_HELP

log = logging.getLogger(__name__)
RUN_LOG = "run.log"   # in a session's folder: the run's log at info (the drivers' words, ur-rtde's console output)
NoRecord = Annotated[bool, typer.Option("--no-record", help="do not record a session")]


def _case(scene_path: Optional[Path]):
    if scene_path is None:
        fail_input("--backend sim needs --scene SCENE (the case that sets the simulated table)")
    return load_scene(scene_path)


def capture_goal(cell, cfg: Config, out: Path, frame_dir: Optional[Path] = None) -> Path:
    """One look on a cell (survey, grab, perceive), written as a goal photo."""
    from remp_robot.loop.observe import capture_view
    from remp_robot.model.frame import write_frame
    from remp_robot.perception.goal_photo import write_goal_photo

    with cell:
        frame, seen = capture_view(cell, cfg)
    if frame_dir is not None:
        write_frame(frame, frame_dir)
    return write_goal_photo(seen.view, out, cell.table.width_m, cell.table.depth_m)


def _sim_at(scene, cfg: Config, state: State):
    from remp_robot.backends.cell import make_cell

    return make_cell("sim", cfg, scene=scene, state=scene.goal_state if state is State.goal else None,
                     seed=cfg.seed + 1)


@app.command("capture")
def capture(
    backend: BackendOpt = Backend.sim,
    scene_path: Scene = None,
    state: State = typer.Option(State.start, "--state", help="sim: the case's start or goal"),
    out: Path = typer.Option(..., "--out", help="goal photo PNG to write (height map beside it)"),
    frame_dir: Optional[Path] = typer.Option(None, "--frame", help="also save the raw remp-frame/1 here"),
    robot_ip: RobotIp = None,
    yes: Yes = False,
    cell: CellName = None,
    config: ConfigFile = None,
    overrides: Overrides = [],
    as_json: Json = False,
    verbose: Verbose = 0,
):
    """Write the top-down colour view of the table with its scale (a goal photo)."""
    from remp_robot.cli.cell import confirm_motion, open_cell, profile_lines
    from remp_robot.model.files import ensure_dir, ensure_file_target

    loaded = setup_loaded(verbose, config, overrides, cell=cell)
    cfg = loaded.config
    ensure_file_target(out)  # an output that cannot be written: exit 2 before the camera moves
    if frame_dir is not None:
        ensure_dir(frame_dir)
    if backend is Backend.ur:
        cell = open_cell("ur", cfg, host=robot_ip)
        try:
            confirm_motion(cell, cfg, "move the camera over the table for a goal photo", yes, profile_lines(loaded))
        except BaseException:
            cell.disconnect()
            raise
    else:
        cell = _sim_at(_case(scene_path), cfg, state)
    path = capture_goal(cell, cfg, out, frame_dir)
    finish({"path": str(path)}, as_json, f"goal photo -> {path}")


def _progress(quiet: bool, cfg: Config, recorder=None):
    """The step line on stderr (not with --json); every line also goes to the session's ``/log``."""
    tol = (cfg.execution.position_tolerance_m, cfg.execution.angle_tolerance_rad)

    planned = {"at": 0, "n": None}  # the last plan: the step it was made at, its length

    def show(step) -> None:
        n_ok = sum(e.within(*tol) for e in step.errors.values())
        if step.plan is not None:
            planned.update(at=step.index, n=step.plan.n_actions)
        total = f"/≈{planned['at'] + planned['n']}" if planned["n"] is not None else ""
        line = f"step {step.index}{total}: {len(step.perceived.objects)} seen, {n_ok}/{len(step.errors)} at goal"
        if step.plan is not None:
            line += (f", planned {step.plan.n_actions} actions in {step.timings_s.get('plan_s', 0):.1f} s "
                     f"wall time")
        if step.report is not None:
            r = step.report
            line += (f", {r.object_id} {r.primitive} -> {r.status.value} (robot time {r.robot_time_s:.1f} s, "
                     f"wall time {step.timings_s.get('act_s', 0):.1f} s)")
        if recorder is not None:
            recorder.print_line(line)
        if not quiet:
            stderr.print(line)

    return None if quiet and recorder is None else show


def announce_live(quiet: bool):
    """What a command says when its live view starts (on stderr, also with --json)."""
    def say(url: str, loopback: bool) -> None:
        stderr.print(f"live view: {url} (Foxglove: Open connection > Foxglove WebSocket; layout "
                     f"remp_robot/data/foxglove-layout.json)")
        if not loopback:
            stderr.print(f"warning: the live view listens on {url}, not only on this machine: anyone who can "
                         f"reach it sees the camera and the cell (it carries no control)")
    return say


def run_loop(goal: Path, backend: Backend, scene_path: Optional[Path], cfg: Config, quiet: bool, seed: int,
             robot_ip: Optional[str] = None, dry_run: bool = False, yes: bool = False,
             record: Optional[Path] = None, no_record: bool = False, meta: Optional[dict] = None,
             feed=None, about: tuple[str, ...] | list[str] = ()):
    """Open the cell, confirm, run the loop; returns ``(result, session folder or None)``.
    Records a session unless ``no_record`` (to ``record``, else under ``loop.record_dir``).
    Ctrl-C / SIGTERM / SIGHUP: the arm stopped, the session closed, exit 1.  ``feed``: the
    live view's :class:`~remp_robot.session.feed.SessionFeed` (the session goes to it too;
    with ``no_record`` only to it)."""
    from remp_robot.backends.cell import Table
    from remp_robot.backends.interfaces import BackendError
    from remp_robot.cli.cell import confirm_motion, open_cell
    from remp_robot.loop.observe import run_on_cell
    from remp_robot.loop.signals import stopped_by
    from remp_robot.perception.goal_photo import read_goal_photo

    view, width, depth = read_goal_photo(goal)
    Table.from_config(cfg).check(width, depth, f"the goal photo {goal}")
    declared = _case(scene_path) if backend is Backend.sim else (load_scene(scene_path) if scene_path else None)
    name = declared.name if declared else "run"
    cell = open_cell(backend.value, cfg, dry_run=dry_run, scene=declared, seed=seed, host=robot_ip)
    recorder = None
    try:
        if declared is None and cfg.loop.push_rule == "scene":  # refused before the arm moves, not after a look
            fail_input("loop.push_rule=scene needs a case file (--scene): set loop.push_rule (size, height, none "
                       "or all) in the cell profile's cell.yaml, or pass --push-rule")
        if backend is Backend.ur and not dry_run:
            confirm_motion(cell, cfg, f"run the loop towards {goal} (planner {cfg.loop.planner}, push rule "
                                      f"{cfg.loop.push_rule}, at most {cfg.planning.max_actions} actions)", yes, about)
        elif not quiet:
            for line in about:
                stderr.print(line, markup=False, highlight=False, soft_wrap=True)
        if not no_record or feed is not None:
            from remp_robot.session.recorder import SessionRecorder, session_dir

            folder = None if no_record else record or session_dir(cfg.loop.record_dir, name)
            recorder = SessionRecorder(folder, cfg, name=name,
                                       goal_view=view, goal_photo=goal, workspace=cell.table.workspace,
                                       declared=declared, seed=seed, color_format=cfg.loop.record_color,
                                       meta={"backend": backend.value, "dry_run": dry_run, **(meta or {})}, feed=feed)
        try:
            with log_to_file(recorder.dir / RUN_LOG) if recorder and recorder.dir else contextlib.nullcontext():
                result = run_on_cell(cell, cfg, view, declared=declared, name=name, seed=seed, recorder=recorder,
                                     progress=_progress(quiet, cfg, recorder))
                if result.stopped:
                    log.info("the run ended: %s", result.stopped)
        except KeyboardInterrupt as e:
            from remp_robot.cli.stops import interrupt_notice

            why = f"stopped by {stopped_by(e)}: the arm was stopped where it was; the vacuum was left as it was"
            folder = recorder.dir if recorder else None
            note = interrupt_notice(stopped_by(e), folder, yes)
            stderr.print(note.text(), markup=False, highlight=False, soft_wrap=True)
            if quiet:  # --json: one object on stdout, as for every run that ends with exit 1
                emit({"success": False, "actions": recorder.actions if recorder else None, "objects": {},
                      "stopped": why, "stop": note.to_json(), "session": str(folder) if folder else None}, True)
            raise typer.Exit(EXIT_FAILED)
        except BackendError as e:  # a part failed outside a move (the camera): a notice, not a traceback
            from remp_robot.cli.stops import error_notice

            folder = recorder.dir if recorder else None
            note = error_notice(str(e), folder, yes)
            stderr.print(note.text(), markup=False, highlight=False, soft_wrap=True)
            if quiet:
                emit({"success": False, "actions": recorder.actions if recorder else None, "objects": {},
                      "stopped": str(e), "stop": note.to_json(), "session": str(folder) if folder else None},
                     True)
            raise typer.Exit(EXIT_FAILED)
        return result, (recorder.dir if recorder else None)
    finally:
        folder = recorder.dir if recorder is not None else None
        with log_to_file(folder / RUN_LOG) if folder else contextlib.nullcontext():  # the drivers' last words
            cell.disconnect()


def rerun_command(argv: list[str]) -> str:
    """This command line again, without ``--record DIR`` (a new run records a new session)."""
    import shlex

    out, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg == "--record":
            skip = True
        elif not arg.startswith("--record="):
            out.append(arg)
    return "remp-robot " + shlex.join(out)


def _finish(result, session: Optional[Path], as_json: bool, dry_run: bool = False, yes: bool = False,
            rerun: Optional[str] = None, feed=None) -> None:
    from remp_robot.cli.stops import notice

    payload = {**result.to_json(), "session": str(session) if session else None}
    server = feed.server if feed is not None else None
    if server is not None:
        payload["live"], payload["live_loopback"] = server.url, server.address.loopback
    live_line = ("" if server is None else f"\nlive view: {server.url}" +
                 ("" if server.address.loopback else " (NOT loopback: reachable from other machines)"))
    if dry_run:
        payload["dry_run_commands"] = result.dry_run_commands
        finish(payload, as_json, "\n".join(json.dumps(c) for c in result.dry_run_commands) + f"\n{result.stopped}",
               bool(result.dry_run_commands))
    worst = max((e.position_m for e in result.final_errors().values()), default=0.0)
    note = None if result.success else notice(result, session, yes, rerun)
    payload["stop"] = note.to_json() if note else None
    human = (f"{'SUCCESS' if result.success else 'FAILED'}: {result.actions} actions, worst object error "
             f"{worst * 1e3:.1f} mm" + (f"; {result.stopped}" if result.stopped and note is None else "")
             + (f"\nsession: {session}" if session else "") + live_line + (f"\n{note.text()}" if note else ""))
    finish(payload, as_json, human, result.success)


def _loop_cfg(verbose, config, overrides, planner=None, budget=None, segmenter=None, push_rule=None,
              workers=None, cell=None) -> Config:
    return _loop_loaded(verbose, config, overrides, planner, budget, segmenter, push_rule, workers, cell).config


def _loop_loaded(verbose, config, overrides, planner=None, budget=None, segmenter=None, push_rule=None,
                 workers=None, cell=None):
    keys = {"loop.planner": planner, "planning.budget_s": budget, "perception.segmenter": segmenter,
            "loop.push_rule": push_rule, "planning.workers": workers}
    loaded = setup_loaded(verbose, config, overrides, *(f"{k}={_value(v)}" for k, v in keys.items() if v is not None),
                          cell=cell)
    cfg = loaded.config
    check_planners([cfg.loop.planner])  # exit 2 before the cell is opened, not a traceback after it moved
    from remp_robot.perception.segment import segmenter_names

    if cfg.perception.segmenter not in segmenter_names():  # else refused only after the first look
        fail_input(f"unknown segmenter {cfg.perception.segmenter!r} (known: {', '.join(segmenter_names())})")
    return loaded


def _value(v):
    """An option's value as ``--set`` text (a choice's name, not ``Enum.member``)."""
    return getattr(v, "value", v)


@app.command("run")
def run(
    goal: Optional[Path] = typer.Option(None, "--goal", help="goal photo (from `capture`); not with --resume"),
    backend: BackendOpt = Backend.sim,
    scene_path: Scene = None,
    planner: Planner = None,
    budget: Budget = None,
    segmenter: Segmenter = None,
    push_rule: PushRule = None,
    workers: Workers = None,
    seed: Seed = None,
    robot_ip: RobotIp = None,
    dry_run: bool = typer.Option(False, "--dry-run", help="look once from where the arm is, plan, and print every "
                                                          "command without moving anything"),
    yes: Yes = False,
    record: Optional[Path] = typer.Option(None, "--record", help="record the session into this folder "
                                                                "(default: a new folder under loop.record_dir)"),
    no_record: NoRecord = False,
    resume: Optional[Path] = typer.Option(None, "--resume", metavar="SESSION", help=RESUME_HELP),
    live: Live = None,
    cell: CellName = None,
    config: ConfigFile = None,
    overrides: Overrides = [],
    as_json: Json = False,
    verbose: Verbose = 0,
):
    """The percept-plan-act loop: rearrange the table until it matches the goal photo."""
    if record is not None and no_record:
        fail_input("--record DIR and --no-record: choose one")
    resumed = None
    if resume is not None:   # the session's goal, config, case, backend and seed (session/resume.py)
        from remp_robot.session.resume import resume_inputs

        resumed = resume_inputs(resume, goal=goal, config=config, scene=scene_path, record=record,
                                no_record=no_record)
        if record is not None and record.resolve() == resumed.session.resolve():  # it would be overwritten
            fail_input(f"--record {record}: that is the session being resumed, which is left as it was; give "
                       f"another folder, or none for {resumed.session.name}-resume beside it")
        goal, config, scene_path, record = resumed.goal, resumed.config, resumed.scene, resumed.record
        backend, seed = Backend(resumed.backend), resumed.seed if seed is None else seed
    elif goal is None:
        fail_input("missing --goal PNG (or --resume SESSION)")
    loaded = _loop_loaded(verbose, config, overrides, planner, budget, segmenter, push_rule, workers, cell)
    if resumed is not None:  # its config file is a temporary copy of the session's
        loaded = loaded.relabel(str(resumed.config), f"the session {resumed.session}")
    import sys

    from remp_robot.cli.cell import profile_lines
    from remp_robot.session.feed import live_feed

    cfg = loaded.config
    with live_feed(live, "remp-robot run", announce_live(as_json)) as feed:
        result, session = run_loop(goal, backend, scene_path, cfg, as_json, cfg.seed if seed is None else seed,
                                   robot_ip, dry_run, yes, record, no_record, resumed.meta if resumed else None,
                                   feed=feed if live is not None else None, about=profile_lines(loaded))
        _finish(result, session, as_json, dry_run, yes, None if resumed else rerun_command(sys.argv[1:]), feed)


DEMO_CASE = "scene-demo.json"


@app.command("demo")
def demo(
    planner: Planner = None,
    budget: Budget = None,
    no_record: NoRecord = False,
    live: Live = None,
    cell: CellName = None,
    config: ConfigFile = None,
    overrides: Overrides = [],
    as_json: Json = False,
    verbose: Verbose = 0,
):
    """The whole loop on a bundled case in the sim, headless: capture the goal, then run."""
    cfg = _loop_cfg(verbose, config, overrides, planner, budget, cell=cell)
    case = resources.files("remp_robot") / "data" / DEMO_CASE
    with resources.as_file(case) as scene_path, tempfile.TemporaryDirectory(prefix="remp-demo-") as tmp:
        goal = capture_goal(_sim_at(load_scene(scene_path), cfg, State.goal), cfg, Path(tmp) / "goal.png")
        if not as_json:
            stderr.print(f"demo: case {DEMO_CASE}, goal photo captured from its goal state")
        from remp_robot.session.feed import live_feed

        with live_feed(live, "remp-robot demo", announce_live(as_json)) as feed:
            result, session = run_loop(goal, Backend.sim, Path(scene_path), cfg, as_json, cfg.seed,
                                       no_record=no_record, feed=feed if live is not None else None)
            _finish(result, session, as_json, feed=feed)
