"""A missing install extra is one line naming the `pip install` that adds it."""
from __future__ import annotations

import importlib.util
import tomllib
from pathlib import Path

from typer.testing import CliRunner

import remp_robot.cli.verbs  # noqa: F401  (registers every verb)
from remp_robot.cli.main import app

ROOT = Path(__file__).resolve().parents[2]


def test_the_lab_cell_without_ur_rtde_names_the_lab_extra(monkeypatch, tmp_path):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name.startswith("rtde_") else real(name, *a))
    res = CliRunner().invoke(app, ["cell", "check", "--backend", "ur", "--robot-ip", "127.0.0.9", "--no-board",
                                   "--out", str(tmp_path / "x.png")])
    assert res.exit_code == 2 and res.stdout == ""
    assert res.stderr.strip().splitlines() == [
        "remp-robot: error: the lab arm (--backend ur) needs ur-rtde, which is not installed: "
        "pip install 'remp-robot[lab]'"], res.stderr
    assert not (tmp_path / "x.png").exists()


def test_dev_holds_every_extra_the_tests_import():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = meta["optional-dependencies"]
    assert {"lab", "cluster", "sam", "dev"} <= set(extras)
    dev = " ".join(extras["dev"])
    assert "remp-robot[lab,cluster]" in dev and "pytest" in dev
    core = " ".join(meta["dependencies"])
    assert not any(p in core for p in ("ur-rtde", "pymodbus", "pyrealsense2", "ray"))
