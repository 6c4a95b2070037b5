"""`remp-robot plan` leaves no process behind, however it ends.

A caller that reads the command's output to its end (``subprocess.run(capture_output=
True)``, ``| tee``, a CI step) waits for every process holding the pipes; so after
``plan`` exits nothing of its process group may be left, and a killed ``plan`` takes
its workers with it.
"""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from remp_robot.model.io import scene_to_dict, write_json
from tests.conftest import as_sets, make_scene, obj, rect
from tests.procs import descendants, group_members, wait_gone

CLI = [sys.executable, "-m", "remp_robot.cli.main"]
RUN_BOUND_S = 120  # each `plan` below plans for a few seconds; the bound only stops a hang
AFTER_PLAN_BOUND_S = 10.0  # generous on a loaded machine: the point is "not minutes"


def _case(tmp_path):
    scene = make_scene(
        obj("a", rect(0.10, 0.08), [0.25, 0.26, 0.0], [0.45, 0.26, 0.0]),
        obj("b", rect(0.10, 0.08), [0.45, 0.26, 0.0], [0.25, 0.26, 0.0], "push"),
        obj("c", rect(0.06, 0.06), [0.65, 0.10, 0.0], [0.65, 0.40, 0.5]),
        name="swap3",
    )
    path = tmp_path / "case.json"
    write_json(path, scene_to_dict(scene))
    return path


@pytest.mark.slow
def test_plan_many_times_under_capture_output_leaves_nothing(tmp_path):
    case = _case(tmp_path)
    for k in range(15):
        planner = ("pmmr", "hbfs")[k % 2]
        out = tmp_path / f"plan{k}.json"
        proc = subprocess.Popen(CLI + ["plan", str(case), "--planner", planner, "--workers", "2", "--seed", str(k),
                                       "--budget", "0.5", "-o", str(out), "--json"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
        try:
            stdout, stderr = proc.communicate(timeout=RUN_BOUND_S)  # returns at EOF of both pipes
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)
        returned = time.time()
        assert proc.returncode == 0, stderr.decode()[-2000:]
        assert json.loads(stdout)["solved"] is True
        assert returned - out.stat().st_mtime < AFTER_PLAN_BOUND_S
        assert group_members(proc.pid) == [], f"run {k} ({planner}) left processes in its group"


def _start_plan(case, tmp_path):
    # A long search (no early stop), so the workers are busy when the signal comes.
    no_stop = ["pmmr.stop_at_lower_bound=false", "pmmr.solution_visits=1000000000",
               "pmmr.max_root_visits=1000000000", "pmmr.goal_child_visits=1000000000"]
    return subprocess.Popen(CLI + ["plan", str(case), "--planner", "pmmr", "--workers", "2", "--budget", "60",
                                   "--no-warm-start", "-o", str(tmp_path / "p.json")]
                            + as_sets(no_stop),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)


def _workers_of(proc, bound_s: float = 60.0) -> list[int]:
    deadline = time.monotonic() + bound_s
    while time.monotonic() < deadline:
        kids = descendants(proc.pid)
        if len(kids) >= 2:
            time.sleep(0.5)  # let them get to work
            return descendants(proc.pid)
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    pytest.fail(f"no workers appeared (exit {proc.poll()}): {proc.stderr.read().decode()[-1000:]}")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_a_signalled_plan_takes_its_workers_with_it(tmp_path, sig):
    case = _case(tmp_path)
    proc = _start_plan(case, tmp_path)
    try:
        workers = _workers_of(proc)
        assert proc.poll() is None, "the plan ended before the signal"
        proc.send_signal(sig)
        proc.wait(timeout=30)
        assert wait_gone(workers, 2.0) == []
        assert group_members(proc.pid) == []
        if sig == signal.SIGINT:
            assert proc.returncode == 130
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        proc.stderr.close()


def test_plan_without_time_limit_gets_the_configured_one(tmp_path):
    """No run is unbounded: `plan` with no --time-limit stops at planning.time_limit_s."""
    case = _case(tmp_path)
    no_stop = ["pmmr.stop_at_lower_bound=false", "pmmr.solution_visits=1000000000",
               "pmmr.max_root_visits=1000000000", "pmmr.goal_child_visits=1000000000",
               "planning.time_limit_s=2", "planning.budget_s=600"]
    res = subprocess.run(CLI + ["plan", str(case), "--planner", "pmmr", "--workers", "2", "--no-warm-start",
                                "--mode", "once", "--json"] + as_sets(no_stop),
                         capture_output=True, timeout=RUN_BOUND_S, start_new_session=True)
    out = json.loads(res.stdout)
    # In "once" mode the 600 s decision would run on; the run's limit cut it at about 2 s.
    assert out["plan_time_s"] < 60
    assert out["status"] in ("time_limit", "solved")
