from pathlib import Path

import pytest
import yaml

from remp_robot.config import Config, load_config
from remp_robot.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_default_yaml_matches_code_defaults():
    data = yaml.safe_load((ROOT / "configs" / "default.yaml").read_text())
    assert Config.model_validate(data) == Config()
    assert data == Config().model_dump(mode="json")


def test_file_and_command_line_overrides(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("planning:\n  max_actions: 12\ngeometry:\n  margin_m: 0.002\n")
    cfg = load_config(f, ["planning.max_actions=30", "push_path.search_time_s=0.5"])
    assert cfg.planning.max_actions == 30
    assert cfg.geometry.margin_m == 0.002
    assert cfg.push_path.search_time_s == 0.5
    assert cfg.costs == Config().costs


@pytest.mark.parametrize("item", ["hbfs.nope=1", "geometry.margin_m=-1", "planning.max_actions=abc", "novalue"])
def test_bad_overrides_are_one_line_errors(item):
    with pytest.raises(ConfigError) as e:
        load_config(None, [item])
    assert "\n" not in str(e.value)


# --- layers: profile, files in order, --set ------------------------------------------------
import json  # noqa: E402

from typer.testing import CliRunner  # noqa: E402

import remp_robot.cli.verbs  # noqa: E402,F401  (registers every verb)
from remp_robot.cli.main import app  # noqa: E402
from remp_robot.config import cell_profile, compose  # noqa: E402


def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_a_second_config_file_keeps_the_keys_of_the_first(tmp_path):
    """The issue's trap: `--config a --config b` planned as if only b had been given."""
    a = _write(tmp_path / "a.yaml", "planning:\n  max_actions: 1\n")
    b = _write(tmp_path / "b.yaml", "geometry:\n  margin_m: 0.004\n")
    res = CliRunner().invoke(app, ["plan", str(ROOT / "tests" / "data" / "scene-5.1.json"), "--planner", "hbfs",
                                   "--workers", "1", "--config", str(a), "--config", str(b),
                                   "-o", str(tmp_path / "p.json"), "--json"])
    got = json.loads(res.stdout)
    assert res.exit_code == 1 and not got["solved"] and got["actions"] <= 1, res.stdout


def test_files_merge_in_order_and_set_comes_last(tmp_path):
    a = _write(tmp_path / "a.yaml", "planning:\n  max_actions: 1\n  budget_s: 2.0\nloop:\n  push_rule: size\n")
    b = _write(tmp_path / "b.yaml", "planning:\n  budget_s: 5.0\n")
    lc = compose([a, b], ["loop.push_rule=height"])
    assert lc.config.planning.max_actions == 1 and lc.config.planning.budget_s == 5.0
    assert lc.config.loop.push_rule == "height"
    assert lc.sources["planning.max_actions"] == str(a) and lc.sources["planning.budget_s"] == str(b)
    assert lc.sources["loop.push_rule"] == "--set" and lc.sources["seed"] == "default"


def test_an_unknown_key_names_the_file_that_has_it(tmp_path):
    a = _write(tmp_path / "a.yaml", "planning:\n  max_actions: 1\n")
    b = _write(tmp_path / "b.yaml", "ur:\n  hots: 127.0.0.5\n")
    with pytest.raises(ConfigError, match=r"b\.yaml: config key 'ur\.hots'"):
        compose([a, b])


def test_a_cell_profile_comes_before_config_and_its_calibrations_are_named(tmp_path, monkeypatch):
    monkeypatch.setenv("REMP_ROBOT_CELLS", str(tmp_path / "profiles"))
    d = tmp_path / "profiles" / "lab"
    _write(d / "cell.yaml", "ur:\n  host: 10.0.0.2\nloop:\n  push_rule: size\n")
    _write(d / "hand_eye.yaml", "cell:\n  camera_in_flange: [0, 0.08, 0.03, 0, 0, 0]\n"
                                "provenance:\n  kind: hand-eye\n  date: '2026-01-02T03:04:05Z'\n  quality: fine\n")
    over = _write(tmp_path / "o.yaml", "ur:\n  host: 10.0.0.9\n")
    lc = compose([over], cell="lab")
    assert lc.config.ur.host == "10.0.0.9" and lc.sources["ur.host"] == str(over)
    assert lc.config.loop.push_rule == "size" and lc.sources["loop.push_rule"] == str(d / "cell.yaml")
    assert lc.config.cell.camera_in_flange[1] == 0.08
    assert lc.calibrations()["hand-eye"]["date"] == "2026-01-02T03:04:05Z"
    with pytest.raises(ConfigError, match="no cell profile 'nope'"):
        compose([], cell="nope")


def test_storing_into_a_profile_keeps_the_previous_file(tmp_path):
    prof = cell_profile(str(tmp_path / "lab"), must_exist=False)
    prof.store("table.yaml", "cell:\n  tcp_length_m: 0.1\nprovenance:\n  date: '2026-01-01T00:00:00Z'\n")
    path, prev = prof.store("table.yaml", "cell:\n  tcp_length_m: 0.2\n")
    assert prev is not None and "2026-01-01" in prev.name and "0.1" in prev.read_text()
    assert "0.2" in path.read_text() and prof.history("table.yaml") == [prev]


def test_config_show_prints_each_key_with_its_file(tmp_path):
    a = _write(tmp_path / "a.yaml", "planning:\n  max_actions: 1\n")
    b = _write(tmp_path / "b.yaml", "geometry:\n  margin_m: 0.003\n")
    res = CliRunner().invoke(app, ["config", "show", "--config", str(a), "--config", str(b),
                                   "--set", "seed=4", "--json"])
    assert res.exit_code == 0, res.stderr
    got = json.loads(res.stdout)
    assert got["config"]["planning"]["max_actions"] == 1 and got["config"]["geometry"]["margin_m"] == 0.003
    assert got["sources"]["planning.max_actions"] == str(a) and got["sources"]["seed"] == "--set"
    human = CliRunner().invoke(app, ["config", "show", "--config", str(a), "--config", str(b)]).stdout
    assert any(line.startswith("planning.max_actions") and str(a) in line for line in human.splitlines())


def test_a_legacy_key_names_its_file_for_the_planning_key_it_sets(tmp_path):
    old = _write(tmp_path / "old.yaml", "pmmr:\n  budget_s: 7\n")
    lc = compose([old])
    assert lc.config.planning.budget_s == 7 and lc.sources["planning.budget_s"] == str(old)


def test_calibrate_table_into_a_profile_twice_keeps_the_first(tmp_path, monkeypatch):
    monkeypatch.setenv("REMP_ROBOT_CELLS", str(tmp_path))
    points = [a for p in ("0.39,-0.24,0", "0.09,-0.24,0", "0.39,-0.54,0") for a in ("--point", p)]
    first = CliRunner().invoke(app, ["calibrate", "table", "--cell", "lab", *points, "--json"])
    assert first.exit_code == 0, first.stderr
    assert json.loads(first.stdout)["previous"] is None
    again = CliRunner().invoke(app, ["calibrate", "table", "--cell", "lab", *points])
    assert again.exit_code == 0, again.stderr
    kept = list((tmp_path / "lab" / "history").glob("table-*.yaml"))
    assert len(kept) == 1 and f"kept as {kept[0]}" in again.stdout and "three taught points" in again.stdout
    lc = compose([], cell="lab")
    assert lc.sources["cell.workspace_in_base"] == str(tmp_path / "lab" / "table.yaml")
    assert lc.calibrations()["table"]["kind"] == "table"
    both = CliRunner().invoke(app, ["calibrate", "table", "--cell", "lab", "--out", str(tmp_path / "t.yaml"),
                                    *points])
    assert both.exit_code == 2 and "give one" in both.stderr
