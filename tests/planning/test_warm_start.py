"""PMMR's warm start: an unsolved HBFS attempt is retried with another seed."""
from __future__ import annotations

from remp_robot.config import Config, load_config
from remp_robot.planning import hbfs
from remp_robot.planning.api import PlanOptions, plan_scene


def fail_first(monkeypatch, fails: int | None = None) -> list[int]:
    """Wrap ``hbfs._run_hbfs`` (one attempt) so that the first ``fails`` attempts (all
    when None) come back unsolved; returns the list of the attempts' seeds."""
    seeds = []
    real = hbfs._run_hbfs

    def wrapped(scene, cfg, settings, *args, **kw):
        seeds.append(settings.seed)
        plan = real(scene, cfg, settings, *args, **kw)
        if fails is None or len(seeds) <= fails:
            plan.solved = False
        return plan

    monkeypatch.setattr(hbfs, "_run_hbfs", wrapped)
    return seeds


def test_unsolved_warm_start_is_retried_with_new_seeds(monkeypatch, swap_scene):
    seeds = fail_first(monkeypatch, 2)  # the first two attempts "fail"
    cfg = load_config(None, ["pmmr.warm_start_attempts=4", "pmmr.ordered_start=false"])
    plan = plan_scene(swap_scene, "pmmr", cfg, PlanOptions(seed=5, workers=1, budget_s=1.0))
    assert plan.solved
    assert len(seeds) == 3  # stops at the first solved attempt
    assert seeds[0] == 5 and len(set(seeds)) == 3  # the run's seed first, then new ones


def test_warm_start_attempts_are_bounded(monkeypatch, swap_scene):
    calls = fail_first(monkeypatch)
    cfg = load_config(None, ["pmmr.warm_start_attempts=2", "pmmr.ordered_start=false"])
    plan = plan_scene(swap_scene, "pmmr", cfg, PlanOptions(seed=0, workers=1, budget_s=1.0))
    assert len(calls) == 2
    assert plan.solved  # PMMR's own search still solves the swap


def test_an_unsolved_hbfs_plan_is_retried_with_new_seeds(monkeypatch, swap_scene):
    seeds = fail_first(monkeypatch, 2)  # the first two attempts "fail"
    plan = plan_scene(swap_scene, "hbfs", load_config(None, []), PlanOptions(seed=5, workers=1))
    assert plan.solved and plan.extra["attempt"] == 2 and plan.extra["seed"] == 5
    assert len(seeds) == 3  # stops at the first solved attempt
    assert seeds[0] == 5 and len(set(seeds)) == 3  # the run's seed first, then new ones


def test_hbfs_retries_are_bounded_and_keep_the_first_answer(monkeypatch, swap_scene):
    seeds = fail_first(monkeypatch)
    plan = plan_scene(swap_scene, "hbfs", load_config(None, []), PlanOptions(seed=0, workers=1))
    assert len(seeds) == Config().hbfs.retry_attempts
    assert not plan.solved and plan.extra["attempt"] == 0


def test_retries_alternate_how_many_decisions_a_step_ranks(monkeypatch, swap_scene):
    seeds = fail_first(monkeypatch)  # every attempt "fails": all ten are made
    widths: dict[int, set[int]] = {}  # per attempt, the parallel decisions of each of its steps
    real = hbfs.decide_all

    def decide_all(pool, fn, state, step_seeds, *args, **kw):
        widths.setdefault(len(seeds) - 1, set()).add(len(step_seeds))
        return real(pool, fn, state, step_seeds, *args, **kw)

    monkeypatch.setattr(hbfs, "decide_all", decide_all)
    plan_scene(swap_scene, "hbfs", load_config(None, []), PlanOptions(seed=0, workers=2))
    assert [widths[k] for k in range(10)] == [{2}, {1}, {2}, {2}, {1}, {1}, {2}, {2}, {1}, {1}]


def test_hbfs_retries_are_config_keys_and_the_warm_start_follows_them(monkeypatch, swap_scene):
    seeds = fail_first(monkeypatch)
    cfg = load_config(None, ["hbfs.retry_attempts=3"])
    plan_scene(swap_scene, "hbfs", cfg, PlanOptions(seed=0, workers=1))
    assert len(seeds) == 3
    seeds.clear()
    plan_scene(swap_scene, "pmmr", load_config(None, ["hbfs.retry_attempts=2", "pmmr.ordered_start=false"]),
               PlanOptions(seed=0, workers=1, budget_s=1.0))
    assert len(seeds) == 2  # pmmr.warm_start_attempts unset: an HBFS plan's
