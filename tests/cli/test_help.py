"""Every verb's --help: flags are shown as flags, not as options taking a value."""
from __future__ import annotations

import pytest
from typer.testing import CliRunner

from remp_robot.cli.main import _register, app

_register()
VERBS = sorted({c.name or c.callback.__name__ for c in app.registered_commands}
               | {g.name for g in app.registered_groups if g.name})


def test_the_verbs_of_the_cli_contract_exist():
    assert {"check", "plan", "generate", "bench", "sim", "capture", "perceive", "run", "demo", "calibrate",
            "replay", "report"} <= set(VERBS)


@pytest.mark.parametrize("verb", VERBS)
def test_help_shows_no_value_for_flags(verb):
    res = CliRunner().invoke(app, [verb, "--help"], env={"COLUMNS": "160"})
    assert res.exit_code == 0, res.output
    assert "--help" in res.output
    assert "<bool>" not in res.output and "BOOLEAN" not in res.output
