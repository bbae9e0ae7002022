"""The telemetry schemas: every stage message of the pipeline valid JSON and valid against its
topic's schema."""

from __future__ import annotations

import json

import jsonschema

from tests.conftest import REPLAY_DIR, make_pipeline
from vehicle_stack.can.codec import Codec
from vehicle_stack.config import Config
from vehicle_stack.io.logs import read_log
from vehicle_stack.planning.reference import References
from vehicle_stack.telemetry.schemas import SCHEMAS, TOPICS, key_expr, to_payload

DESIGN_TOPICS = {
    "measurement/wheel_speed",
    "measurement/imu",
    "estimate",
    "reference",
    "command",
    "health",
}


def test_every_stage_message_matches_its_schema(codec: Codec, paper_references: References) -> None:
    """60 s of the bundled paper-sim drive through the pipeline: every published message
    is valid JSON (no NaN) and valid against its topic's schema."""
    for schema in SCHEMAS.values():
        jsonschema.Draft202012Validator.check_schema(schema)
    got: list[tuple[str, object]] = []
    pipeline = make_pipeline(Config(), codec, paper_references)
    pipeline.publish = lambda topic, msg: got.append((topic, msg))
    for frame in read_log(REPLAY_DIR / "paper-sim.log"):
        pipeline.process(frame)
        if pipeline.clock > 60.0:
            break
    topics = {t for t, _ in got}
    assert DESIGN_TOPICS <= topics <= set(TOPICS)
    validators = {t: jsonschema.Draft202012Validator(s) for t, s in SCHEMAS.items()}
    for topic, msg in got:
        payload = to_payload(msg)
        text = json.dumps(payload, allow_nan=False)
        validators[topic].validate(json.loads(text))
        assert payload["t_ns"] == round(payload["t"] * 1e9)
    est = next(to_payload(m) for t, m in got if t == "estimate")
    assert est["mode"] == "MAP_ODOMETRY" and est["sigma_s_m"] is not None
    cmd = next(to_payload(m) for t, m in got if t == "command")
    assert cmd["force_max_n"] == 3000.0 and cmd["solver_status"]
    assert key_expr("sim", "command") == "vehicle/sim/command"
