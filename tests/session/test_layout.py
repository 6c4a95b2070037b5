"""The shipped Foxglove layout parses, is the one the code builds, and names only topics a
recorded session has (with messages on them)."""
from __future__ import annotations

import json
from pathlib import Path

from mcap.reader import make_reader

from remp_robot.session.layout import LAYOUT_PATH, layout_json, layout_topics

SAMPLE = Path(__file__).resolve().parents[2] / "recordings" / "sample-4.1" / "session.mcap"


def _panels(node):
    if node.get("type") == "panel":
        yield node
    for item in node.get("items", []):
        yield from _panels(item["content"])


def test_the_shipped_layout_is_current_and_has_the_panels_a_lab_needs():
    text = LAYOUT_PATH.read_text(encoding="utf-8")
    assert text == layout_json(), "rewrite it: python -m remp_robot.session.layout"
    doc = json.loads(text)
    kinds = sorted(p["panelType"] for p in _panels(doc["content"]))
    assert kinds == ["Image", "Image", "Log", "Plot", "ThreeDee"]
    (three_d,) = [p for p in _panels(doc["content"]) if p["panelType"] == "ThreeDee"]
    urdf = three_d["config"]["layers"]["arm"]
    assert (urdf["layerId"], urdf["sourceType"], urdf["topic"]) == ("foxglove.Urdf", "topic", "/robot_description")


def test_every_topic_of_the_layout_has_messages_in_a_recorded_session():
    with open(SAMPLE, "rb") as f:
        summary = make_reader(f).get_summary()
    counts = summary.statistics.channel_message_counts
    with_messages = {ch.topic for cid, ch in summary.channels.items() if counts.get(cid, 0) > 0}
    wanted = layout_topics(json.loads(LAYOUT_PATH.read_text(encoding="utf-8")))
    assert {"/scene", "/camera/color", "/perception/annotations", "/log", "/remp/vacuum",
            "/robot_description"} <= wanted
    assert wanted <= with_messages, wanted - with_messages
