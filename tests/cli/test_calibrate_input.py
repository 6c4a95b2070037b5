"""``calibrate``: options that cannot go together are refused before anything is made."""
from __future__ import annotations

import pytest
from typer.testing import CliRunner

import remp_robot.cli.calibrate_cmd  # noqa: F401  (registers `calibrate` on the app)
from remp_robot.cli.main import app


@pytest.mark.parametrize("verb", ["hand-eye", "table"])
def test_from_dir_with_save_dir_is_refused_and_creates_no_folder(verb, tmp_path):
    save, out = tmp_path / "save" / "data", tmp_path / "out" / "c.yaml"
    res = CliRunner().invoke(app, ["calibrate", verb, "--from-dir", str(tmp_path / "nodata"), "--save-dir", str(save),
                                   "--out", str(out)])
    assert res.exit_code == 2 and res.stdout == ""
    assert res.stderr.strip().splitlines() == ["remp-robot: error: --from-dir and --save-dir: the data are already saved"]
    assert not (tmp_path / "save").exists() and not (tmp_path / "out").exists()
