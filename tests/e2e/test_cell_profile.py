"""The operator's first day on the emulated cell, from one cell profile: the emulator's
fragment and both calibrations composed into ``cells/emu/``; `config show`, `cell check`
and a whole `run` from the profile alone; a second `--config` keeps every key of the first."""
from __future__ import annotations

import json
import subprocess

import pytest
import yaml

pytest.importorskip("rtde_control")
pytest.importorskip("pyrealsense2")

from remp_robot.config import Config  # noqa: E402
from tests.conftest import FAST_MOTION  # noqa: E402
from tests.e2e.test_lab_path import goal_photo, lab_case  # noqa: E402
from tests.emulator.support import CLI, Emulator  # noqa: E402

pytestmark = pytest.mark.slow  # a whole run on the emulated cell: started first when run in parallel

# three taught TCP points that give the default table (the emulator's): origin, +x, y > 0
TABLE_POINTS = ["0.39,-0.24,0", "0.09,-0.24,0", "0.39,-0.54,0"]


def cli(*args: str, timeout_s: float = 300, cwd=None) -> subprocess.CompletedProcess:
    r = subprocess.run(CLI + list(args), capture_output=True, text=True, timeout=timeout_s, cwd=cwd)
    return r


@pytest.fixture
def emulator(tmp_path):
    started = []

    def start(scene, *args):
        e = Emulator(scene, tmp_path, args=("--rate", "125", *args))
        started.append(e)
        return e.start()

    yield start
    for e in started:
        e.stop()


def test_a_profile_composed_from_the_emulator_and_both_calibrations_runs_the_cell(emulator, tmp_path, monkeypatch):
    monkeypatch.setenv("REMP_ROBOT_CELLS", str(tmp_path / "cells"))
    profile = tmp_path / "cells" / "emu"
    scene = lab_case(tmp_path)
    emu = emulator(scene, "--cell-out", "emu")
    assert (profile / "cell.yaml").is_file()
    # the calibrations go into the profile; the second hand-eye keeps the first under history/
    for _ in range(2):
        r = cli("calibrate", "hand-eye", "--backend", "sim", "--cell", "emu", "--poses", "6", "--json")
        assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["previous"] and len(list((profile / "history").glob("hand_eye-*.yaml"))) == 1
    r = cli("calibrate", "table", "--cell", "emu", *(a for p in TABLE_POINTS for a in ("--point", p)), "--json")
    assert r.returncode == 0, r.stderr
    # the lab's own choices live in the profile too (planner settings of a loaded CI box)
    settings = yaml.safe_load((profile / "cell.yaml").read_text())
    assert settings["loop"]["push_rule"] == "none"       # the case pushes nothing
    settings["loop"]["planner"] = "hbfs"
    settings["planning"] = {"budget_s": 2, "workers": 1}
    settings["ur"]["watchdog_hz"] = 1
    for kv in FAST_MOTION:  # and the tests' arm speeds
        key, value = kv.split("=")
        section, name = key.split(".")
        settings.setdefault(section, {})[name] = float(value)
    (profile / "cell.yaml").write_text(yaml.safe_dump(settings))

    r = cli("config", "show", "--cell", "emu", "--json")
    assert r.returncode == 0, r.stderr
    shown = json.loads(r.stdout)
    src = shown["sources"]
    assert src["ur.host"] == str(profile / "cell.yaml") and shown["config"]["ur"]["host"] == emu.host
    assert src["cell.camera_in_flange"] == str(profile / "hand_eye.yaml")
    assert src["cell.workspace_in_base"] == str(profile / "table.yaml")
    assert set(shown["calibrations"]) == {"hand-eye", "table"}
    assert all(c["date"] and c["quality"] for c in shown["calibrations"].values())

    # a second --config never drops a key of the first
    second = tmp_path / "second.yaml"
    second.write_text("planning:\n  max_actions: 9\ngeometry:\n  margin_m: 0.003\n")
    r = cli("config", "show", "--config", str(emu.config), "--config", str(second), "--json")
    both = json.loads(r.stdout)
    first = yaml.safe_load(emu.config.read_text())
    for section, keys in first.items():
        for key, value in keys.items():
            assert both["config"][section][key] == value and both["sources"][f"{section}.{key}"] == str(emu.config)
    assert both["config"]["planning"]["max_actions"] == 9 and both["config"]["geometry"]["margin_m"] == 0.003
    assert Config.model_validate(both["config"]).ur.host == emu.host

    # the picture: nothing moves without --yes when there is no terminal
    r = cli("cell", "check", "--cell", "emu")
    assert r.returncode == 2 and "without confirmation" in r.stderr, r.stderr
    r = cli("cell", "check", "--cell", "emu", "--yes", "--json", timeout_s=180)
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(r.stdout)
    assert got["path"] == str(profile / "check.png") and (profile / "check.png").stat().st_size > 10_000
    assert "reprojection_px" in got

    # a whole run from the profile alone: no --config, --push-rule or planner options
    goal = goal_photo(scene, tmp_path)
    r = cli("run", "--backend", "ur", "--cell", "emu", "--goal", str(goal), "--yes", "--record",
            str(tmp_path / "s1"), "--json", timeout_s=400)
    assert r.returncode == 0, r.stdout[-1500:] + r.stderr[-3000:]  # stdout: the result, with why it stopped
    assert json.loads(r.stdout)["success"] and emu.state()["success"]
    assert f"cell profile emu ({profile}/)" in r.stderr
    assert "hand-eye calibration 20" in r.stderr and "table calibration 20" in r.stderr
