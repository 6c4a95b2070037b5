"""PMMR's warm start: an unsolved HBFS attempt is retried with another seed."""
from __future__ import annotations

from remp_robot.config import load_config
from remp_robot.planning import hbfs
from remp_robot.planning.api import PlanOptions, plan_scene


def test_unsolved_warm_start_is_retried_with_new_seeds(monkeypatch, swap_scene):
    seeds = []
    real = hbfs.run_hbfs

    def flaky(scene, cfg, opts, **kw):
        seeds.append(opts.seed)
        plan = real(scene, cfg, opts, **kw)
        if len(seeds) < 3:  # the first two attempts "fail"
            plan.solved = False
        return plan

    monkeypatch.setattr(hbfs, "run_hbfs", flaky)
    cfg = load_config(None, ["pmmr.warm_start_attempts=4"])
    plan = plan_scene(swap_scene, "pmmr", cfg, PlanOptions(seed=5, workers=1, budget_s=1.0))
    assert plan.solved
    assert len(seeds) == 3  # stops at the first solved attempt
    assert seeds[0] == 5 and len(set(seeds)) == 3  # the run's seed first, then new ones


def test_warm_start_attempts_are_bounded(monkeypatch, swap_scene):
    calls = []
    real = hbfs.run_hbfs

    def never(scene, cfg, opts, **kw):
        calls.append(opts.seed)
        plan = real(scene, cfg, opts, **kw)
        plan.solved = False
        return plan

    monkeypatch.setattr(hbfs, "run_hbfs", never)
    cfg = load_config(None, ["pmmr.warm_start_attempts=2"])
    plan = plan_scene(swap_scene, "pmmr", cfg, PlanOptions(seed=0, workers=1, budget_s=1.0))
    assert len(calls) == 2
    assert plan.solved  # PMMR's own search still solves the swap


def test_an_unsolved_hbfs_plan_is_retried_with_new_seeds(monkeypatch, swap_scene):
    seeds = []
    real = hbfs._run_hbfs

    def flaky(scene, cfg, run, *args):
        seeds.append(run.seed)
        plan = real(scene, cfg, run, *args)
        if len(seeds) < 3:  # the first two attempts "fail"
            plan.solved = False
        return plan

    monkeypatch.setattr(hbfs, "_run_hbfs", flaky)
    plan = plan_scene(swap_scene, "hbfs", load_config(None, []), PlanOptions(seed=5, workers=1))
    assert plan.solved and plan.extra["attempt"] == 2 and plan.extra["seed"] == 5
    assert len(seeds) == 3  # stops at the first solved attempt
    assert seeds[0] == 5 and len(set(seeds)) == 3  # the run's seed first, then new ones


def test_hbfs_retries_are_bounded_and_keep_the_first_answer(monkeypatch, swap_scene):
    seeds = []
    real = hbfs._run_hbfs

    def never(scene, cfg, run, *args):
        seeds.append(run.seed)
        plan = real(scene, cfg, run, *args)
        plan.solved = False
        return plan

    monkeypatch.setattr(hbfs, "_run_hbfs", never)
    plan = plan_scene(swap_scene, "hbfs", load_config(None, []), PlanOptions(seed=0, workers=1))
    assert len(seeds) == hbfs.RETRY_ATTEMPTS
    assert not plan.solved and plan.extra["attempt"] == 0
