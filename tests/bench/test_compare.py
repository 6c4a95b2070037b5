"""Benchmark folders side by side: one row per variant, optionally only the runs all share."""
from __future__ import annotations

from remp_robot.bench.compare import common_runs, compare_markdown, load_variants, main
from remp_robot.bench.rows import RowSink, RunRow


def _row(case: str, seed: int, status: str, actions: int | None) -> RunRow:
    solved = status == "solved"
    return RunRow(case, "pmmr", 0, seed, status, solved, True if actions is not None else None, actions, 0, 4,
                  actions / 4 if solved else None, 10.0, 10.5, 50.0 if solved else None, 50.0, 4, "", "")


def _folder(path, rows):
    with RowSink(path) as sink:
        for r in rows:
            sink.write(r)
    return path


def test_variants_side_by_side_and_common_runs(tmp_path, capsys):
    a = _folder(tmp_path / "a", [_row("4.1", 0, "solved", 4), _row("4.2", 0, "solved", 6)])
    b = _folder(tmp_path / "b", [_row("4.1", 0, "timeout", None)])
    variants = load_variants([f"PMMR-10={a}", f"D=3={b}"])
    assert {n: [r.planner for r in rs] for n, rs in variants.items()} == {"PMMR-10": ["PMMR-10"] * 2, "D=3": ["D=3"]}
    md = compare_markdown(variants)
    assert "| PMMR-10 | 50.00s | 100.00% | 5.00 |" in md and "| D=3 | – | 0.00% | – |" in md
    common = common_runs(variants)
    assert [r.case for r in common["PMMR-10"]] == ["4.1"]
    assert main([f"PMMR-10={a}", f"D=3={b}", "--common"]) == 0
    out = capsys.readouterr().out
    assert "| PMMR-10 | 50.00s | 100.00% | 4.00 |" in out and "| 4.2 |" not in out
    assert main(["no-equals-sign"]) == 2
