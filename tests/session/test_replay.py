"""Replay is the loop engine on the recorded frames: where the loop's decisions or what it
saw change, the replay says at which step and how."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from remp_robot.session.reader import read_session
from remp_robot.session.replay import replay_session

SAMPLE = Path(__file__).resolve().parents[2] / "recordings" / "sample-4.1"


@pytest.fixture
def sample():
    return read_session(SAMPLE)


def _kinds(result) -> list[tuple[int, str]]:
    return [(d.step, d.kind) for d in result.differences]


def test_the_recorded_plans_replay_step_for_step(sample):
    out = replay_session(sample, plan=False)
    assert out.ok, [d.to_json() for d in out.differences]
    assert out.steps == len(sample.steps) and out.per_step[0]["objects"][0] == out.per_step[0]["objects"][1]


def test_a_grip_lost_in_the_recording_makes_the_replay_plan_again(sample):
    k = next(i for i, st in enumerate(sample.steps) if st.action is not None and st.plan_msg is None and i > 0) - 1
    sample.steps[k].action.status = "grip_lost"  # the loop saw this action fail ...
    out = replay_session(sample, plan=False)
    assert (k + 1, "plan") in _kinds(out)  # ... so the engine plans at the next step, the loop did not


def test_a_recorded_state_that_moved_is_a_state_difference(sample):
    sample.steps[2].state = np.asarray(sample.steps[2].state) + [0.01, 0.0, 0.0]
    out = replay_session(sample, plan=False)
    diffs = [d for d in out.differences if d.kind == "state"]
    assert len(diffs) == len(sample.steps[2].object_ids) and all(d.step == 2 for d in diffs)  # every object, 10 mm


def test_a_cut_recording_replays_to_its_end(sample):
    sample.steps = sample.steps[:3]
    out = replay_session(sample, plan=False)
    assert out.ok and out.steps == 3


def test_later_looks_are_tracked_by_the_live_loops_observer(sample, monkeypatch):
    """Replay observes a recorded frame as the loop does: the first look makes the case,
    every later one goes through ``perception.tracking.observe_known`` (the known
    outlines searched for near where the engine expects them), not a re-association."""
    import remp_robot.loop.observe as observe

    calls: list[np.ndarray] = []

    def counted(known, view, expected, cfg, names=None):
        calls.append(np.array(expected, copy=True))
        return real(known, view, expected, cfg, names=names)

    real = observe.observe_known
    monkeypatch.setattr(observe, "observe_known", counted)
    out = replay_session(sample, plan=False)
    assert out.ok, [d.to_json() for d in out.differences]
    assert len(calls) == len(sample.steps) - 1 and all(len(e) == len(sample.steps[0].object_ids) for e in calls)
