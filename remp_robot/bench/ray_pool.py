"""Benchmark runs as Ray tasks: ``remp-robot bench ... --ray-address HOST:PORT | auto``.

Every run is one Ray task that asks for ``num_cpus = workers`` and plans with the cores
Ray assigned it.  The task starts the run in a fresh interpreter in a session of its own
(:func:`remp_robot.bench.isolation.call_spawned`) and kills that whole session at the
run's hard limit, exactly as the local bench does; if the task's worker or node dies,
the run's lifeline kills it there.  Tasks are not retried (``max_retries=0``): a lost
worker or node is a ``crashed`` row, so a sweep never hangs on one.

The driver (this process) keeps every result: the plan is written and checked here, and
each row goes to ``rows.jsonl`` the moment its task finishes.  Ctrl-C cancels the tasks
still queued or running (their runs are killed with their workers) and keeps the rows.

Addresses follow Ray's rules (``ray.init``): ``HOST:PORT`` of a head started with
``ray start --head``, ``auto`` for ``RAY_ADDRESS`` or the cluster started on this machine,
``ray://HOST:10001`` for Ray Client.  A non-empty ``RAY_ADDRESS`` wins over the address
given, as in every Ray program.
"""
from __future__ import annotations

import contextlib
import logging
import os
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from remp_robot.bench.isolation import ChildResult, call_spawned
from remp_robot.bench.rows import RowContext, RowSink, RunRow, as_run, check_settings
from remp_robot.bench.runner import BenchCase, BenchOptions, Job, empty_row, jobs, judge, settings
from remp_robot.config import Config
from remp_robot.errors import InputError
from remp_robot.model.scene import Scene
from remp_robot.planning.api import PlanOptions

log = logging.getLogger(__name__)

STALL_GRACE_S = 600.0  # beyond a run's hard limit: worker start-up, runtime_env set-up


class BenchStalled(RuntimeError):
    """No run finished for longer than any run may take, and no live node could take one."""


def run_task(scene: Scene, planner: str, planner_module: str, cfg: Config, plan_options: PlanOptions,
             kill_after_s: float) -> ChildResult:
    """The body of one Ray task: plan with the CPUs Ray gave this task, hard-bounded."""
    import ray

    cpus = ray.get_runtime_context().get_assigned_resources().get("CPU", 1.0)
    options = replace(plan_options, workers=max(1, int(round(cpus))))
    res = call_spawned(scene, planner, planner_module, cfg, options, kill_after_s)
    return replace(res, host=_host())


def _host() -> str:
    try:
        import ray

        return ray.util.get_node_ip_address()
    except Exception:  # noqa: BLE001 - a label only
        return socket.gethostname()


def planner_module(planner: str) -> str:
    """The module that registers ``planner``: the Ray workers import it before planning."""
    from remp_robot.planning import api

    api.planner_names()
    fn = api.PLANNERS.get(planner)
    if fn is None:
        raise InputError(f"unknown planner {planner!r}")
    module = getattr(fn, "__module__", "") or ""
    if module == "__main__":
        raise InputError(f"planner {planner!r} is defined in __main__: Ray workers cannot import it; "
                         "put it in a module")
    return module


def connect(address: str, runtime_env: dict[str, Any] | None = None):
    """``ray.init`` to an existing cluster; :class:`InputError` with one line when that fails."""
    try:
        import ray
    except ImportError as e:
        from remp_robot.errors import missing_extra

        raise InputError(missing_extra("--ray-address", "Ray", "cluster")) from e
    env_address = os.environ.get("RAY_ADDRESS", "")
    if env_address and address not in ("auto", env_address):
        log.warning("RAY_ADDRESS=%s wins over --ray-address %s (Ray's rule)", env_address, address)
    _probe(address)
    try:
        ray.init(address=address, runtime_env=runtime_env, log_to_driver=False, logging_level=logging.WARNING)
    except Exception as e:  # noqa: BLE001 - ConnectionError, ValueError, RuntimeError...
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise InputError(f"cannot connect to Ray at {address}: {first}") from e
    return ray


def _probe(address: str, timeout_s: float = 5.0) -> None:
    """Fail fast when nothing listens where Ray will connect (``ray.init`` retries for minutes)."""
    target = address[len("ray://"):] if address.startswith("ray://") else address
    if not address.startswith("ray://"):
        try:
            from ray._private.services import canonicalize_bootstrap_address

            target = canonicalize_bootstrap_address(address) or ""  # applies RAY_ADDRESS and "auto"
        except Exception:  # noqa: BLE001 - let ray.init say what is wrong
            return
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as e:
        raise InputError(f"cannot connect to Ray at {address}: nothing answers at {target} ({e.strerror or e})") \
            from e


def _check_room(ray, num_cpus: int) -> None:
    sizes = [n.get("Resources", {}).get("CPU", 0.0) for n in ray.nodes() if n.get("Alive")]
    if not sizes:
        raise InputError("the Ray cluster has no live node")
    if max(sizes) < num_cpus:
        raise InputError(f"each run asks Ray for {num_cpus} CPUs (--workers), but the largest node "
                         f"has {max(sizes):g}")


def task_cpus(options: BenchOptions, cfg: Config) -> int:
    """``num_cpus`` of each run: ``--workers``, else the config's ``planning.workers``; 1 for 0 (every core)."""
    return options.workers or max(1, cfg.planning.workers)


def run_bench_ray(cases: Sequence[BenchCase], options: BenchOptions, cfg: Config, out_dir: str | Path,
                  address: str, runtime_env: dict[str, Any] | None = None,
                  on_row: Callable | None = None, resume: bool = False,
                  on_connected: Callable[[int], None] | None = None, command: str | None = None) -> list[RunRow]:
    """Every case × trial × planner as Ray tasks; rows to ``rows.jsonl`` as they finish.

    Each task's ``num_cpus`` is :func:`task_cpus`.  Returns the folder's
    rows: those kept by ``resume``, then the new ones in the order they finished.
    ``on_connected(n)`` is told how many runs were submitted.
    """
    cpus = task_cpus(options, cfg)
    modules = {p: planner_module(p) for p in options.planners}
    out = Path(out_dir)
    meaning = settings(options, cfg)
    check_settings(out, meaning, resume)
    ray = connect(address, runtime_env)
    try:
        _check_room(ray, cpus)
        task = ray.remote(run_task)
        with RowSink(out, resume, on_row, RowContext.here("plan", meaning, command)) as sink:
            todo = jobs(cases, options, sink.done)
            cfg_ref = ray.put(cfg)
            pending: dict[Any, Job] = {}
            for job in todo:
                ref = task.options(num_cpus=cpus, max_retries=0,
                                   name=f"bench {job.planner} {job.case.name} s{job.seed}").remote(
                    job.case.scene, job.planner, modules[job.planner], cfg_ref,
                    options.plan_options(job.seed), options.kill_after_s)
                pending[ref] = job
            if on_connected is not None:
                on_connected(len(pending))
            drain(ray, pending, lambda ref, job: sink.write(_row(ray, ref, job, options, cfg, out)),
                  options.kill_after_s + STALL_GRACE_S, cpus)
    finally:
        ray.shutdown()
    return [as_run(r) for r in sink.rows if r.bench == "plan"]


def drain(ray, pending: dict[Any, Any], on_done: Callable[[Any, Any], None], stall_s: float, cpus: int) -> None:
    """Wait for every task of ``pending`` (ref -> what it runs), calling ``on_done(ref, item)`` as each finishes.

    Raises :class:`BenchStalled` when none finished for ``stall_s`` and no live node could
    take one; on any exit with tasks left (Ctrl-C, a stall) those are cancelled.
    """
    last = time.monotonic()
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1, timeout=2.0)
            if not done:
                if time.monotonic() - last > stall_s:
                    # Other jobs may hold the cluster for long: waiting is fine while some node
                    # could take these runs; a cluster that lost them all would never finish.
                    try:
                        _check_room(ray, cpus)
                    except InputError as e:
                        raise BenchStalled(f"no run finished for {stall_s:g} s with {len(pending)} still to do, "
                                           f"and {e}") from e
                    log.warning("no run finished for %.0f s; %d still queued or running", stall_s, len(pending))
                    last = time.monotonic()
                continue
            for ref in done:
                on_done(ref, pending.pop(ref))
                last = time.monotonic()
    except BaseException:  # Ctrl-C, a stall: end what is still queued or running
        _cancel(ray, list(pending))
        raise


def _cancel(ray, refs: list, grace_s: float = 10.0) -> None:
    """Cancel tasks: first as an interrupt (each kills its run's session on the way out), then by force."""
    for ref in refs:
        with contextlib.suppress(Exception):  # noqa: BLE001 - finished meanwhile, or already gone
            ray.cancel(ref, force=False)
    try:
        _, left = ray.wait(refs, num_returns=len(refs), timeout=grace_s)
    except Exception:  # noqa: BLE001
        left = refs
    for ref in left:
        with contextlib.suppress(Exception):  # noqa: BLE001
            ray.cancel(ref, force=True)


def _row(ray, ref, job: Job, options: BenchOptions, cfg: Config, out: Path) -> RunRow:
    try:
        res = ray.get(ref, timeout=60.0)
    except ray.exceptions.GetTimeoutError:
        return empty_row(job, "ray: the finished task's result could not be fetched in 60 s")
    except ray.exceptions.RayError as e:  # worker or node lost, task cancelled, the task raised
        first = str(e).strip().splitlines()[0] if str(e).strip() else ""
        log.warning("%s on %s (seed %d): %s: %s", job.planner, job.case.name, job.seed, type(e).__name__, first)
        return empty_row(job, f"ray: {type(e).__name__}: {first}"[:300])
    return judge(job, res, cfg, options, out)
