"""``remp-robot bench CASES... --planner P --trials T --out DIR``: the paper's Table I metrics."""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Optional

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich import box
from rich.table import Table

from remp_robot.cli.common import EXIT_FAILED, EXIT_OK, emit, fail_input, setup_logging, stderr
from remp_robot.cli.main import app
from remp_robot.errors import InputError

log = logging.getLogger(__name__)
_SHORT = {"robot time": "robot t", "completion": "done", "plan time": "plan t", "actions ÷ bound": "÷ bound",
          "median plan time": "median t", "unsolved/timeout/crashed/invalid": "u/t/c/i"}


def _known_planners() -> list[str]:
    from remp_robot.planning import api

    try:
        return api.planner_names()
    except Exception as e:  # a planner module that does not import yet: use what is registered
        log.warning("some built-in planners did not load (%s: %s)", type(e).__name__, e)
        return sorted(api.PLANNERS)


@app.command("bench")
def bench(
    cases: list[Path] = typer.Argument(..., metavar="CASES...", help="remp-scene/1 files or folders of them"),
    planners: list[str] = typer.Option(..., "--planner", metavar="P", help="planner name; repeat for several"),
    trials: int = typer.Option(5, "--trials", metavar="T", help="runs per case and planner (seeds S..S+T-1)"),
    out: Path = typer.Option(..., "--out", metavar="DIR", help="folder for runs.csv, summary.md, fig4.png, plans/"),
    seed: int = typer.Option(0, "--seed", metavar="S", help="seed of the first trial"),
    workers: int = typer.Option(0, "--workers", metavar="K", help="planner worker processes (0 = every core)"),
    budget: Optional[float] = typer.Option(None, "--budget", metavar="S", help="per-decision time budget (s)"),
    time_limit: Optional[float] = typer.Option(None, "--time-limit", metavar="S",
                                               help="the planner's bound for a whole run (s)"),
    hard_limit: Optional[float] = typer.Option(None, "--hard-limit", metavar="S",
                                               help="kill a run after this wall time (s); default "
                                                    "1.25 × time limit + 10, or 900"),
    config: Optional[Path] = typer.Option(None, "--config", metavar="YAML", help="config file"),
    overrides: list[str] = typer.Option([], "--set", metavar="KEY=VALUE", help="config override, repeatable"),
    as_json: bool = typer.Option(False, "--json", help="print one JSON object"),
    verbose: int = typer.Option(0, "--verbose", "-v", count=True, help="more logging on stderr"),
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
    from remp_robot.bench.runner import BenchOptions, Status, collect_cases, run_bench
    from remp_robot.bench.table import (
        TABLE_ONE_HEADER, per_case, per_case_compact, summarize, summary_markdown, table_one_rows,
    )
    from remp_robot.config import load_config

    setup_logging(verbose)
    if trials < 1:
        fail_input(f"--trials {trials}: must be at least 1")
    for name, value in (("--budget", budget), ("--time-limit", time_limit), ("--hard-limit", hard_limit)):
        if value is not None and value <= 0:
            fail_input(f"{name} {value:g}: must be positive")
    if workers < 0:
        fail_input(f"--workers {workers}: must be 0 (every core) or more")
    if out.exists() and not out.is_dir():
        fail_input(f"--out {out}: exists and is not a folder")
    known = _known_planners()
    unknown = [p for p in planners if p not in known]
    if unknown:
        fail_input(f"unknown planner {unknown[0]!r} (valid: {', '.join(known) or 'none registered'})")
    planners = list(dict.fromkeys(planners))
    try:
        cfg = load_config(config, overrides)
        bench_cases = collect_cases(cases)
    except InputError as e:
        fail_input(str(e))
    options = BenchOptions(tuple(planners), trials, seed, workers, budget, time_limit, hard_limit)

    total = len(bench_cases) * trials * len(planners)
    with Progress(TextColumn("[bold]bench"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TextColumn("{task.fields[now]}"), console=stderr, transient=True,
                  redirect_stdout=False, redirect_stderr=False) as bar:
        task = bar.add_task("bench", total=total, now="")
        rows = run_bench(
            bench_cases, options, cfg, out,
            on_start=lambda c, p, t: bar.update(task, now=f"{c.name} · {p} · trial {t + 1}/{trials}"),
            on_row=lambda r: bar.update(task, advance=1),
        )

    (out / "summary.md").write_text(summary_markdown(rows, f"Benchmark: {len(bench_cases)} cases × "
                                                           f"{trials} trials"), encoding="utf-8")
    fig = plot_fig4(rows, out / "fig4.png")
    summaries = summarize(rows)
    invalid = [r for r in rows if r.status == Status.INVALID.value]
    crashed = [r for r in rows if r.status == Status.CRASHED.value]
    for r in invalid:
        stderr.print(f"[bold red]INVALID PLAN[/] {r.planner} on {r.case} (seed {r.seed}): {r.error}")
    for r in crashed:
        stderr.print(f"[bold red]CRASHED[/] {r.planner} on {r.case} (seed {r.seed}): {r.error}")

    if as_json:
        keys = ("completion", "actions_mean", "actions_over_bound", "plan_time_mean_s", "plan_time_median_s",
                "robot_time_mean_s", "runs", "solved", "unsolved", "timeout", "crashed", "invalid")
        payload = {
            "planners": {p: {k: getattr(s, k) for k in keys} for p, s in summaries.items()},
            "runs": len(rows), "invalid": len(invalid), "crashed": len(crashed),
            "csv": str(out / "runs.csv"), "summary": str(out / "summary.md"), "figure": str(fig),
        }
        emit(payload, True)
    else:
        from rich.console import Console

        console = Console()
        if not console.is_terminal:
            console = Console(width=160)  # piped to a file: no need to squeeze the tables
        t1 = Table(title="Table I", box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False, collapse_padding=True)
        for h in TABLE_ONE_HEADER:
            t1.add_column(_SHORT.get(h, h), no_wrap=True)
        for row in table_one_rows(summaries):
            t1.add_row(*row)
        console.print(t1)
        head, body = per_case_compact(per_case(rows), planners)
        t2 = Table(title="Per case: solved/trials, actions, robot time, plan time", box=box.SIMPLE_HEAD,
                   show_edge=False, pad_edge=False, collapse_padding=True)
        for h in head:
            t2.add_column(h, no_wrap=True)
        for row in body:
            t2.add_row(*row)
        console.print(t2)
        console.print("u/t/c/i: unsolved/timeout/crashed/invalid runs; robot time and actions over solved runs")
        console.print(f"wrote {out / 'runs.csv'}, {out / 'summary.md'}, {fig}")
    raise typer.Exit(EXIT_FAILED if invalid or crashed else EXIT_OK)
