"""``remp-robot bench CASES... --planner P --trials T --out DIR``: the paper's Table I metrics."""
from __future__ import annotations

import contextlib
import os
import signal
import sys
from pathlib import Path
from typing import Optional

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich import box
from rich.table import Table

from remp_robot.cli.common import EXIT_FAILED, check_planners, fail_input, finish, stderr
from remp_robot.cli.main import app
from remp_robot.cli.options import Budget, ConfigFile, Json, Overrides, Verbose, setup
from remp_robot.errors import InputError
from remp_robot.loop.signals import Terminated, interrupt_on_signals
from remp_robot.model.files import ensure_dir

_SHORT = {"robot time": "robot t", "completion": "done", "plan time": "plan t", "actions ÷ bound": "÷ bound",
          "median plan time": "median t", "unsolved/timeout/crashed/invalid": "u/t/c/i"}


@app.command("bench")
def bench(
    cases: list[Path] = typer.Argument(..., metavar="CASES...", help="remp-scene/1 files or folders of them"),
    planners: list[str] = typer.Option(..., "--planner", metavar="P", help="planner name; repeat for several"),
    trials: int = typer.Option(5, "--trials", metavar="T", min=1, help="runs per case and planner (seeds S..S+T-1)"),
    out: Optional[Path] = typer.Option(None, "--out", metavar="DIR",
                                       help="folder for runs.csv, summary.md, fig4.png, plans/"),
    seed: int = typer.Option(0, "--seed", metavar="S", help="seed of the first trial"),
    workers: Optional[int] = typer.Option(None, "--workers", metavar="K", min=0,
                                          help="planner worker processes (0 = every core; default: the "
                                               "config's planning.workers); with --ray-address each run's "
                                               "num_cpus (0: 1)"),
    budget: Budget = None,
    time_limit: Optional[float] = typer.Option(None, "--time-limit", metavar="S", min=0.001,
                                               help="the planner's bound for a whole run (s)"),
    hard_limit: Optional[float] = typer.Option(None, "--hard-limit", metavar="S", min=0.001,
                                               help="kill a run after this wall time (s); default "
                                                    "1.25 × time limit + 10, or 900"),
    config: ConfigFile = None,
    overrides: Overrides = [],
    ray_address: Optional[str] = typer.Option(None, "--ray-address", metavar="HOST:PORT|auto",
                                              help="run every run as a task on this Ray cluster (auto: "
                                                   "RAY_ADDRESS or the cluster on this machine)"),
    ray_runtime_env: Optional[str] = typer.Option(None, "--ray-runtime-env", metavar="JSON|FILE",
                                                  help="Ray runtime_env for the tasks (JSON text, or a "
                                                       "JSON/YAML file)"),
    resume: Optional[Path] = typer.Option(None, "--resume", metavar="DIR",
                                          help="go on with the benchmark in DIR: keep its rows, skip "
                                               "their (case, planner, seed)"),
    as_json: Json = False,
    verbose: Verbose = 0,
):
    """Run planners over cases, each run in its own hard-bounded process.

    Writes DIR/runs.csv (one row per run, whatever happened), DIR/summary.md (Table I
    and a per-case table), DIR/fig4.png and every plan under DIR/plans/<planner>/.
    Every plan is checked with the project's validator; an invalid plan counts as a
    failed run.  JSON ``planners``: completion over all runs; actions, actions ÷ lower
    bound and robot time are means over solved runs; plan times over all runs.

    Exit 0 when every run finished with a valid plan or was cut by a time bound (solved
    or not); 1 when some run returned an invalid plan or crashed; 2 on bad input.
    """
    from remp_robot.bench.plot import plot_fig4
    from remp_robot.bench.runner import BenchOptions, Status, collect_cases
    from remp_robot.bench.table import (
        TABLE_ONE_HEADER, per_case, per_case_compact, summarize, summary_markdown, table_one_rows,
    )

    if out is None and resume is None:
        fail_input("missing --out DIR (or --resume DIR)")
    if out is not None and resume is not None and out.resolve() != resume.resolve():
        fail_input(f"--out {out} and --resume {resume}: give one folder")
    out = out if out is not None else resume
    if resume is not None and not (resume / "runs.csv").is_file():
        fail_input(f"--resume {resume}: no runs.csv there")
    if out.exists() and not out.is_dir():
        fail_input(f"--out {out}: exists and is not a folder")
    ensure_dir(out)  # a folder that cannot be made or written: exit 2 before any run
    check_planners(planners)
    planners = list(dict.fromkeys(planners))
    cfg = setup(verbose, config, overrides)
    bench_cases = collect_cases(cases)
    if time_limit is None:  # the config's bound on a planning run: the kill follows it
        time_limit = cfg.planning.time_limit_s
    options = BenchOptions(tuple(planners), trials, seed, workers, budget, time_limit, hard_limit)
    runtime_env = _runtime_env(ray_runtime_env)
    try:
        with interrupt_on_signals((signal.SIGTERM,)):  # rows kept and runs killed as on Ctrl-C
            rows = _run(bench_cases, options, cfg, out, ray_address, runtime_env, resume is not None)
    except KeyboardInterrupt as e:
        stderr.print(f"stopped: the finished runs are in {out / 'runs.csv'}; go on with --resume {out}")
        raise typer.Exit(128 + (signal.Signals[str(e)] if isinstance(e, Terminated) else signal.SIGINT))
    except RuntimeError as e:  # BenchStalled
        stderr.print(f"[bold red]STOPPED[/] {e}; the finished runs are in {out / 'runs.csv'}")
        raise typer.Exit(EXIT_FAILED)

    if not rows:
        fail_input(f"{out}: no run to do and no row there")
    (out / "summary.md").write_text(summary_markdown(rows, f"Benchmark: {len({r.case for r in rows})} cases, "
                                                           f"{len(rows)} runs"), encoding="utf-8")
    fig = plot_fig4(rows, out / "fig4.png")
    summaries = summarize(rows)
    invalid = [r for r in rows if r.status == Status.INVALID.value]
    crashed = [r for r in rows if r.status == Status.CRASHED.value]
    for r in invalid + crashed:
        what = "INVALID PLAN" if r.status == Status.INVALID.value else "CRASHED"
        stderr.print(f"[bold red]{what}[/] {r.planner} on {r.case} (seed {r.seed}): {r.error}")

    keys = ("completion", "actions_mean", "actions_over_bound", "plan_time_mean_s", "plan_time_median_s",
            "robot_time_mean_s", "runs", "solved", "unsolved", "timeout", "crashed", "invalid")
    payload = {"planners": {p: {k: getattr(s, k) for k in keys} for p, s in summaries.items()},
               "runs": len(rows), "invalid": len(invalid), "crashed": len(crashed),
               "csv": str(out / "runs.csv"), "summary": str(out / "summary.md"), "figure": str(fig)}
    if not as_json:
        from rich.console import Console

        console = Console()
        if not console.is_terminal:
            console = Console(width=160)  # piped to a file: no need to squeeze the tables
        console.print(_table("Table I", [_SHORT.get(h, h) for h in TABLE_ONE_HEADER], table_one_rows(summaries)))
        console.print(_table("Per case: solved/trials, actions, robot time, plan time",
                             *per_case_compact(per_case(rows), list(dict.fromkeys(r.planner for r in rows)))))
        console.print("u/t/c/i: unsolved/timeout/crashed/invalid runs; robot time and actions over solved runs")
        console.print(f"wrote {out / 'runs.csv'}, {out / 'summary.md'}, {fig}")
    finish(payload, as_json, ok=not (invalid or crashed))


def _table(title: str, header: list[str], rows: list[list[str]]) -> Table:
    table = Table(title=title, box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False, collapse_padding=True)
    for h in header:
        table.add_column(h, no_wrap=True)
    for row in rows:
        table.add_row(*row)
    return table


def _runtime_env(text: str | None) -> dict | None:
    """``--ray-runtime-env``: JSON text, or a JSON/YAML file holding one mapping."""
    if text is None:
        return None
    import json

    import yaml

    path = Path(text)
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8")) if path.is_file() else json.loads(text)
    except (OSError, ValueError, yaml.YAMLError) as e:
        raise InputError(f"--ray-runtime-env: neither a JSON mapping nor a readable file ({e})".splitlines()[0])
    if not isinstance(doc, dict):
        raise InputError("--ray-runtime-env: must be a mapping (e.g. {\"env_vars\": {...}})")
    return doc


def _run(cases, options, cfg, out: Path, ray_address: str | None, runtime_env: dict | None, resume: bool):
    """The runs, locally one after another or as Ray tasks, under a progress bar on stderr."""
    from remp_robot.bench.runner import jobs, read_runs, run_bench

    total = len(jobs(cases, options))
    done = total - len(jobs(cases, options, {r.key for r in read_runs(out / "runs.csv")})) if resume else 0
    with Progress(TextColumn("[bold]bench"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TextColumn("{task.fields[now]}"), console=stderr, transient=True,
                  redirect_stdout=False, redirect_stderr=False) as bar:
        task = bar.add_task("bench", total=total, completed=done, now="")

        def on_row(r) -> None:
            bar.update(task, advance=1, now=f"{r.case} · {r.planner} · seed {r.seed}: {r.status}")

        if ray_address is None:
            return run_bench(cases, options, cfg, out, resume=resume, on_row=on_row,
                             on_start=lambda c, p, t: bar.update(task, now=f"{c.name} · {p} · trial "
                                                                        f"{t + 1}/{options.trials}"))
        from remp_robot.bench.ray_pool import run_bench_ray

        with _stdout_to_stderr():  # Ray prints its workers' deaths on stdout: keep it one JSON object
            return run_bench_ray(cases, options, cfg, out, ray_address, runtime_env, on_row=on_row, resume=resume,
                                 on_connected=lambda n: bar.update(task, completed=total - n,
                                                                   now=f"{n} runs on Ray at {ray_address}"))


@contextlib.contextmanager
def _stdout_to_stderr():
    """File descriptor 1 and ``sys.stdout`` point at stderr inside, and are put back after."""
    sys.stdout.flush()
    saved, saved_obj = os.dup(1), sys.stdout
    try:
        os.dup2(2, 1)
        sys.stdout = sys.stderr
        yield
    finally:
        with contextlib.suppress(OSError, ValueError):
            sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        sys.stdout = saved_obj
