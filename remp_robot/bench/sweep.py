"""Case × trial sweeps of the benchmarks that are not the planning one (sim, loop, perception).

A :class:`Task` (the planning bench's :class:`~remp_robot.bench.runner.Job`) is one run; a
benchmark gives a module-level function ``run(task, spec)`` that does it (hard-bounded in
child processes of its own) and returns an :class:`Outcome`.  :func:`sweep` runs the
tasks one after another, or as Ray tasks (one per run, each asking for ``num_cpus``), and
writes one row per task to ``rows.jsonl`` as it finishes, failed and timed-out runs
included; ``resume`` skips the (case, planner, seed) already there.  The Ray connection,
the stall guard and the cancelling on Ctrl-C are those of
:mod:`remp_robot.bench.ray_pool`.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from remp_robot.bench.rows import Row, RowContext, RowSink, Status, check_settings
from remp_robot.bench.runner import Job as Task, every_run as tasks  # noqa: F401 - a run, and all of them


@dataclass
class Outcome:
    status: Status
    figures: dict[str, Any]
    error: str = ""
    host: str = ""


def sweep(todo: Sequence[Task], run: Callable[[Task, Any], Outcome], spec: Any, out: str | Path,
          ctx: RowContext, resume: bool = False, on_row: Callable[[Row], None] | None = None,
          ray_address: str | None = None, runtime_env: dict | None = None, num_cpus: int = 1,
          stall_s: float = 3600.0) -> list[Row]:
    """Every task of ``todo`` not already in ``out`` (with ``resume``); returns the folder's rows."""
    out = Path(out)
    check_settings(out, ctx.settings, resume)
    with RowSink(out, resume, on_row, ctx) as sink:
        left = [t for t in todo if t.key not in sink.done]
        if ray_address is None:
            for task in left:
                sink.write(_row(ctx, task, run(task, spec)))
        else:
            _on_ray(left, run, spec, sink, ctx, ray_address, runtime_env, num_cpus, stall_s)
    return sink.rows


def _row(ctx: RowContext, task: Task, o: Outcome) -> Row:
    return ctx.row(case=task.case.name, planner=task.planner, trial=task.trial, seed=task.seed, outcome=o.status,
                   figures=o.figures, error=o.error, host=o.host)


def _ray_body(run, task: Task, spec: Any) -> Outcome:
    from dataclasses import replace

    from remp_robot.bench.ray_pool import _host

    o = run(replace(task, on_ray=True), spec)
    o.host = _host()
    return o


def _on_ray(left: Sequence[Task], run, spec, sink: RowSink, ctx: RowContext, address: str, runtime_env, num_cpus: int,
            stall_s: float) -> None:
    from remp_robot.bench.ray_pool import _check_room, connect, drain

    ray = connect(address, runtime_env)
    try:
        _check_room(ray, num_cpus)
        body = ray.remote(_ray_body)
        spec_ref = ray.put(spec)
        pending = {body.options(num_cpus=num_cpus, max_retries=0,
                                name=f"bench {ctx.bench} {t.case.name} s{t.seed}").remote(run, t, spec_ref): t
                   for t in left}

        def done(ref, task: Task) -> None:
            try:
                o = ray.get(ref, timeout=60.0)
            except Exception as e:  # noqa: BLE001 - a lost worker or node is a crashed row
                o = Outcome(Status.CRASHED, crash_figures(ctx.bench, task),
                            f"ray: {type(e).__name__}: {one_line(str(e))}"[:300])
            sink.write(_row(ctx, task, o))

        drain(ray, pending, done, stall_s, num_cpus)
    finally:
        ray.shutdown()


def crash_figures(bench: str, task: Task, wall_s: float = 0.0) -> dict[str, Any]:
    """The figures a benchmark's schema needs even when nothing was measured."""
    n = task.case.scene.n
    if bench == "loop":
        return {"n_objects": n, "lower_bound": task.case.lower_bound, "at_goal": False, "wall_s": round(wall_s, 2)}
    if bench == "perception":
        return {"n_objects": n, "detected": 0, "of": 2 * n, "extra": 0, "mis_associations": 0, "lookalike_swaps": 0,
                "wall_s": round(wall_s, 2)}
    return {"n_objects": n, "wall_s": round(wall_s, 2)}


def failure(res, bound_s: float) -> tuple[Status, str] | None:
    """``None`` when an isolated child answered ``ok``; else the row's status and why, in words."""
    if res.message is not None and res.message[0] == "ok":
        return None
    if res.timed_out:
        return Status.TIMEOUT, f"killed after {bound_s:g} s"
    if res.message is not None:
        return Status.CRASHED, one_line(res.message[1])
    return Status.CRASHED, f"the child died (exit code {res.exitcode})"


def one_line(text: str, limit: int = 300) -> str:
    text = (text or "").strip()
    return text.splitlines()[0][:limit] if text else ""
