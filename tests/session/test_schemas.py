"""The remp.* message models are the schemas stored in a session and the check of what is written."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader

from remp_robot.session.schemas import MODELS, REMP, TOPICS, MessageSchemaError, schema_bytes, validate_message

SAMPLE = Path(__file__).resolve().parents[2] / "recordings" / "sample-4.1" / "session.mcap"


def test_every_message_of_the_sample_session_matches_its_schema():
    seen = set()
    with open(SAMPLE, "rb") as f:
        for schema, channel, msg in make_reader(f).iter_messages():
            validate_message(channel.topic, json.loads(msg.data))
            seen.add(schema.name)
    assert {"remp.Step", "remp.Plan", "remp.Command", "remp.Action", "remp.Perception"} <= seen


def test_the_stored_schema_is_the_models_json_schema():
    for name, model in MODELS.items():
        stored = json.loads(schema_bytes(name))
        assert stored["title"] == name
        assert set(stored["properties"]) == set(model.model_fields)
        assert stored["additionalProperties"] is False
    assert set(REMP) == {t for t in TOPICS.values() if t.startswith("remp.")}


@pytest.mark.parametrize("topic, payload, where", [
    ("/remp/step", {"step": 0, "state": [[0, 0, 0]], "errors": {}, "timings_s": {}, "surprise": 1}, "surprise"),
    ("/remp/step", {"step": 0, "state": [[0, 0]], "errors": {}, "timings_s": {}}, "state"),
    ("/remp/plan", {"step": 1}, "plan"),
    ("/remp/summary", {"outcome": "done", "steps": 2, "objects": {"a": {"position_m": 0.1}}}, "objects"),
])
def test_a_message_that_drifts_from_its_schema_is_refused(topic, payload, where):
    with pytest.raises(MessageSchemaError, match=where):
        validate_message(topic, payload)


def test_foxglove_messages_are_left_to_foxglove():
    validate_message("/camera/color", {"anything": True})
