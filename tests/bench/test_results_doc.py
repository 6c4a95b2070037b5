"""docs/results.md is what `bench summary docs/results/* --markdown` makes of the committed rows."""
from __future__ import annotations

from pathlib import Path

from remp_robot.bench.rows import read_rows
from remp_robot.bench.summary import RESULTS_HEADER, load, load_notes, markdown, summary

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"


def test_results_md_is_up_to_date():
    folders = sorted(p for p in RESULTS.iterdir() if p.is_dir())
    want = markdown(summary(load(folders), load_notes(folders)), RESULTS_HEADER)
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


def test_a_sets_note_stands_under_its_heading(tmp_path):
    """What the rows cannot say (the load a set ran under) goes in the folder's NOTE.md."""
    src = RESULTS / "loop-emulated-pmmr-load7"
    for name in ("loop-emulated-pmmr-load7", "no-note"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "rows.jsonl").write_text((src / "rows.jsonl").read_text(encoding="utf-8"), encoding="utf-8")
    (tmp_path / "loop-emulated-pmmr-load7" / "NOTE.md").write_text("Run at a load of 7.\n", encoding="utf-8")
    folders = sorted(tmp_path.iterdir())
    text = markdown(summary(load(folders), load_notes(folders)))
    noted, plain = text.split("## no-note")[0], text.split("## no-note")[1]
    assert "\nRun at a load of 7.\n" in noted and "Run at a load" not in plain
