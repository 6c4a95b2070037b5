"""The feed, the live address and the arm's frames, without a run."""
from __future__ import annotations

import numpy as np
import pytest

from remp_robot.config import Config
from remp_robot.errors import InputError
from remp_robot.model.robot import UR5E
from remp_robot.session.arm import arm_links, cell_urdf
from remp_robot.session.feed import DEFAULT_LIVE, LiveAddress, SessionFeed, live_default, live_feed, parse_live
from tests.live.client import collect


@pytest.mark.parametrize("text, want", [
    ("", LiveAddress("127.0.0.1", 8765)), ("127.0.0.5:9000", LiveAddress("127.0.0.5", 9000)),
    (":9001", LiveAddress("127.0.0.1", 9001)), ("9002", LiveAddress("127.0.0.1", 9002)),
    ("0.0.0.0", LiveAddress("0.0.0.0", 8765)), ("[::1]:9003", LiveAddress("::1", 9003)),
])
def test_live_addresses(text, want):
    assert parse_live(text) == want
    assert parse_live(None) is None


def test_only_loopback_counts_as_loopback():
    assert LiveAddress("127.0.0.1", 1).loopback and LiveAddress("::1", 1).loopback
    assert not LiveAddress("0.0.0.0", 1).loopback and not LiveAddress("192.168.1.5", 1).loopback


@pytest.mark.parametrize("bad", ["host:port", "127.0.0.1:70000"])
def test_a_bad_live_address_is_bad_input(bad):
    with pytest.raises(InputError):
        parse_live(bad)


def test_live_alone_takes_the_default_address():
    assert live_default(["run", "--live"]) == ["run", f"--live={DEFAULT_LIVE}"]
    assert live_default(["run", "--live", "--json"]) == ["run", f"--live={DEFAULT_LIVE}", "--json"]
    assert live_default(["run", "--live", "127.0.0.2:1"]) == ["run", "--live", "127.0.0.2:1"]


def test_the_arm_frames_are_the_dh_model():
    cfg = Config()
    q = np.array([0.4, -1.3, 1.2, -0.6, 0.8, -0.3])
    T = {"base": np.eye(4)}
    for parent, child, M in arm_links(q, cfg):
        T[child] = T[parent] @ M
    np.testing.assert_allclose(T["flange"], UR5E.fk_flange(q), atol=1e-12)
    np.testing.assert_allclose(T["tcp"], UR5E.with_tool(cfg.cell.tcp_length_m).fk_tcp(q), atol=1e-12)
    urdf = cell_urdf(cfg)
    assert all(f'name="{c}"' in urdf for _, c, _ in arm_links(q, cfg) if c != "base_link") and "base_link" in urdf


def test_a_viewer_gets_what_the_feed_logs_and_the_server_stops_with_the_block():
    import threading

    from remp_robot.session.view3d import log_line

    with live_feed("127.0.0.1:0") as feed:
        url = feed.server.url
        stop = threading.Event()

        def talk():
            while not stop.wait(0.05):
                feed.log("/log", log_line("hello", 1_000_000_000), 1_000_000_000)
        t = threading.Thread(target=talk)
        t.start()
        try:
            got = collect(url, ["/log"], want=2, timeout_s=30)
        finally:
            stop.set()
            t.join(5)
    logs = got["messages"]["/log"]
    assert len(logs) >= 2 and logs[0][1].message == "hello" and logs[0][0] == 1_000_000_000
    assert got["server"]["capabilities"] == []  # nothing a viewer could publish or call
    with pytest.raises(AssertionError, match="no live view"):
        collect(url, ["/log"], want=1, timeout_s=1)


def test_the_tcp_length_is_the_configs():
    cfg = Config()
    (tcp,) = [M for p, c, M in arm_links(np.zeros(6), cfg) if c == "tcp"]
    assert tcp[2, 3] == cfg.cell.tcp_length_m
