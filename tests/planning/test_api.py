"""Run settings: options not given come from the `planning` config section."""
import os

import pytest

from remp_robot.config import Config, load_config
from remp_robot.errors import InputError
from remp_robot.planning.api import Mode, PlanOptions, plan_scene, run_settings
from tests.conftest import make_scene, obj, rect


def test_unset_options_come_from_the_planning_section():
    cfg = load_config(None, ["planning.workers=3", "planning.budget_s=1.5", "planning.max_actions=7",
                             "planning.time_limit_s=42"])
    run = run_settings(PlanOptions(seed=4), cfg)
    assert (run.seed, run.workers, run.budget_s, run.max_actions, run.time_limit_s) == (4, 3, 1.5, 7, 42.0)
    assert run.mode is Mode.RECEDING


def test_given_options_win_and_zero_workers_means_every_core():
    cfg = load_config(None, ["planning.workers=3"])
    run = run_settings(PlanOptions(workers=0, budget_s=0.25, max_actions=2, time_limit_s=5.0), cfg)
    assert run.workers == (os.cpu_count() or 1)  # 0 is "every core", not "unset"
    assert (run.budget_s, run.max_actions, run.time_limit_s) == (0.25, 2, 5.0)


def test_every_run_has_a_time_limit():
    assert run_settings(PlanOptions(), Config()).time_limit_s == Config().planning.time_limit_s > 0
    with pytest.raises(Exception):
        load_config(None, ["planning.time_limit_s=0"])


@pytest.mark.parametrize("opts, what", [(PlanOptions(budget_s=0.0), "budget"),
                                        (PlanOptions(budget_s=-1.0), "budget"),
                                        (PlanOptions(time_limit_s=0.0), "time limit"),
                                        (PlanOptions(workers=-1), "workers"),
                                        (PlanOptions(max_actions=0), "max actions")])
def test_values_no_run_can_use_are_refused(opts, what):
    with pytest.raises(InputError, match=what):
        run_settings(opts, Config())


def test_a_zero_budget_is_refused_by_the_planners_not_taken_as_unset():
    scene = make_scene(obj("a", rect(0.1, 0.08), [0.2, 0.2, 0.0], [0.5, 0.3, 0.0]))
    for planner in ("hbfs", "pmmr"):
        with pytest.raises(InputError, match="budget"):
            plan_scene(scene, planner, Config(), PlanOptions(workers=1, budget_s=0.0))


def test_legacy_keys_move_to_the_planning_section():
    cfg = load_config(None, ["pmmr.budget_s=2", "hbfs.max_actions=30", "loop.workers=1"])
    assert (cfg.planning.budget_s, cfg.planning.max_actions, cfg.planning.workers) == (2.0, 30, 1)
    # a recorded session's config from before the section (loop.budget_s may be null)
    old = Config.model_validate({"loop": {"planner": "hbfs", "budget_s": None, "workers": 2, "max_actions": 9}})
    assert (old.planning.budget_s, old.planning.workers, old.planning.max_actions) == (3.0, 2, 9)
    assert old.loop.planner == "hbfs"
