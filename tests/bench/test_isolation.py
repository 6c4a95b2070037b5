"""A run's process: killed whole at its bound, dies with its supervisor, and what it leaves behind is found."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from remp_robot import procs
from remp_robot.bench.isolation import call_spawned
from remp_robot.bench.runner import BenchOptions, Status, collect_cases, run_one
from remp_robot.config import Config
from remp_robot.model.io import scene_to_dict, write_json
from remp_robot.model.scene import ObjectSpec, Primitive, Scene, Workspace
from remp_robot.planning import api
from remp_robot.planning.api import PlanOptions
from tests.bench.planners import alive, wait_dead, wait_note

ROOT = Path(__file__).resolve().parents[2]
SQUARE = np.array([[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]])


def chain_scene() -> Scene:
    moves = (((0.2, 0.2), (0.4, 0.2)), ((0.4, 0.2), (0.6, 0.2)))
    objs = tuple(ObjectSpec(f"o{k}", SQUARE, 0.04, Primitive.PICK_PLACE, np.array([*s, 0.0]), np.array([*g, 0.0]))
                 for k, (s, g) in enumerate(moves))
    return Scene("chain", Workspace(0.78, 0.52), objs)


@pytest.fixture(autouse=True)
def _only_test_planners(monkeypatch):
    monkeypatch.setattr(api, "_load_builtin", lambda: None)


@pytest.fixture
def run_dir(tmp_path, monkeypatch) -> Path:
    d = tmp_path / "notes"
    d.mkdir()
    monkeypatch.setenv("T_RUN_DIR", str(d))
    return d


def test_a_process_left_behind_fails_the_run_and_is_killed(tmp_path, run_dir):
    case_file = tmp_path / "chain.json"
    write_json(case_file, scene_to_dict(chain_scene()))
    case = collect_cases([case_file])[0]
    row = run_one(case, "tr-leak", 0, 0, Config(), BenchOptions(("tr-leak",), hard_limit_s=30), tmp_path / "out")
    assert row.status == Status.CRASHED.value and not row.solved
    assert row.error.startswith("left 1 process (") and "sleep" in row.error
    assert row.valid is True  # the plan itself came back and was checked
    assert wait_dead([wait_note(run_dir, "leak-chain-s0", 1)["worker"]]) == []


def test_a_clean_run_leaves_nothing(tmp_path, run_dir):
    case_file = tmp_path / "chain.json"
    write_json(case_file, scene_to_dict(chain_scene()))
    row = run_one(collect_cases([case_file])[0], "tr-direct", 0, 0, Config(), BenchOptions(("tr-direct",)),
                  tmp_path / "out")
    assert row.status == Status.SOLVED.value and row.error == ""


def test_spawned_run_answers_and_imports_its_planner(run_dir):
    res = call_spawned(chain_scene(), "tr-direct", "tests.bench.planners", Config(), PlanOptions(seed=3, workers=2),
                       30.0)
    assert res.message is not None and res.message[0] == "ok", res
    assert res.message[1]["planner"] == "tr-direct" and res.left_behind == "" and not res.timed_out
    note = wait_note(run_dir, "direct-chain-s3", 1)
    assert note["workers"] == 2 and note["pid"] != os.getpid()


def test_spawned_run_with_a_missing_module_is_an_error_answer():
    res = call_spawned(chain_scene(), "tr-direct", "tests.bench.no_such_module", Config(), PlanOptions(), 30.0)
    assert res.message[0] == "error" and "cannot import tests.bench.no_such_module" in res.message[1]


def test_spawned_run_is_killed_whole_at_its_bound(run_dir):
    t0 = time.monotonic()
    res = call_spawned(chain_scene(), "tr-hold", "tests.bench.planners", Config(), PlanOptions(), 8.0)
    assert res.timed_out and res.message is None and 8.0 <= res.wall_s < 15 and time.monotonic() - t0 < 20
    note = wait_note(run_dir, "hold-chain-s0", 1)
    assert wait_dead([note["pid"], note["worker"]]) == []


_SUPERVISOR = """
import sys
from tests.bench.test_isolation import chain_scene
from remp_robot.bench.isolation import call_forked, call_spawned
from remp_robot.config import Config
from remp_robot.planning.api import PlanOptions
import tests.bench.planners
if sys.argv[1] == "fork":
    call_forked(chain_scene(), "tr-hold", Config(), PlanOptions(), 60.0)
else:
    call_spawned(chain_scene(), "tr-hold", "tests.bench.planners", Config(), PlanOptions(), 60.0)
"""


@pytest.mark.parametrize("how", ["fork", "spawn"])
def test_the_run_dies_with_its_supervisor(run_dir, how):
    """SIGKILL of the bench (or of the Ray worker running a task): the lifeline ends the run."""
    sup = subprocess.Popen([sys.executable, "-c", _SUPERVISOR, how], cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        note = wait_note(run_dir, "hold-chain-s0", 30)
        assert alive(note["pid"]) and alive(note["worker"])
        sup.send_signal(signal.SIGKILL)
        sup.wait(10)
        assert wait_dead([note["pid"], note["worker"]]) == []
    finally:
        if sup.poll() is None:
            sup.kill()
            sup.wait(10)


_FORKS_OUT_OF_ITS_GROUP = """
import os, time
pid = os.fork()
if pid == 0:
    os.setpgid(0, 0)  # a group of its own, still in the session
    time.sleep(30)
    os._exit(0)
os.setpgid(pid, pid)  # the parent too, so the group exists before the pid is printed (no race)
print(pid, flush=True)
time.sleep(30)
"""


def test_members_and_kill_all_cover_group_and_session():
    leader = subprocess.Popen([sys.executable, "-c", _FORKS_OUT_OF_ITS_GROUP], stdout=subprocess.PIPE, text=True,
                              start_new_session=True)
    try:
        grandchild = int(leader.stdout.readline())
        found = {p.pid: p for p in procs.members(leader.pid)}
        assert set(found) == {leader.pid, grandchild}
        assert found[grandchild].pgid == grandchild and found[grandchild].sid == leader.pid
        procs.kill_all(leader.pid)
        leader.wait(5)
        assert wait_dead([leader.pid, grandchild]) == []
        assert procs.members(leader.pid) == []
    finally:
        procs.kill_all(leader.pid)
        leader.stdout.close()
        if leader.poll() is None:
            leader.wait(5)
