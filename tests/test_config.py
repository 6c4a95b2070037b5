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
