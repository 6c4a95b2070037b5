"""planning.clock: budgets in CPU seconds (default) or wall seconds, and the planners
reading it.  No timed assertions: sleeping advances the wall clock and not this
process's CPU time, whatever the machine's load."""
from __future__ import annotations

import math
import pickle
import subprocess
import sys
import time

import numpy as np
import pytest

from remp_robot.config import Config, load_config
from remp_robot.errors import ConfigError
from remp_robot.planning import hbfs, pushpath
from remp_robot.planning.api import PlanOptions, plan_scene
from remp_robot.planning.clock import Budget, ClockKind, RunMeter
from remp_robot.planning.context import PlanningContext


def test_default_clock_is_cpu_and_wall_can_be_chosen():
    assert Config().planning.clock == "cpu"
    assert load_config(None, ["planning.clock=wall"]).planning.clock == "wall"
    with pytest.raises(ConfigError):
        load_config(None, ["planning.clock=sundial"])


def test_cpu_budget_does_not_expire_while_the_process_sleeps():
    """In a process of its own: a test worker can hold other tests' threads (a viewer, a
    sampler), whose CPU time the process clock counts while this thread sleeps."""
    code = ("import time\n"
            "from remp_robot.planning.clock import Budget, ClockKind\n"
            "timer = Budget.of(ClockKind.CPU, 0.05).start()\n"
            "time.sleep(0.2)  # four times the budget in wall time, ~no CPU\n"
            "assert not timer.expired()\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]


def test_wall_budget_expires_while_the_process_sleeps():
    timer = Budget.of(ClockKind.WALL, 0.05).start()
    time.sleep(0.2)
    assert timer.expired()


def test_cpu_budget_expires_with_work():
    timer = Budget.of(ClockKind.CPU, 0.02).start()
    x = 0
    while not timer.expired():  # ends: CPU time advances while this loop runs
        x += 1
    assert x > 0 and timer.spent() >= 0.02


def test_the_wall_limit_caps_a_cpu_budget():
    timer = Budget.of(ClockKind.CPU, 100.0, wall_end=time.time() + 0.05).start()
    time.sleep(0.2)
    assert timer.expired()  # the run's safety limit is wall-clock under either clock


def test_a_budget_crosses_processes_as_cpu_seconds_and_a_wall_end():
    b = Budget.of(ClockKind.CPU, 2.5, wall_end=123.0)
    c = pickle.loads(pickle.dumps(b))
    assert c == b and c.cpu_s == 2.5 and c.wall_end == 123.0
    w = Budget.of(ClockKind.WALL, 2.5)
    assert math.isinf(w.cpu_s) and w.wall_end <= time.time() + 2.5


def test_run_meter_counts_reported_worker_cpu_per_worker():
    m = RunMeter(ClockKind.CPU, workers=2)
    time.sleep(0.1)
    assert m.elapsed() < 0.05  # sleeping is not searching
    m.add_worker(3.0)
    m.add_worker(1.0)
    assert 2.0 <= m.elapsed() < 2.05
    s = RunMeter(ClockKind.WALL)
    time.sleep(0.01)
    assert s.elapsed() > 0


def test_push_planner_takes_the_configured_clock(wall_scene):
    cpu = PlanningContext(wall_scene, Config())
    wall = PlanningContext(wall_scene, load_config(None, ["planning.clock=wall"]))
    assert cpu.pushes.clock is ClockKind.CPU and wall.pushes.clock is ClockKind.WALL


def test_cpu_clock_push_query_is_not_cut_by_sleep(monkeypatch, wall_scene):
    # OMPL's termination condition reads the process's CPU time: a query whose validity
    # checker sleeps (as if the process got no core) still searches its whole budget.
    ctx = PlanningContext(wall_scene, Config())
    pp = ctx.pushes
    calls = {"n": 0}
    real = ctx.model.point_checker

    def slow_checker(*a, **k):
        check = real(*a, **k)

        def f(x, y, t):
            calls["n"] += 1
            if calls["n"] <= 12:
                time.sleep(0.3)  # 3.6 s of wall time, more than the bound, ~0 CPU
            return check(x, y, t)
        return f

    monkeypatch.setattr(ctx.model, "point_checker", slow_checker)
    res = pp.plan(wall_scene.start_state, 0, wall_scene.goal_state[0], time_s=3.0, seed=3)
    assert res.ok  # under the wall clock the bound would be gone before the 13th check
    assert calls["n"] > 12


def test_wall_clock_push_query_stops_on_wall_time(monkeypatch, wall_scene):
    ctx = PlanningContext(wall_scene, load_config(None, ["planning.clock=wall"]))
    real = ctx.model.point_checker

    def sleepy(*a, **k):
        check = real(*a, **k)

        def f(x, y, t):
            time.sleep(0.01)
            return check(x, y, t)
        return f

    monkeypatch.setattr(ctx.model, "point_checker", sleepy)
    # 0.05 s of wall time is a handful of validity checks at 10 ms each: never a path
    # around the wall (which takes hundreds); under the cpu clock it would run on.
    res = ctx.pushes.plan(wall_scene.start_state, 0, wall_scene.goal_state[0], time_s=0.05, seed=3)
    assert not res.ok


def test_hbfs_decision_budget_is_read_in_the_planners_clock(monkeypatch, swap_scene):
    seen = []
    real = hbfs.decide

    def spy(ctx, state, rng, budget, **kw):
        seen.append(budget)
        return real(ctx, state, rng, budget, **kw)

    monkeypatch.setattr(hbfs, "decide", spy)
    for clock in ("cpu", "wall"):
        seen.clear()
        cfg = load_config(None, [f"planning.clock={clock}"])
        plan = plan_scene(swap_scene, "hbfs", cfg, PlanOptions(seed=0, workers=1, budget_s=2.0))
        assert plan.solved and plan.extra["clock"] == clock
        assert seen and all(b.kind is ClockKind(clock) for b in seen)
        if clock == "cpu":
            assert all(b.cpu_s == 2.0 for b in seen)
        else:
            assert all(math.isinf(b.cpu_s) for b in seen)


def test_pmmr_records_its_clock_and_uses_it_for_rollouts(monkeypatch, swap_scene):
    from remp_robot.planning.pmmr import search as search_mod

    kinds = []
    real = search_mod.simulate

    def spy(ctx, job):
        kinds.append(job.budget.kind)
        return real(ctx, job)

    monkeypatch.setattr(search_mod, "simulate", spy)
    cfg = load_config(None, ["planning.clock=cpu", "pmmr.warm_start=none", "pmmr.ordered_start=false"])
    plan = plan_scene(swap_scene, "pmmr", cfg, PlanOptions(seed=0, workers=1, budget_s=1.0))
    assert plan.solved and plan.extra["clock"] == "cpu"
    assert kinds and set(kinds) == {ClockKind.CPU}


def test_cpu_clock_uses_a_python_termination_condition(monkeypatch, wall_scene):
    made = []
    real = pushpath.ob.PlannerTerminationCondition

    def spy(fn, *a):
        made.append(fn)
        return real(fn, *a)

    monkeypatch.setattr(pushpath.ob, "PlannerTerminationCondition", spy)
    ctx = PlanningContext(wall_scene, Config())
    res = ctx.pushes.plan(wall_scene.start_state, 0, wall_scene.goal_state[0], time_s=2.0, seed=3)
    assert res.ok and made
    assert all(isinstance(f(), bool) for f in made)
    np.testing.assert_allclose(res.path[-1], wall_scene.goal_state[0])


def _burn(seconds: float) -> None:
    from remp_robot.planning.clock import cpu_time

    t = cpu_time()
    while cpu_time() - t < seconds:
        sum(range(1000))


def test_work_done_paused_is_not_counted_against_a_cpu_budget_or_meter():
    timer = Budget.of(ClockKind.CPU, 10.0).start()
    meter = RunMeter(ClockKind.CPU)
    with timer.paused(), meter.paused():
        _burn(0.2)
    assert timer.left() > 9.95 and meter.elapsed() < 0.05
    _burn(0.2)
    assert timer.left() < 9.85 and meter.elapsed() > 0.15
