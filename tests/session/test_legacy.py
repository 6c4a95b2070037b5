"""A session from before foxglove-sdk (no chunks, every channel JSON, depth as a PNG, one
FrameTransform) reads as the new ones do."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from remp_robot.session.reader import list_sessions, read_session
from remp_robot.session.schemas import Action, Command, FrameInfo, Perception, SessionStart, Step, Summary

LEGACY = Path(__file__).resolve().parent / "data" / "legacy-4.1"
SAMPLE = Path(__file__).resolve().parents[2] / "recordings" / "sample-4.1"


def test_an_old_session_reads_like_a_new_one():
    old, new = read_session(LEGACY), read_session(SAMPLE)
    for s in (old, new):
        assert not s.truncated and s.outcome == "success" and s.note == ""
        assert s.scene is not None and s.scene.ids == ["o0", "o1", "o2", "o3"]
        st = s.steps[1]
        f = st.frame
        assert f.depth_raw.dtype == np.uint16 and f.depth_raw.shape == (480, 848) and f.color.shape == (480, 848, 3)
        assert st.labels is not None and st.ortho_color is not None and st.perceived_poses.shape[1] == 3
        assert s.actions > 0 and any(x.commands for x in s.steps)
        # every message as its schema model, the old ones too
        assert isinstance(s.start, SessionStart) and isinstance(s.summary, Summary)
        for x in s.steps:
            assert isinstance(x.step_msg, Step) and isinstance(x.frame_info, FrameInfo)
            assert isinstance(x.perception, Perception) and all(isinstance(c, Command) for c in x.commands)
        assert {type(x.action) for x in s.steps} <= {Action, type(None)}
    assert new.start.format == old.start.format


def test_sessions_lists_old_and_new(tmp_path):
    import shutil

    for name, src in (("old", LEGACY), ("new", SAMPLE)):
        shutil.copytree(src, tmp_path / name)
        (tmp_path / name / "session.json").unlink()  # listed from the MCAP file itself
    rows = {r.path.name: r for r in list_sessions(tmp_path)}
    assert rows["old"].outcome == rows["new"].outcome == "success"
    assert rows["old"].steps == 6 and rows["new"].steps == 7
