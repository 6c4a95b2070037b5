"""``remp-robot bench plan|sim|loop|perception|summary|compare``: benchmarks writing result rows.

``bench CASES...`` means ``bench plan CASES...`` (the paper's Table I metrics).  Every
benchmark writes ``DIR/rows.jsonl`` (one ``remp-bench-row/1`` row per run, see
:mod:`remp_robot.bench.rows`) and ``DIR/bench.json``, and resumes with ``--resume DIR``.
"""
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

from typer.core import TyperGroup

from remp_robot.cli.common import EXIT_FAILED, Typer, check_planners, emit, fail_input, finish, stderr
from remp_robot.cli.main import app
from remp_robot.cli.options import Budget, ConfigFile, Json, Overrides, Verbose, setup
from remp_robot.errors import InputError
from remp_robot.loop.signals import Terminated, interrupt_on_signals
from remp_robot.model.files import ensure_dir

_SHORT = {"robot time": "robot t", "completion": "done", "plan time": "plan t", "actions ÷ bound": "÷ bound",
          "median plan time": "median t", "p90 plan time": "p90 t", "max plan time": "max t",
          "unsolved/timeout/crashed/invalid": "u/t/c/i"}


_HEADLINE = ("completion", "actions_mean", "actions_over_bound", "plan_time_mean_s", "plan_time_median_s",
             "plan_time_p90_s", "plan_time_max_s", "robot_time_mean_s", "runs", "solved", "unsolved", "timeout",
             "crashed", "invalid")


class _PlanByDefault(TyperGroup):
    """``bench CASES...`` is ``bench plan CASES...`` (the contract of the first ``bench``)."""

    def parse_args(self, ctx, args):
        if args and args[0] not in self.commands and args[0] not in ("--help", "-h"):
            args = ["plan", *args]
        return super().parse_args(ctx, args)


bench_app = Typer(name="bench", cls=_PlanByDefault, no_args_is_help=True,
                  help="Benchmarks writing result rows (plan, sim, loop, perception) and tables from them "
                       "(summary, compare).  `bench CASES...` is `bench plan CASES...`.")
app.add_typer(bench_app, name="bench")


Cases = typer.Argument(..., metavar="CASES...", help="remp-scene/1 files or folders of them")
Resume = typer.Option(None, "--resume", metavar="DIR", help="go on with the benchmark in DIR: keep its rows, skip "
                                                            "their (case, planner, seed)")
RayAddress = typer.Option(None, "--ray-address", metavar="HOST:PORT|auto", help="run every run as a task on this "
                          "Ray cluster (auto: RAY_ADDRESS or the cluster on this machine)")
RayEnv = typer.Option(None, "--ray-runtime-env", metavar="JSON|FILE",
                      help="Ray runtime_env for the tasks (JSON text, or a JSON/YAML file)")


@bench_app.command("plan")
def bench(
    cases: list[Path] = Cases,
    planners: list[str] = typer.Option(..., "--planner", metavar="P", help="planner name; repeat for several"),
    trials: int = typer.Option(5, "--trials", metavar="T", min=1, help="runs per case and planner (seeds S..S+T-1)"),
    out: Optional[Path] = typer.Option(None, "--out", metavar="DIR",
                                       help="folder for rows.jsonl, summary.md, fig4.png, plans/"),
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
    ray_address: Optional[str] = RayAddress, ray_runtime_env: Optional[str] = RayEnv,
    resume: Optional[Path] = Resume,
    as_json: Json = False,
    verbose: Verbose = 0,
):
    """Run planners over cases, each run in its own hard-bounded process.

    Writes DIR/rows.jsonl (one row per run, whatever happened), DIR/summary.md (Table I
    and a per-case table), DIR/fig4.png and every plan under DIR/plans/<planner>/.
    Every plan is checked with the project's validator; an invalid plan counts as a
    failed run.  JSON ``planners``: completion over all runs; actions, actions ÷ lower
    bound and robot time are means over solved runs; plan times over all runs.

    Exit 0 when every run finished with a valid plan or was cut by a time bound (solved
    or not); 1 when some run returned an invalid plan or crashed; 2 on bad input.
    """
    from remp_robot.bench.plot import plot_fig4
    from remp_robot.bench.runner import BenchOptions, Status, collect_cases, with_proven_bounds
    from remp_robot.bench.table import (
        TABLE_ONE_HEADER, per_case, per_case_compact, summarize, summary_markdown, table_one_rows,
    )

    out = _folder(out, resume)
    check_planners(planners)
    planners = list(dict.fromkeys(planners))
    cfg = setup(verbose, config, overrides)
    bench_cases = with_proven_bounds(collect_cases(cases), cfg)
    if time_limit is None:  # the config's bound on a planning run: the kill follows it
        time_limit = cfg.planning.time_limit_s
    options = BenchOptions(tuple(planners), trials, seed, workers, budget, time_limit, hard_limit)
    runtime_env = _runtime_env(ray_runtime_env)
    with _stoppable(out):
        rows = _run(bench_cases, options, cfg, out, ray_address, runtime_env, resume is not None)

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

    cases = per_case(rows)
    payload = {"planners": {p: {k: getattr(s, k) for k in _HEADLINE} for p, s in summaries.items()},
               "optimum": {c.case: c.optimum for c in cases}, "runs": len(rows), "invalid": len(invalid), "crashed": len(crashed),
               "rows_file": str(out / "rows.jsonl"), "summary": str(out / "summary.md"), "figure": str(fig)}
    if not as_json:
        from rich.console import Console

        console = Console()
        if not console.is_terminal:
            console = Console(width=160)  # piped to a file: no need to squeeze the tables
        console.print(_table("Table I", [_SHORT.get(h, h) for h in TABLE_ONE_HEADER], table_one_rows(summaries)))
        console.print(_table("Per case: solved/trials, actions, robot time, plan time",
                             *per_case_compact(cases, list(dict.fromkeys(r.planner for r in rows)))))
        console.print("u/t/c/i: unsolved/timeout/crashed/invalid runs; robot time and actions over solved runs")
        console.print(f"wrote {out / 'rows.jsonl'}, {out / 'summary.md'}, {fig}")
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
    done = total - len(jobs(cases, options, {r.key for r in read_runs(out)})) if resume else 0
    with _progress("bench", total, done) as (bar, task, on_row):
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
def _stoppable(out: Path):
    """SIGTERM as Ctrl-C (the finished rows kept, the runs killed); either, or a stall, ends the command
    with the next step in words."""
    try:
        with interrupt_on_signals((signal.SIGTERM,)):
            yield
    except KeyboardInterrupt as e:
        stderr.print(f"stopped: the finished runs are in {out / 'rows.jsonl'}; go on with --resume {out}")
        raise typer.Exit(128 + (signal.Signals[str(e)] if isinstance(e, Terminated) else signal.SIGINT))
    except RuntimeError as e:  # BenchStalled
        stderr.print(f"[bold red]STOPPED[/] {e}; the finished runs are in {out / 'rows.jsonl'}")
        raise typer.Exit(EXIT_FAILED)


@contextlib.contextmanager
def _progress(label: str, total: int, done: int = 0):
    """A progress bar on stderr: ``(bar, task, on_row)``, ``on_row`` advancing it by one finished row."""
    with Progress(TextColumn(f"[bold]{label}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TextColumn("{task.fields[now]}"), console=stderr, transient=True,
                  redirect_stdout=False, redirect_stderr=False) as bar:
        task = bar.add_task("bench", total=total, completed=done, now="")
        yield bar, task, lambda r: bar.update(task, advance=1, now=f"{r.case} · {r.planner} · seed {r.seed}: "
                                                                   f"{r.outcome.value}")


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


# ----------------------------------------------------------------------- sim, loop, perception
Out = typer.Option(None, "--out", metavar="DIR", help="folder for rows.jsonl and what the runs write")


def _folder(out: Optional[Path], resume: Optional[Path]) -> Path:
    from remp_robot.bench.rows import ROWS_FILE

    if out is None and resume is None:
        fail_input("missing --out DIR (or --resume DIR)")
    if out is not None and resume is not None and out.resolve() != resume.resolve():
        fail_input(f"--out {out} and --resume {resume}: give one folder")
    if resume is not None and not (resume / ROWS_FILE).is_file():
        fail_input(f"--resume {resume}: no {ROWS_FILE} there")
    folder = out if out is not None else resume
    if folder.exists() and not folder.is_dir():
        fail_input(f"--out {folder}: exists and is not a folder")
    ensure_dir(folder)  # a folder that cannot be made or written: exit 2 before any run
    return folder


def _headline(rows) -> dict:
    """The contract's ``planners`` figures (Table I's) for any benchmark's rows (``None`` where they do not apply)."""
    from types import SimpleNamespace

    from remp_robot.bench.table import summarize

    def run(r):
        a, lb = r.fig("actions"), r.fig("lower_bound")
        return SimpleNamespace(planner=r.planner, status=r.outcome.value, plan_time_s=r.fig("plan_time_s"), actions=a,
                               actions_over_bound=a / lb if a is not None and lb else None,
                               robot_time_s=r.fig("robot_time_s"))

    return {p: {k: getattr(s, k) for k in _HEADLINE} for p, s in summarize([run(r) for r in rows]).items()}


def _sweep(bench_name: str, cases: list[Path], planners: list[str], trials: int, seed: int, out: Path,
           resume: bool, run, spec, meaning: dict, ray_address, ray_runtime_env, num_cpus: int, as_json: bool):
    from remp_robot.bench.rows import RowContext
    from remp_robot.bench.runner import collect_cases
    from remp_robot.bench.summary import tables, tables_markdown
    from remp_robot.bench.sweep import sweep, tasks

    bench_cases = collect_cases(cases)
    todo = tasks(bench_cases, planners, trials, seed)
    ctx = RowContext.here(bench_name, meaning)
    runtime_env = _runtime_env(ray_runtime_env)
    with _progress(f"bench {bench_name}", len(todo)) as (_, _, on_row), _stoppable(out), \
            (_stdout_to_stderr() if ray_address else contextlib.nullcontext()):
        rows = sweep(todo, run, spec, out, ctx, resume, on_row, ray_address, runtime_env, num_cpus)
    ts = tables(out.name, rows)
    (out / "summary.md").write_text(f"# {out.name}\n\n" + tables_markdown(ts), encoding="utf-8")
    crashed = [r for r in rows if r.outcome.value in ("crashed", "invalid")]
    for r in crashed:
        stderr.print(f"[bold red]{r.outcome.value.upper()}[/] {r.planner} on {r.case} (seed {r.seed}): {r.error}")
    payload = {"planners": _headline(rows), "runs": len(rows), "rows": len(rows), "tables": [t.to_json() for t in ts],
               "rows_file": str(out / "rows.jsonl"), "summary": str(out / "summary.md")}
    if not as_json:
        print(tables_markdown(ts))
    finish(payload, as_json, ok=not crashed)


@bench_app.command("sim")
def bench_sim(
    cases: list[Path] = Cases,
    planners: list[str] = typer.Option(["pmmr"], "--planner", metavar="P", help="planner; repeat for several"),
    trials: int = typer.Option(1, "--trials", metavar="T", min=1),
    seed: int = typer.Option(0, "--seed", metavar="S"),
    plans: Optional[Path] = typer.Option(None, "--plans", metavar="DIR", help="execute DIR/<case>.plan.json "
                                                                              "instead of planning"),
    timeout: float = typer.Option(600.0, "--timeout", metavar="S", min=1.0, help="bound on one execution (s)"),
    out: Optional[Path] = Out, resume: Optional[Path] = Resume,
    ray_address: Optional[str] = RayAddress, ray_runtime_env: Optional[str] = RayEnv,
    config: ConfigFile = None, overrides: Overrides = [], as_json: Json = False, verbose: Verbose = 0,
):
    """Open-loop plans executed in the PyBullet cell, scored by the sim's truth (one row per case and seed)."""
    from remp_robot.bench import simrun

    folder = _folder(out, resume)
    check_planners(planners)
    cfg = setup(verbose, config, overrides)
    spec = simrun.SimSpec(cfg, folder, plans, timeout_s=timeout)
    _sweep("sim", cases, list(dict.fromkeys(planners)), trials, seed, folder, resume is not None, simrun.run, spec,
           simrun.settings(spec), ray_address, ray_runtime_env, max(1, cfg.planning.workers), as_json)


@bench_app.command("loop")
def bench_loop(
    cases: list[Path] = Cases,
    backend: str = typer.Option("sim", "--backend", help="sim, or emulated (a fresh `emulate serve` a run)"),
    appearance: Optional[str] = typer.Option(None, "--appearance", help="the sim's look of the objects: plain, "
                                             "printed, one_color, thin, thin_printed"),
    planner: Optional[str] = typer.Option(None, "--planner", metavar="P", help="the loop's planner (default: "
                                                                              "loop.planner)"),
    trials: int = typer.Option(1, "--trials", metavar="N", min=1, help="runs per case (seeds S..S+N-1)"),
    seed: int = typer.Option(0, "--seed", metavar="S"),
    timeout: float = typer.Option(900.0, "--timeout", metavar="S", min=1.0, help="bound on one loop run (s)"),
    record: bool = typer.Option(False, "--record", help="record each run's session under DIR/runs/"),
    out: Optional[Path] = Out, resume: Optional[Path] = Resume,
    ray_address: Optional[str] = RayAddress, ray_runtime_env: Optional[str] = RayEnv,
    config: ConfigFile = None, overrides: Overrides = [], as_json: Json = False, verbose: Verbose = 0,
):
    """The closed loop per case: a goal photo of its goal state, the whole `run`, the truth after it.

    Rows: at goal in truth (the execution tolerance, 5 mm / 3° by default), actions, the
    open-loop plan's length for the same case and seed, replans, robot time, wall time,
    the worst object's error, and the reason of any failure."""
    from remp_robot.bench import loop

    if backend not in ("sim", "emulated"):
        fail_input(f"--backend {backend}: sim or emulated")
    folder = _folder(out, resume)
    extra = [f"sim.appearance={appearance}"] if appearance else []
    extra += [f"loop.planner={planner}"] if planner else []
    cfg = setup(verbose, config, [*overrides, *extra])
    check_planners([cfg.loop.planner])
    spec = loop.LoopSpec(backend, cfg, folder, timeout_s=timeout,
                         config_files=(str(config),) if config else (), overrides=tuple([*overrides, *extra]),
                         record=record)
    _sweep("loop", cases, [cfg.loop.planner], trials, seed, folder, resume is not None, loop.run, spec,
           loop.settings(spec), ray_address, ray_runtime_env, max(1, cfg.planning.workers), as_json)


@bench_app.command("perception")
def bench_perception(
    cases: list[Path] = Cases,
    conditions: list[str] = typer.Option([], "--condition", help="plain, printed, one_color, thin, thin_printed, "
                                                                 "lighting (repeatable; default: all)"),
    segmenter: str = typer.Option("depth", "--segmenter"),
    timeout: float = typer.Option(600.0, "--timeout", metavar="S", min=1.0, help="bound on one case (s)"),
    out: Optional[Path] = Out, resume: Optional[Path] = Resume,
    ray_address: Optional[str] = RayAddress, ray_runtime_env: Optional[str] = RayEnv,
    as_json: Json = False, verbose: Verbose = 0,
):
    """Perception on sim renders of each case's start and goal, scored by the sim's truth."""
    from remp_robot.bench import perception

    unknown = [c for c in conditions if c not in perception.CONDITIONS]
    if unknown:
        fail_input(f"--condition {unknown[0]}: one of {', '.join(perception.CONDITIONS)}")
    folder = _folder(out, resume)
    setup(verbose, None, [])
    spec = perception.PerceptionSpec(segmenter, timeout)
    _sweep("perception", cases, conditions or list(perception.CONDITIONS), 1, 0, folder, resume is not None,
           perception.run, spec, perception.settings(spec), ray_address, ray_runtime_env, 1, as_json)


# ----------------------------------------------------------------------- tables
@bench_app.command("summary")
def bench_summary(
    folders: list[Path] = typer.Argument(..., metavar="DIR...", help="result folders (each with rows.jsonl)"),
    markdown: bool = typer.Option(False, "--markdown", help="print Markdown (docs/results.md is made this way)"),
    as_json: Json = False,
):
    """Tables from the rows of each folder, one section a folder (with the folder's NOTE.md under its heading)."""
    from remp_robot.bench.summary import RESULTS_HEADER, load, load_notes, markdown as to_markdown, summary

    dirs = [f for f in folders if f.is_dir()]
    sets = summary(load(dirs), load_notes(dirs))
    payload = {"rows": sum(len(s.rows) for s in sets), "tables": [t.to_json() for s in sets for t in s.tables]}
    if as_json:
        finish(payload, True)
    emit(payload, False, to_markdown(sets, RESULTS_HEADER if markdown else "").rstrip("\n"))
    raise typer.Exit(0)


@bench_app.command("compare")
def bench_compare(
    folders: list[str] = typer.Argument(..., metavar="[NAME=]DIR...", help="result folders, named by their folder "
                                                                           "or NAME"),
    common: bool = typer.Option(False, "--common", help="only the (case, seed) pairs every folder has"),
    as_json: Json = False,
):
    """Folders side by side (ablations, before and after): one table row per folder."""
    from remp_robot.bench.summary import compare, load, tables_markdown

    sets = load(folders)
    ts = compare(sets, common)
    payload = {"rows": sum(len(r) for r in sets.values()), "tables": [t.to_json() for t in ts]}
    emit(payload, as_json, tables_markdown(ts).rstrip("\n"))
    raise typer.Exit(0)
