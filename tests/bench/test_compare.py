"""Tables from rows: bench summary and compare, and the row schema they read."""
from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from remp_robot.bench.rows import Row, RowContext, RowSink, RunRow, read_rows, read_runs
from remp_robot.bench.summary import compare, load, markdown, summary
from remp_robot.errors import InputError


def _row(case: str, seed: int, status: str, actions: int | None) -> RunRow:
    solved = status == "solved"
    return RunRow(case, "pmmr", 0, seed, status, solved, True if actions is not None else None, actions, 0, 4,
                  actions / 4 if solved else None, 10.0, 10.5, 50.0 if solved else None, 50.0, 4, "", "")


def _folder(path, rows, bench="plan"):
    with RowSink(path, context=RowContext.here(bench, {"bench": bench}, "remp-robot bench test")) as sink:
        for r in rows:
            sink.write(r)
    return path


def test_schema_checks_figures_per_benchmark():
    ok = Row(bench="loop", case="4.1", seed=0, outcome="solved",
             figures={"n_objects": 4, "at_goal": True, "wall_s": 3.0, "actions": 5})
    assert ok.ok and ok.fig("actions") == 5
    with pytest.raises(ValidationError, match="at_goal"):
        Row(bench="loop", case="4.1", seed=0, outcome="solved", figures={"n_objects": 4, "wall_s": 3.0})
    with pytest.raises(ValidationError, match="extra"):
        Row(bench="plan", case="4.1", outcome="solved",
            figures={"n_objects": 4, "lower_bound": 4, "plan_time_s": 1, "wall_s": 1, "typo_s": 2})
    with pytest.raises(ValidationError):
        Row(bench="plan", case="4.1", outcome="fine", figures={})


def test_a_broken_line_is_refused_with_its_place(tmp_path):
    _folder(tmp_path / "a", [_row("4.1", 0, "solved", 4)])
    with open(tmp_path / "a" / "rows.jsonl", "a") as fh:
        fh.write(json.dumps({"format": "remp-bench-row/1", "bench": "plan", "case": "x", "outcome": "solved"}) + "\n")
    with pytest.raises(InputError, match=r"rows.jsonl:2: not a remp-bench-row/1 row"):
        read_rows(tmp_path / "a")


def test_summary_and_compare(tmp_path):
    a = _folder(tmp_path / "a", [_row("4.1", 0, "solved", 4), _row("4.2", 0, "solved", 6)])
    b = _folder(tmp_path / "b", [_row("4.1", 0, "timeout", None)])
    sets = load([a, f"D=3={b}"])
    assert list(sets) == ["a", "D=3"]
    md = markdown(summary(sets), "# R")
    assert md.startswith("# R\n") and "## a" in md and "- made by: `remp-robot bench test`" in md
    assert "| pmmr | 50.00s | 100.00% | 5.00 |" in md and "| pmmr | – | 0.00% | – |" in md
    assert "| 4.1 | pmmr | 0 | timeout |" in md  # a failed run is listed with its outcome
    table_one = compare(sets)[0]
    assert [r[0] for r in table_one.rows] == ["a", "D=3"]
    common = compare(sets, common=True)
    assert [r[3] for r in common[0].rows] == ["4.00", "–"]  # only 4.1, which both have


def test_loop_table_counts_runs_against_the_open_loop_plan(tmp_path):
    ctx = RowContext.here("loop", {"bench": "loop", "backend": "sim", "appearance": "plain"}, "x")
    rows = [ctx.row(case=f"c{i}", planner="pmmr", outcome="solved" if ok else "unsolved", error="" if ok else "far",
                    figures={"n_objects": 3, "at_goal": ok, "wall_s": 10.0, "actions": a, "open_loop_actions": 4,
                             "robot_time_s": 30.0, "worst_position_error_m": 0.001, "worst_angle_error_rad": 0.01})
            for i, (ok, a) in enumerate([(True, 4), (True, 5), (True, 9), (False, 12)])]
    with RowSink(tmp_path / "l", context=ctx) as sink:
        for r in rows:
            sink.write(r)
    (table, failed) = summary(load([tmp_path / "l"]))[0].tables
    assert table.rows[0][:8] == ["pmmr", "sim", "plain", "4", "3/4", "6.00", "2/3", "1"]
    assert failed.rows == [["c3", "pmmr", "0", "unsolved", "far"]]


def test_the_per_case_table_says_what_is_known_of_each_optimum():
    from remp_robot.bench.table import per_case, per_case_compact

    rows = [_row("at", 0, "solved", 4), _row("at", 1, "solved", 5),  # one seed at the bound of 4
            _row("above", 0, "solved", 6), _row("above", 1, "solved", 5),
            _row("none", 0, "unsolved", None)]
    cases = {c.case: c for c in per_case(rows)}
    assert cases["at"].optimum == "optimal"
    assert cases["above"].optimum == "bound 4..5" and cases["above"].best_actions == 5
    assert cases["none"].optimum == "gap"
    head, body = per_case_compact(list(cases.values()), ["pmmr"])
    assert head[3] == "optimum" and {r[0]: r[3] for r in body} == {"at": "optimal", "above": "bound 4..5",
                                                                  "none": "gap"}


def test_a_corridor_bound_in_the_rows_proves_a_plan_above_the_lower_bound_optimal(tmp_path):
    from dataclasses import replace

    from remp_robot.bench.table import per_case

    rows = [replace(_row("proved", 0, "solved", 5), proven_bound=5), replace(_row("open", 0, "solved", 6), proven_bound=5),
            _row("old", 0, "solved", 5)]  # a row from before the corridor bound: the lower bound alone
    read = read_runs(_folder(tmp_path / "f", rows))
    assert [r.proven_bound for r in read] == [5, 5, None]  # kept in the rows' figures
    cases = {c.case: c for c in per_case(read)}
    assert cases["proved"].optimum == "optimal"
    assert cases["open"].optimum == "bound 5..6"
    assert cases["old"].optimum == "bound 4..5"


def test_table_one_gives_the_plan_times_tail():
    from dataclasses import replace

    from remp_robot.bench.table import TABLE_ONE_HEADER, summarize, table_one_rows

    rows = [replace(_row(f"c{k}", 0, "solved", 4), plan_time_s=float(k)) for k in range(1, 11)]
    s = summarize(rows)["pmmr"]
    assert s.plan_time_median_s == 5.5 and s.plan_time_p90_s == 9.1 and s.plan_time_max_s == 10.0
    (line,) = table_one_rows({"pmmr": s})
    cells = dict(zip(TABLE_ONE_HEADER, line))
    assert cells["p90 plan time"] == "9.10s" and cells["max plan time"] == "10.00s"
