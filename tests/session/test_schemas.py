"""The session's channels: foxglove.* written by the SDK's classes, remp.* by pydantic models."""
from __future__ import annotations

import json
from pathlib import Path

import foxglove.messages
import pytest
from mcap.reader import make_reader

from remp_robot.session.reader import protobuf_class
from remp_robot.session.schemas import MODELS, REMP, TOPICS, MessageSchemaError, parse_message, schema_bytes, validate_message

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "recordings" / "sample-4.1" / "session.mcap"
LEGACY = Path(__file__).resolve().parent / "data" / "legacy-4.1" / "session.mcap"


def test_every_message_of_the_sample_session_decodes_with_its_declared_schema():
    seen = set()
    with open(SAMPLE, "rb") as f:
        for schema, channel, msg in make_reader(f).iter_messages():
            assert TOPICS[channel.topic] == schema.name
            if schema.name.startswith("foxglove."):
                sdk = getattr(foxglove.messages, schema.name.split(".", 1)[1]).get_schema()
                assert (schema.encoding, bytes(schema.data)) == (sdk.encoding, sdk.data)  # the SDK's schema
                decoded = protobuf_class(sdk.name, sdk.data).FromString(msg.data)
                assert decoded.ByteSize() == len(msg.data)  # every byte is a field of the schema
            else:
                assert schema.encoding == "jsonschema" and json.loads(schema.data) == REMP[schema.name]
                parse_message(channel.topic, json.loads(msg.data))
            seen.add(schema.name)
    assert {"remp.Step", "remp.Plan", "remp.Command", "remp.Action", "remp.Perception", "remp.Vacuum",
            "foxglove.SceneUpdate", "foxglove.FrameTransforms", "foxglove.RawImage", "foxglove.CompressedImage",
            "foxglove.CameraCalibration", "foxglove.ImageAnnotations"} <= seen


def test_no_foxglove_schema_is_written_by_hand():
    assert all(t.startswith("remp.") for t in REMP)
    import remp_robot.session.schemas as schemas

    assert "foxglove.CompressedImage" not in Path(schemas.__file__).read_text().split("TOPICS")[0]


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
    ("/remp/vacuum", {"step": 1, "on": True}, "status"),
])
def test_a_message_that_drifts_from_its_schema_is_refused(topic, payload, where):
    with pytest.raises(MessageSchemaError, match=where):
        validate_message(topic, payload)


def test_foxglove_messages_are_left_to_the_sdk():
    validate_message("/camera/color", {"anything": True})


def test_the_sample_has_the_arm_frames_between_the_looks_and_each_look_stamped_when_it_happened():
    from remp_robot.model.urdf import JOINT_NAMES

    arm, looks, stamps = 0, 0, set()
    with open(SAMPLE, "rb") as f:
        for schema, channel, msg in make_reader(f).iter_messages():
            stamps.add(msg.log_time)
            if channel.topic != "/tf":
                continue
            tfs = protobuf_class(schema.name, schema.data).FromString(msg.data).transforms
            children = {t.child_frame_id for t in tfs}
            if {f"{j}_link" for j in JOINT_NAMES} | {"flange", "tcp", "camera_optical"} <= children:
                arm += 1
            if "camera" in children:
                looks += 1
    assert looks >= 2 and arm > 10 * looks  # the arm's frames come many times a second, not once a step
    assert len(stamps) > 100
