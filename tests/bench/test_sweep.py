"""The sweep of sim/loop/perception benchmarks: a row per task, resume, settings checked."""
from __future__ import annotations

import numpy as np
import pytest

from remp_robot.bench.rows import RowContext, Status, read_rows
from remp_robot.bench.runner import collect_cases
from remp_robot.bench.sweep import Outcome, sweep, tasks
from remp_robot.errors import InputError
from remp_robot.model.io import scene_to_dict, write_json
from remp_robot.model.scene import ObjectSpec, Primitive, Scene, Workspace

SQUARE = np.array([[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]])
CALLS: list[tuple[str, int]] = []


def fake_run(task, spec) -> Outcome:
    CALLS.append((task.case.name, task.seed))
    if task.seed == spec["fail_seed"]:
        return Outcome(Status.TIMEOUT, {"n_objects": 1, "at_goal": False, "wall_s": 9.0}, "killed after 9 s")
    return Outcome(Status.SOLVED, {"n_objects": 1, "at_goal": True, "wall_s": 1.0, "actions": 1})


@pytest.fixture
def cases(tmp_path):
    obj = (ObjectSpec("o0", SQUARE, 0.04, Primitive.PICK_PLACE, np.array([0.2, 0.2, 0.0]), np.array([0.4, 0.2, 0.0])),)
    for name in ("a", "b"):
        write_json(tmp_path / "cases" / f"{name}.json", scene_to_dict(Scene(name, Workspace(0.78, 0.52), obj)))
    return collect_cases([tmp_path / "cases"])


def test_every_task_a_row_then_resume_runs_only_the_new_ones(cases, tmp_path):
    CALLS.clear()
    out = tmp_path / "out"
    ctx = RowContext.here("loop", {"bench": "loop", "backend": "sim"}, "remp-robot bench loop cases")
    rows = sweep(tasks(cases, ["pmmr"], 2, 0), fake_run, {"fail_seed": 1}, out, ctx)
    assert [(r.case, r.seed, r.outcome.value) for r in rows] == [
        ("a", 0, "solved"), ("a", 1, "timeout"), ("b", 0, "solved"), ("b", 1, "timeout")]
    assert rows[1].error == "killed after 9 s" and rows[1].command == "remp-robot bench loop cases"
    CALLS.clear()
    again = sweep(tasks(cases, ["pmmr"], 3, 0), fake_run, {"fail_seed": 1}, out, ctx, resume=True)
    assert CALLS == [("a", 2), ("b", 2)]  # the timed-out rows are kept, not redone
    assert again[:4] == rows and read_rows(out) == again
    assert (out / "command.txt").read_text() == "remp-robot bench loop cases\n"  # once, not once a resume
    other = RowContext.here("loop", {"bench": "loop", "backend": "emulated"}, "x")
    with pytest.raises(InputError, match="backend: 'sim' then, 'emulated' now"):
        sweep(tasks(cases, ["pmmr"], 3, 0), fake_run, {"fail_seed": 1}, out, other, resume=True)
