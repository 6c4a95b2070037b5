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


def _help(*args: str) -> str:
    res = CliRunner().invoke(app, [*args], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    return res.output


def _commands(group=app, prefix=()):
    """Every command path of the app, subcommands of groups included."""
    for c in group.registered_commands:
        yield (*prefix, c.name or c.callback.__name__)
    for g in group.registered_groups:
        yield from _commands(g.typer_instance, (*prefix, g.name))


def test_h_is_help_and_completion_can_be_installed():
    root = _help("-h")
    assert "--install-completion" in root and "Usage:" in root
    assert "Usage:" in _help("config", "show", "-h") and "Usage:" in _help("run", "-h")


@pytest.mark.parametrize("path", sorted(set(_commands())))
def test_set_config_and_verbose_read_alike_in_every_help(path):
    text = _help(*path, "--help")
    lines = [ln for ln in text.splitlines() if ln.lstrip("│ ").startswith("--set ")]
    assert all("KEY=VALUE" in ln for ln in lines), lines
    if "--verbose" in text:
        assert "-vv" in text and "counted" in text


def test_planner_segmenter_and_push_rule_are_choices_in_help():
    text = _help("run", "--help")
    assert "hbfs|pmmr" in text and "depth|sam" in text and "scene|size|height|none|all" in text
    assert "hbfs|pmmr" in _help("plan", "--help")
