"""``bench loop``: the whole percept-plan-act loop on benchmark cases, scored by the truth.

Per case and seed:

1. the open-loop plan of the case (same planner, same seed) in a bounded child, for its
   length;
2. a goal photo of the case's goal state (the sim's camera, as ``capture --state goal``);
3. the loop from that photo:

   * ``sim``: in a child of its own session, the sim cell at the case's start and the
     loop of ``run --backend sim`` on it; the truth is the sim's object poses after it;
   * ``emulated``: a fresh ``remp-robot emulate serve`` on a free loopback address, then
     ``remp-robot run --backend ur --config <its fragment> --yes``; the truth is
     ``remp-robot emulate state``.  Each in a session of its own (they stand for two
     machines), each with ``PR_SET_PDEATHSIG`` so none outlives the bench.

Every step has a bound (``--timeout`` for the loop); what overruns is killed and is a
``timeout`` row.  At goal means every object within the execution tolerance of its goal
in truth (5 mm, 3° by default).
"""
from __future__ import annotations

import contextlib
import json
import logging
import math
import random
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from remp_robot.bench.isolation import call_isolated
from remp_robot.procs import Child, die_with_parent, kill_all
from remp_robot.bench.rows import Status
from remp_robot.bench.sweep import Outcome, Task, crash_figures, failure, one_line
from remp_robot.config import Config

log = logging.getLogger(__name__)

CLI = [sys.executable, "-m", "remp_robot"]
EMULATOR_START_S = 180.0  # the emulator writes its config fragment once every port listens
STEP_S = 120.0  # a goal photo, a state query
PRINTED = ("printed", "thin_printed")  # sim appearances whose tops carry a print that tells a turn
# the emulator and the run stand for two machines: each in a session of its own, none outliving the bench
_OWN_SESSION: dict[str, Any] = {"stdin": subprocess.DEVNULL, "start_new_session": True,
                                "preexec_fn": die_with_parent}


@dataclass(frozen=True)
class LoopSpec:
    """What every run of one ``bench loop`` shares."""

    backend: str  # "sim" or "emulated"
    cfg: Config
    out: Path
    timeout_s: float = 900.0
    plan_timeout_s: float = 400.0
    config_files: tuple[str, ...] = ()  # passed on to the emulated run's commands
    overrides: tuple[str, ...] = ()
    record: bool = False
    emulator_rate_hz: int = 125  # `emulate serve --rate`: as the lab-path tests, a quarter of the CPU of 500 Hz
    #: an object whose outline a turn moves by at most this (Hausdorff), on a top with no
    #: print, is at goal when its footprint is, whichever way round (see ``truth_errors``);
    #: None: the execution's position tolerance (5 mm by default)
    turn_ambiguity_m: float | None = None


def settings(spec: LoopSpec) -> dict[str, Any]:
    return {"bench": "loop", "backend": spec.backend, "planner": spec.cfg.loop.planner,
            "appearance": spec.cfg.sim.appearance, "budget_s": spec.cfg.planning.budget_s,
            "timeout_s": spec.timeout_s, "position_tolerance_m": spec.cfg.execution.position_tolerance_m,
            "angle_tolerance_rad": spec.cfg.execution.angle_tolerance_rad,
            "turn_ambiguity_m": _turn_tolerance(spec.cfg, spec.turn_ambiguity_m),
            **({"emulator_rate_hz": spec.emulator_rate_hz} if spec.backend == "emulated" else {}),
            "config": spec.cfg.model_dump(mode="json")}


# ----------------------------------------------------------------------- in children
def open_loop_actions(scene, cfg: Config, seed: int) -> int | None:
    """The open-loop plan's length for the case (``None`` when it is not solved)."""
    from remp_robot.planning.api import PlanOptions, plan_scene

    plan = plan_scene(scene, cfg.loop.planner, cfg, PlanOptions(seed=seed))
    return plan.n_actions if plan.solved else None


def goal_photo(scene, cfg: Config, path: Path) -> Path:
    """The goal photo of a case: one look at its goal state in the sim (``capture --state goal``)."""
    from remp_robot.backends.cell import make_cell
    from remp_robot.loop.observe import capture_view
    from remp_robot.perception.goal_photo import write_goal_photo

    with make_cell("sim", cfg, scene=scene, state=scene.goal_state, seed=cfg.seed + 1) as cell:
        _, seen = capture_view(cell, cfg)
        return write_goal_photo(seen.view, path, cell.table.width_m, cell.table.depth_m)


def _turn_tolerance(cfg: Config, turn_ambiguity_m: float | None) -> float:
    """How far a turn may move an outline for the turned goal to count: by default the
    position tolerance, so that the goal's footprint so turned lies within it everywhere
    (perception's own tie, ``FLIP_TIE_PX``, is a mean over the outline: a near-rectangle
    it cannot tell from its half turn moves its corners by 3-4 mm)."""
    return cfg.execution.position_tolerance_m if turn_ambiguity_m is None else float(turn_ambiguity_m)


def truth_errors(scene, state, cfg: Config, turn_ambiguity_m: float | None = None
                 ) -> tuple[dict[str, tuple[float, float]], list[str]]:
    """Each object's true error against its goal (exact symmetries folded).  With tops that
    carry no print (``sim.appearance`` not printed), an object whose outline a turn leaves
    within ``turn_ambiguity_m`` of itself is measured against its goal footprint so turned
    too: no camera can tell which way round it lies, so the goal's footprint is what a run
    can reach (:func:`~remp_robot.geometry.pose_error.goal_errors_up_to_turns`).  Returns
    the errors and the ids measured so."""
    from remp_robot.geometry.pose_error import goal_errors, goal_errors_up_to_turns

    state = np.asarray(state, float)
    if cfg.sim.appearance in PRINTED:
        errors, turned = goal_errors(scene, state), []
    else:
        errors, turned = goal_errors_up_to_turns(scene, state, _turn_tolerance(cfg, turn_ambiguity_m))
    return {k: (e.position_m, e.angle_rad) for k, e in errors.items()}, turned


def loop_in_sim(scene, cfg: Config, seed: int, photo: Path, session: Path | None,
                turn_ambiguity_m: float | None = None) -> dict[str, Any]:
    """The loop of ``run --backend sim`` from ``photo``; the loop's result and the sim's truth."""
    from remp_robot.backends.cell import make_cell
    from remp_robot.loop.observe import run_on_cell
    from remp_robot.perception.goal_photo import read_goal_photo

    view, _, _ = read_goal_photo(photo)
    recorder = None
    with make_cell("sim", cfg, scene=scene, seed=seed) as cell:
        if session is not None:
            from remp_robot.session.recorder import SessionRecorder

            recorder = SessionRecorder(session, cfg, name=scene.name, goal_view=view, goal_photo=photo,
                                       workspace=cell.table.workspace, declared=scene, seed=seed,
                                       color_format=cfg.loop.record_color, meta={"backend": "sim"})
        result = run_on_cell(cell, cfg, view, declared=scene, name=scene.name, seed=seed, recorder=recorder)
        truth, turned = truth_errors(scene, cell.world.state(), cfg, turn_ambiguity_m)
    reports = [s.report for s in result.steps if s.report is not None]
    return {"truth": truth, "turned": turned,
            "loop_says_at_goal": result.at_goal, "actions": result.actions, "replans": result.replans,
            "failed_actions": sum(not r.ok for r in reports),
            "robot_time_s": sum(r.robot_time_s for r in reports), "stopped": result.stopped,
            "timings_s": result.timings()}


def loop_times(timings: dict[str, float] | None) -> dict[str, float]:
    """The loop's own times as row figures (``LoopResult.timings`` or ``run --json``'s ``timings_s``)."""
    t = timings or {}
    return {f"{k}_s": t[k] for k in ("look", "plan", "first_plan", "replan_max") if k in t}


# ----------------------------------------------------------------------- one run
def run(task: Task, spec: LoopSpec) -> Outcome:
    """One closed-loop run of ``task``; never raises (a failure is the row's outcome)."""
    t0 = time.monotonic()
    case, cfg = task.case, spec.cfg.model_copy(update={"seed": task.seed})
    figures: dict[str, Any] = crash_figures("loop", task)
    res = call_isolated(open_loop_actions, (case.scene, cfg, task.seed), spec.plan_timeout_s, task.start)
    bad = failure(res, spec.plan_timeout_s)
    if bad is None:
        figures["open_loop_actions"] = res.message[1]
    else:
        log.warning("%s: no open-loop plan (%s)", case.name, bad[1])
    folder = spec.out / "runs" / f"{case.name}.s{task.seed}"
    folder.mkdir(parents=True, exist_ok=True)
    try:
        if spec.backend == "sim":
            return _sim(task, spec, cfg, folder, figures, t0)
        return _emulated(task, spec, folder, figures, t0)
    except Exception as e:  # noqa: BLE001 - every failure is a row
        log.exception("%s seed %d", case.name, task.seed)
        figures["wall_s"] = round(time.monotonic() - t0, 2)
        return Outcome(Status.CRASHED, figures, one_line(f"{type(e).__name__}: {e}"))


def _sim(task: Task, spec: LoopSpec, cfg: Config, folder: Path, figures: dict, t0: float) -> Outcome:
    photo = folder / "goal.png"
    res = call_isolated(goal_photo, (task.case.scene, cfg, photo), STEP_S, task.start)
    if bad := failure(res, STEP_S):
        figures["wall_s"] = round(time.monotonic() - t0, 2)
        return Outcome(bad[0], figures, "goal photo: " + bad[1])
    session = folder / "session" if spec.record else None
    res = call_isolated(loop_in_sim, (task.case.scene, cfg, task.seed, photo, session, spec.turn_ambiguity_m),
                        spec.timeout_s, task.start)
    figures["wall_s"] = round(time.monotonic() - t0, 2)
    if bad := failure(res, spec.timeout_s):
        return Outcome(bad[0], figures, "loop: " + bad[1])
    got = res.message[1]
    if res.left_behind:
        return Outcome(Status.CRASHED, figures, f"left {res.left_behind} behind")
    figures.update({k: got[k] for k in ("loop_says_at_goal", "actions", "replans", "failed_actions", "stopped")})
    figures["robot_time_s"] = round(got["robot_time_s"], 2)
    figures.update(loop_times(got["timings_s"]))
    figures["turned"] = ",".join(got["turned"])
    return _judge(figures, got["truth"], spec.cfg, got["stopped"])


def _judge(figures: dict, truth: dict[str, tuple[float, float]], cfg: Config, stopped: str) -> Outcome:
    tol_m, tol_rad = cfg.execution.position_tolerance_m, cfg.execution.angle_tolerance_rad
    if not truth:
        return Outcome(Status.CRASHED, figures, "no truth came back")
    worst = max(truth, key=lambda k: truth[k][0] / tol_m + truth[k][1] / tol_rad)
    at_goal = all(p <= tol_m and a <= tol_rad for p, a in truth.values())
    figures.update(at_goal=at_goal, worst_object=worst,
                   worst_position_error_m=round(max(p for p, _ in truth.values()), 6),
                   worst_angle_error_rad=round(max(a for _, a in truth.values()), 6))
    if at_goal:
        return Outcome(Status.SOLVED, figures)
    p, a = truth[worst]
    why = f"{worst} {1e3 * p:.1f} mm / {math.degrees(a):.1f}° from its goal in truth"
    return Outcome(Status.UNSOLVED, figures, why + (f"; the loop stopped: {one_line(stopped)}" if stopped else ""))


# ----------------------------------------------------------------------- emulated
def free_loopback_host(tries: int = 50) -> str:
    """A loopback address (not 127.0.0.1) where nothing listens on the emulator's main ports."""
    rng = random.Random()
    for _ in range(tries):
        host = f"127.{rng.randint(64, 250)}.{rng.randint(0, 255)}.{rng.randint(2, 250)}"
        if not any(_listening(host, port) for port in (30004, 29999, 5020, 50010)):
            return host
    raise RuntimeError(f"no free loopback address in {tries} tries")


def _listening(host: str, port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex((host, port)) == 0


def _cli(args: list[str], spec: LoopSpec) -> list[str]:
    extra = [a for f in spec.config_files for a in ("--config", f)] + [a for o in spec.overrides for a in ("--set", o)]
    return CLI + args + extra


def _stop(proc: subprocess.Popen, grace_s: float = 10.0) -> None:
    """SIGTERM, up to ``grace_s`` to end, then SIGKILL to its whole session (whatever it started)."""
    if proc.poll() is None:
        proc.terminate()
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(grace_s)
    kill_all(proc.pid)
    if not Child(proc).wait(5.0):
        log.error("pid %d did not end after SIGKILL", proc.pid)


def _emulated(task: Task, spec: LoopSpec, folder: Path, figures: dict, t0: float) -> Outcome:
    case, host, frag = task.case, free_loopback_host(), folder / "emulator.yaml"
    frag.unlink(missing_ok=True)

    def end(status: Status, why: str) -> Outcome:
        figures["wall_s"] = round(time.monotonic() - t0, 2)
        return Outcome(status, figures, why)

    with open(folder / "emulator.log", "wb") as elog:
        emu = subprocess.Popen(_cli(["emulate", "serve", "--host", host, "--scene", str(case.path), "--config-out",
                                     str(frag), "--seed", str(task.seed), "--rate", str(spec.emulator_rate_hz)], spec),
                               stdout=elog, stderr=subprocess.STDOUT, **_OWN_SESSION)
        try:
            deadline = time.monotonic() + EMULATOR_START_S
            while not frag.exists() and emu.poll() is None and time.monotonic() < deadline:
                time.sleep(0.2)
            if not frag.exists():
                tail = (folder / "emulator.log").read_text(errors="replace")[-300:]
                return end(Status.CRASHED, one_line(f"the emulator did not start at {host}: {tail}"))
            photo = folder / "goal.png"
            cap = _bounded(_cli(["capture", "--backend", "sim", "--scene", str(case.path), "--state", "goal",
                                 "--out", str(photo)], spec), STEP_S, folder / "capture.log")
            if cap is None or cap.returncode != 0:
                return end(Status.CRASHED, "goal photo: capture " + ("timed out" if cap is None
                                                                     else f"exit {cap.returncode}"))
            record = ["--record", str(folder / "session")] if spec.record else ["--no-record"]
            r = _bounded(_cli(["run", "--backend", "ur", "--config", str(frag), "--goal", str(photo), "--yes",
                               "--scene", str(case.path), "--json", "--seed", str(task.seed), "--planner",
                               spec.cfg.loop.planner, *record], spec), spec.timeout_s, folder / "run.log", capture=True)
            st = _bounded(CLI + ["emulate", "state", "--host", host, "--json"], STEP_S, folder / "state.log",
                          capture=True)
            figures["wall_s"] = round(time.monotonic() - t0, 2)
        finally:
            _stop(emu)
    result: dict[str, Any] = {}
    if r is not None and r.stdout.strip().startswith("{"):
        with contextlib.suppress(ValueError):
            result = json.loads(r.stdout)
    figures.update(loop_says_at_goal=result.get("success"), actions=result.get("actions"),
                   replans=result.get("replans"), stopped=one_line(result.get("stopped") or ""),
                   **loop_times(result.get("timings_s")))
    if r is None:
        status, why = Status.TIMEOUT, f"run killed after {spec.timeout_s:g} s"
    elif not result:
        status, why = Status.CRASHED, f"run exit {r.returncode} without a result"
    else:
        status, why = None, ""
    if st is None or st.returncode != 0:
        return Outcome(status or Status.CRASHED, figures, why or "emulate state gave no answer")
    doc = json.loads(st.stdout)
    state = doc.get("state", doc)  # `emulate state --json` prints the state itself
    (folder / "emulator_state.json").write_text(json.dumps(state, indent=1), encoding="utf-8")
    objects = state.get("objects", {})
    if objects and all("pose" in v for v in objects.values()) and set(objects) == set(case.scene.ids):
        truth, turned = truth_errors(case.scene, [objects[i]["pose"] for i in case.scene.ids], spec.cfg,
                                     spec.turn_ambiguity_m)
        figures["turned"] = ",".join(turned)
    else:  # an emulator that gives only the errors: as it measured them
        truth = {k: (v["position_error_m"], v["angle_error_rad"]) for k, v in objects.items()}
    out = _judge(figures, truth, spec.cfg, result.get("stopped") or "")
    if status is not None:
        out.status, out.error = status, why + (f"; {out.error}" if out.error else "")
    return out


def _bounded(cmd: list[str], timeout_s: float, log_path: Path, capture: bool = False):
    """``cmd`` in a session of its own, its stderr to ``log_path``; ``None`` when killed at ``timeout_s``."""
    with open(log_path, "wb") as err:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE if capture else err, stderr=err, **_OWN_SESSION)
        try:
            out, _ = proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            _stop(proc)
            return None
        finally:
            if proc.poll() is None:
                _stop(proc)
    return subprocess.CompletedProcess(cmd, proc.returncode, out.decode() if capture and out else "", "")

