"""Test planners in a module of their own, so that Ray workers and spawned runs can import them.

Each writes what it saw to ``$T_RUN_DIR`` (when set): the pids of its run and of what it
started, and the workers it was given, so that tests can check them from outside.
"""
from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np

from remp_robot.config import Config
from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.model.plan import Action, Plan
from remp_robot.model.scene import Primitive, Scene
from remp_robot.planning import api


def _note(name: str, **values) -> None:
    d = os.environ.get("T_RUN_DIR")
    if d:
        path = Path(d) / f"{name}.json"
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(values))
        tmp.replace(path)  # whole or not at all: the test polls for it


@api.register("tr-direct")
def direct(scene: Scene, cfg: Config, opts: api.PlanOptions) -> Plan:
    """Moves objects straight to their goals while that is valid; notes the workers it got."""
    _note(f"direct-{scene.name}-s{opts.seed}", workers=opts.workers, pid=os.getpid())
    model = CollisionModel(scene, Rules.formats())
    state = scene.start_state
    actions: list[Action] = []
    progress = True
    while progress:
        progress = False
        for i, o in enumerate(scene.objects):
            if model.at_goal(i, state[i]):
                continue
            path = np.array([state[i], o.goal])
            if o.primitive is Primitive.PICK_PLACE and model.pose_valid(state, i, o.goal):
                actions.append(Action(o.id, Primitive.PICK_PLACE, path))
            elif model.path_valid(state, i, path):
                actions.append(Action(o.id, Primitive.PUSH, path))
            else:
                continue
            state[i] = o.goal
            progress = True
    return Plan(scene.name, "tr-direct", bool(model.at_goal_mask(state).all()), actions, plan_time_s=0.01)


@api.register("tr-hold")
def hold(scene: Scene, cfg: Config, opts: api.PlanOptions) -> Plan:
    """Starts a worker of its own, notes both pids and its parent's, then plans for a minute."""
    worker = subprocess.Popen(["sleep", "60"])
    _note(f"hold-{scene.name}-s{opts.seed}", pid=os.getpid(), parent=os.getppid(), worker=worker.pid)
    time.sleep(60)
    return Plan(scene.name, "tr-hold", False, [])


@api.register("tr-leak")
def leak(scene: Scene, cfg: Config, opts: api.PlanOptions) -> Plan:
    """Answers at once but leaves a process running in its group (no wait, no kill)."""
    worker = subprocess.Popen(["sleep", "60"])
    _note(f"leak-{scene.name}-s{opts.seed}", worker=worker.pid)
    return Plan(scene.name, "tr-leak", False, [])


def parent_of(pid: int) -> int:
    """The parent pid of ``pid`` (from /proc)."""
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


def alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie is dead, awaiting its reaper)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


def wait_dead(pids, timeout_s: float = 5.0) -> list[int]:
    """Poll until every pid is dead or the bound passes; the pids still alive."""
    deadline = time.monotonic() + timeout_s
    while True:
        left = [p for p in pids if alive(p)]
        if not left or time.monotonic() >= deadline:
            return left
        time.sleep(0.05)


def wait_note(run_dir: Path, name: str, timeout_s: float) -> dict:
    """The note ``name`` once a planner has written it (bounded)."""
    path = Path(run_dir) / f"{name}.json"
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        if time.monotonic() >= deadline:
            raise AssertionError(f"no {path.name} within {timeout_s:g} s")
        time.sleep(0.05)
    return json.loads(path.read_text())
