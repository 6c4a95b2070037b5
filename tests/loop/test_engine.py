"""The loop engine's step body with fakes at its boundary: a scripted observer, a
recording executor and a counting planner (no simulator, no planner search)."""
from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import make_scene, obj, rect
from remp_robot.backends.commands import Status
from remp_robot.config import Config
from remp_robot.execution.executor import ActionReport
from remp_robot.geometry.pose_error import goal_errors
from remp_robot.loop.engine import (MAX_GRASP_FAILURES, Observation, Stop, onto_the_table, run_loop, snap_to_goal,
                                    still_fits)
from remp_robot.model.plan import Action, Plan
from remp_robot.model.scene import Primitive

SCENE = make_scene(obj("a", rect(0.06, 0.06), [0.15, 0.15, 0.0], [0.60, 0.15, 0.0]),
                   obj("b", rect(0.06, 0.06), [0.15, 0.40, 0.0], [0.60, 0.40, 0.0]))


def straight_plan(scene, seed, n):
    """Each object not at its goal: one pick-n-place onto it, in id order."""
    acts = [Action(o.id, Primitive.PICK_PLACE, np.array([scene.start_state[i], o.goal]))
            for i, o in enumerate(scene.objects) if not np.allclose(scene.start_state[i], o.goal)]
    return Plan(scene.name, "fake", True, acts[:n])


class World:
    """The fakes' shared truth: an executed action puts its object at the action's end
    (plus ``drift``); ``fail`` maps a step to the status its action ends with."""

    def __init__(self, drift=(0.0, 0.0, 0.0), fail=None):
        self.state = SCENE.start_state.copy()
        self.drift, self.fail = np.asarray(drift), dict(fail or {})
        self.executed: list[tuple[int, str]] = []
        self.plans: list[int] = []
        self.homes = 0
        self.expected: list[np.ndarray] = []

    # observer
    def start(self):
        return SCENE, Observation(self.state.copy())

    def observe(self, index, expected):
        self.expected.append(np.array(expected, copy=True))
        return Observation(self.state.copy())

    # executor
    def execute(self, action, index):
        self.executed.append((index, action.object_id))
        status = self.fail.pop(index, Status.OK)
        if status is Status.OK:
            self.state[SCENE.index(action.object_id)] = action.end + self.drift
        return ActionReport(index, action.object_id, action.primitive.value, status, "")

    def go_home(self):
        self.homes += 1

    # planner
    def plan(self, scene, seed, n):
        self.plans.append(seed)
        return straight_plan(scene, seed, n)


def run(world, **kw):
    steps = []
    kw.setdefault("max_actions", 10)
    result = run_loop(world, lambda scene: world, world.plan, Config(), seed=7, on_step=[steps.append], **kw)
    return result, steps


def test_a_plan_that_still_fits_is_kept_to_the_end():
    world = World(drift=(0.002, -0.001, 0.01))  # within the 5 mm / 3 deg execution tolerance
    result, steps = run(world)
    assert result.at_goal and result.actions == 2 and result.replans == 1
    assert world.plans == [7] and world.executed == [(0, "a"), (1, "b")]
    assert [s.seed for s in steps] == [7, None, None] and steps[0].plan is not None
    assert world.homes == 1


def test_drift_beyond_the_tolerance_means_a_new_plan_with_the_next_seed():
    world = World(drift=(0.02, 0.0, 0.0))
    result, steps = run(world, max_actions=3)
    assert world.plans[:2] == [7, 8]  # every step plans again: the seed goes up each time
    assert [s.seed for s in steps if s.plan is not None] == world.plans
    assert not result.at_goal and result.stopped == "not at goal after 3 actions"


def test_a_lost_grip_means_planning_again_another_failure_stops():
    world = World(fail={0: Status.GRIP_LOST})
    result, _ = run(world)
    assert result.at_goal and world.plans == [7, 8] and world.executed == [(0, "a"), (1, "a"), (2, "b")]
    world = World(fail={0: Status.PROTECTIVE_STOP})
    result, steps = run(world)
    assert not result.at_goal and result.stopped.startswith("action 0 failed")
    assert world.executed == [(0, "a")] and len(steps) == 1 and world.homes == 1


def test_an_object_that_fails_to_grip_again_and_again_stops_the_loop_with_its_name():
    n = MAX_GRASP_FAILURES
    world = World(fail={k: Status.NO_GRIP for k in range(n)})
    result, steps = run(world)
    assert not result.at_goal and world.executed == [(k, "a") for k in range(n)]  # a bounded number of tries
    assert result.stopped.startswith(f"a could not be gripped: {n} failed grips in a row, the last at action {n - 1}")
    assert world.plans == [7 + k for k in range(n)]  # each failure: a new look and a new plan
    assert world.homes == 1 and len(steps) == n
    # a cup that did not seal moved nothing: the next look expects the object where it was
    assert all(np.allclose(e, SCENE.start_state) for e in world.expected)


def test_grip_failures_count_per_object_and_a_grip_that_holds_resets_them():
    n = MAX_GRASP_FAILURES
    # a fails n - 1 times, then holds; b's grip is lost once: no object reached the bound
    world = World(fail={**{k: Status.NO_GRIP for k in range(n - 1)}, n: Status.GRIP_LOST})
    result, _ = run(world)
    assert result.at_goal, result.stopped
    assert [oid for _, oid in world.executed] == ["a"] * n + ["b"] * 2
    world = World(fail={0: Status.NO_GRIP, 1: Status.GRIP_LOST})
    result, _ = run(world, max_grasp_failures=2)  # a lost grip counts as a failed grip
    assert result.stopped.startswith("a could not be gripped: 2 failed grips") and world.executed == [(0, "a"), (1, "a")]
    # a grip that held resets the count: a fails, holds (and lands off its goal), fails again
    world = World(drift=(0.02, 0.0, 0.0), fail={0: Status.NO_GRIP, 2: Status.NO_GRIP})
    result, _ = run(world, max_actions=4, max_grasp_failures=2)
    assert result.stopped == "not at goal after 4 actions" and [oid for _, oid in world.executed] == ["a"] * 4


class Drifting(World):
    """``drifts``: the drift of each object's placements, by object id (none for the
    others); ``once``: only its first placement drifts."""

    def __init__(self, drifts, once=False, **kw):
        super().__init__(**kw)
        self.drifts, self.once = {k: np.asarray(v) for k, v in drifts.items()}, once

    def execute(self, action, index):
        self.drift = self.drifts.get(action.object_id, np.zeros(3))
        if self.once:
            self.drifts.pop(action.object_id, None)
        return super().execute(action, index)


def test_an_object_seen_outside_the_settle_fraction_is_placed_again():
    # a lands 4 mm off its goal once: inside the 5 mm tolerance, outside 0.7 of it
    world = Drifting({"a": (0.004, 0.0, 0.0)}, once=True)
    result, _ = run(world, settle_fraction=0.7)
    assert result.at_goal and world.executed == [(0, "a"), (1, "a"), (2, "b")] and world.plans == [7, 8]
    world = Drifting({"a": (0.004, 0.0, 0.0)})
    result, _ = run(world)  # settled on the whole tolerance: 4 mm is done
    assert result.at_goal and world.executed == [(0, "a"), (1, "b")] and world.plans == [7]


def test_when_the_actions_run_out_the_whole_tolerance_decides():
    # b never lands closer than 4 mm: placed again until the actions run out, then at goal
    world = Drifting({"b": (0.004, 0.0, 0.0)})
    result, _ = run(world, settle_fraction=0.7, max_actions=4)
    assert result.at_goal and result.stopped == "" and [oid for _, oid in world.executed] == ["a", "b", "b", "b"]
    world = Drifting({"b": (0.006, 0.0, 0.0)})  # outside the tolerance: not at goal
    result, _ = run(world, settle_fraction=0.7, max_actions=4)
    assert not result.at_goal and result.stopped == "not at goal after 4 actions"


def test_a_planner_with_nothing_to_do_for_an_unsettled_object_ends_at_goal_within_the_tolerance():
    world = Drifting({"b": (0.004, 0.0, 0.0)})
    plans = []

    def planner(scene, seed, n):
        plans.append(seed)
        return straight_plan(scene, seed, n) if len(plans) == 1 else Plan(scene.name, "fake", True, [])

    result = run_loop(world, lambda scene: world, planner, Config(), seed=7, max_actions=10, settle_fraction=0.7)
    assert result.at_goal and result.stopped == "" and result.actions == 2 and plans == [7, 8]
    world = Drifting({"b": (0.006, 0.0, 0.0)})
    plans.clear()
    result = run_loop(world, lambda scene: world, planner, Config(), seed=7, max_actions=10, settle_fraction=0.7)
    assert not result.at_goal and result.stopped == "the planner found no action from the observed state"


def test_a_dry_run_sends_the_whole_first_plan_and_stops():
    world = World()
    result, steps = run(world, dry_run=True)
    assert world.executed == [(0, "a"), (1, "b")] and len(steps) == 1
    assert result.stopped.startswith("dry run: 2 planned actions") and not result.at_goal


def test_an_observer_that_cannot_look_stops_the_loop_with_its_reason():
    class Blind(World):
        def observe(self, index, expected):
            raise Stop("survey move: fence: refused")

    result, steps = run(Blind())
    assert result.stopped == "survey move: fence: refused" and len(steps) == 1 and result.actions == 1


def test_overlapping_objects_in_the_observed_state_stop_before_planning():
    world = World()
    world.state[1] = world.state[0] + [0.01, 0.0, 0.0]
    result, _ = run(world)
    assert "cannot be planned from: a and b overlap" in result.stopped and world.plans == []


def test_an_object_seen_just_over_the_table_edge_is_planned_from_inside_it():
    """A push that ends at the edge stops a couple of millimetres beyond it: the loop plans
    from the object moved in by its overhang; farther out it stops and says which object."""
    world = World()
    world.state[0] = [0.028, 0.15, 0.0]  # 2 mm over the edge at x = 0
    result, _ = run(world)
    assert result.at_goal and world.plans == [7]
    assert np.isclose(world.expected[0][0, 0], 0.60)  # a's plan ran from inside, to its goal
    state = np.array([[0.028, 0.15, 0.0], [0.15, 0.40, 0.0]])
    assert np.allclose(onto_the_table(SCENE, state, Config())[0], [0.030, 0.15, 0.0])
    far = World()
    far.state[0] = [0.02, 0.15, 0.0]  # 10 mm over: not an execution error
    result, _ = run(far)
    assert "cannot be planned from: a lies over the table's edge" in result.stopped and far.plans == []


# --- the kept-plan rule and snapping ---------------------------------------------------------
PLAN = [Action("a", Primitive.PICK_PLACE, np.array([[0.15, 0.15, 0.0], [0.60, 0.15, 0.0]])),
        Action("b", Primitive.PICK_PLACE, np.array([[0.15, 0.40, 0.0], [0.60, 0.40, 0.0]]))]


def at(**moves):
    state = SCENE.start_state.copy()
    for oid, pose in moves.items():
        state[SCENE.index(oid)] = pose
    return SCENE.with_start(state)


def test_within_the_tolerance_the_rest_is_kept_and_starts_where_the_object_is():
    here = at(a=[0.153, 0.148, 0.02])
    kept = still_fits(here, PLAN, Config())
    assert [a.object_id for a in kept] == ["a", "b"]
    assert np.allclose(kept[0].path[0], [0.153, 0.148, 0.02]) and np.allclose(kept[0].end, PLAN[0].end)
    assert np.allclose(kept[1].path, PLAN[1].path)  # b is where the plan expects it


def test_beyond_the_tolerance_or_when_the_rest_no_longer_works_it_is_dropped():
    assert still_fits(at(a=[0.16, 0.15, 0.0]), PLAN, Config()) == []          # 10 mm off
    assert still_fits(at(a=[0.15, 0.15, 0.1]), PLAN, Config()) == []          # 5.7 deg off
    assert still_fits(at(b=[0.60, 0.15, 0.0]), PLAN[:1], Config()) == []      # b now stands on a's goal
    assert still_fits(SCENE, PLAN[:1], Config()) == []                        # the rest leaves b short of its goal
    assert still_fits(SCENE, [], Config()) == []


def test_objects_within_tolerance_are_snapped_onto_their_goal_unless_that_touches_another():
    state = np.array([[0.602, 0.151, 0.01], [0.30, 0.40, 0.0]])
    snapped = snap_to_goal(SCENE, state, goal_errors(SCENE, state), Config())
    assert np.allclose(snapped[0], [0.60, 0.15, 0.0]) and np.allclose(snapped[1], state[1])


def test_plans_after_the_first_are_bounded_by_the_replan_limit(monkeypatch):
    import remp_robot.loop.engine as engine
    from remp_robot.config import load_config
    from remp_robot.loop.engine import planner_for
    from remp_robot.planning.api import PlanOptions

    limits = []
    monkeypatch.setattr(engine, "plan_scene", lambda scene, name, cfg, opts: limits.append(opts.time_limit_s)
                        or Plan(scene.name, name, True, []))
    cfg = load_config(overrides=["loop.replan_time_limit_s=12", "planning.time_limit_s=200"])
    plan = planner_for(cfg, "pmmr", PlanOptions(time_limit_s=None))
    for seed in range(3):
        plan(SCENE, seed, 5)
    assert limits == [None, 12.0, 12.0]  # the first: planning.time_limit_s (resolved by plan_scene)
    short = load_config(overrides=["loop.replan_time_limit_s=90"])
    limits.clear()
    plan = planner_for(short, "pmmr", PlanOptions(time_limit_s=30.0))
    plan(SCENE, 0, 5), plan(SCENE, 1, 5)
    assert limits == [30.0, 30.0]  # never longer than the run's own limit
