"""docs/results.md is what `bench summary docs/results/* --markdown` makes of the committed rows."""
from __future__ import annotations

from pathlib import Path

from remp_robot.bench.rows import read_rows
from remp_robot.bench.summary import RESULTS_HEADER, load, markdown, summary

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"


def test_results_md_is_up_to_date():
    folders = sorted(p for p in RESULTS.iterdir() if p.is_dir())
    want = markdown(summary(load(folders)), RESULTS_HEADER)
    have = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    assert have == want, ("docs/results.md is stale: run `remp-robot bench summary docs/results/* --markdown "
                          "> docs/results.md`")


def test_every_result_set_has_rows_and_the_command_that_made_them():
    for folder in sorted(p for p in RESULTS.iterdir() if p.is_dir()):
        rows = read_rows(folder)  # each row checked against the schema
        assert rows, folder
        assert all(r.command for r in rows), folder
        commands = (folder / "command.txt").read_text(encoding="utf-8").splitlines()
        assert set(commands) == {r.command for r in rows}, folder
