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


def test_the_frames_sent_compose_to_the_dh_model():
    """What goes on /tf (quaternion and translation per frame, converted in one batch) puts
    the tool where the DH model does."""
    import foxglove.messages

    from remp_robot.model.transform import quat_xyzw_to_matrix
    from remp_robot.session.reader import protobuf_class
    from remp_robot.session.view3d import cell_transforms

    cfg = Config()
    q = np.array([0.4, -1.3, 1.2, -0.6, 0.8, -0.3])
    schema = foxglove.messages.FrameTransforms.get_schema()
    sent = protobuf_class(schema.name, schema.data).FromString(
        cell_transforms(cfg.cell.workspace_in_base, None, 7, links=arm_links(q, cfg)).encode())
    T = {"base": np.eye(4)}
    for tf in sent.transforms:
        r, t = tf.rotation, tf.translation
        M = np.eye(4)
        M[:3, :3] = quat_xyzw_to_matrix([r.x, r.y, r.z, r.w])
        M[:3, 3] = [t.x, t.y, t.z]
        if tf.parent_frame_id in T:
            T[tf.child_frame_id] = T[tf.parent_frame_id] @ M
        assert tf.timestamp.nanos == 7
    np.testing.assert_allclose(T["tcp"], UR5E.with_tool(cfg.cell.tcp_length_m).fk_tcp(q), atol=1e-9)


class _Arm:
    """A robot whose joints move while ``moving`` is set."""

    def __init__(self):
        import threading

        self.q, self.moving, self.lock = np.zeros(6), threading.Event(), threading.Lock()

    def state(self):
        from types import SimpleNamespace

        with self.lock:
            if self.moving.is_set():
                self.q = self.q + 0.001
            return SimpleNamespace(q=self.q.copy())


class _Feed:
    def __init__(self):
        self.sent = []

    def log(self, topic, msg, t_ns):
        self.sent.append((topic, t_ns))


def test_the_arm_frames_flow_while_it_moves_and_rest_while_it_stands():
    import time

    from remp_robot.session.arm import RATE_HZ, STILL_REFRESH_S, ArmSampler

    arm, feed = _Arm(), _Feed()
    with ArmSampler(feed, arm, Config()):
        arm.moving.set()
        time.sleep(1.0)
        arm.moving.clear()
        moving = len(feed.sent)
        time.sleep(2.5)
    still = len(feed.sent) - moving
    assert moving >= RATE_HZ / 3  # a loaded machine stretches the period; it still streams
    assert 1 <= still <= 2.5 / STILL_REFRESH_S + 2  # standing still: about once a second, not 25 times
    assert all(topic == "/tf" for topic, _ in feed.sent)
