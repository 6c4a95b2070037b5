"""Output files: atomic replacement and clear errors for unwritable targets."""
from __future__ import annotations

import pytest

from remp_robot.errors import InputError
from remp_robot.model.files import OutputError, atomic_path, atomic_write, ensure_dir, ensure_file_target


def test_atomic_write_replaces_whole_file_and_leaves_no_temp(tmp_path):
    target = tmp_path / "sub" / "doc.json"
    atomic_write(target, "first")
    atomic_write(target, b"second")
    assert target.read_bytes() == b"second"
    assert sorted(p.name for p in target.parent.iterdir()) == ["doc.json"]


def test_failed_writer_keeps_the_old_file_and_removes_the_temp(tmp_path):
    target = tmp_path / "doc.txt"
    target.write_text("old")
    with pytest.raises(ValueError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise ValueError("writer crashed")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["doc.txt"]


@pytest.mark.parametrize("bad", ["/proc/remp-x/out.json", "/proc/self/remp-out.json"])
def test_unwritable_targets_are_output_errors_naming_the_path(bad):
    with pytest.raises(OutputError) as err:
        atomic_write(bad, "x")
    assert isinstance(err.value, InputError)
    assert "/proc/" in str(err.value) and "\n" not in str(err.value)


def test_a_folder_is_not_a_file_target(tmp_path):
    with pytest.raises(OutputError, match="is a folder"):
        ensure_file_target(tmp_path)
    assert ensure_file_target(tmp_path / "new" / "plan.json").parent.is_dir()

