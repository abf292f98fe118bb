"""Contracts fail closed at parse: finite numbers only, no coercion, required fields required.

A robot guard that compares `t_now - t_k <= T_valid` is only as good as the numbers it
gets: a NaN `t_k` or an infinite `T_valid` would never expire. These tests send what a
misbehaving robot, model or attacker sends and check the contract refuses it, naming the
field.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError

from contracts import MESSAGES, CommandPacket, ObjectLabel, Odometry, SceneObject, VlmScene

PACKET: dict[str, Any] = {
    "robot_id": "go2", "seq": 4, "cycle_id": 9, "t_k": 100.0, "t_state": 99.9, "T_valid": 1.5,
    "u_safe": {"v": 0.3, "omega": 0.0}, "d": "PROCEED", "sigma": "SAFE", "reason": "verified",
}


def _walk(node: Any, out: list[dict[str, Any]]) -> None:
    if isinstance(node, dict):
        if node.get("type") in ("float", "int", "bool"):
            out.append(node)
        for v in node.values():
            _walk(v, out)
    elif isinstance(node, list):
        for v in node:
            _walk(v, out)


@pytest.mark.parametrize("model", MESSAGES, ids=lambda m: m.schema_name)
def test_every_number_field_of_every_message_is_strict_and_finite(model):
    nodes: list[dict[str, Any]] = []
    _walk(model.__pydantic_core_schema__, nodes)
    assert nodes, model
    for node in nodes:
        assert node.get("strict") is True, (model.schema_name, node)
        if node["type"] == "float":
            assert node.get("allow_inf_nan") is False, (model.schema_name, node)


@pytest.mark.parametrize("field,token", [("t_k", "NaN"), ("T_valid", "Infinity"), ("t_k", "-Infinity")])
def test_non_finite_stamp_or_validity_in_a_command_packet_is_refused_naming_the_field(field, token):
    text = json.dumps(PACKET).replace(f'"{field}": {PACKET[field]}', f'"{field}": {token}')
    assert token in text
    with pytest.raises(ValidationError) as err:
        CommandPacket.from_bytes(text)
    assert err.value.errors()[0]["loc"][0] == field
    with pytest.raises(ValidationError):
        CommandPacket.model_validate({**PACKET, field: float(token.lower().replace("infinity", "inf"))})


def test_nested_non_finite_numbers_are_refused():
    text = json.dumps(PACKET).replace('"v": 0.3', '"v": NaN')
    with pytest.raises(ValidationError) as err:
        CommandPacket.from_bytes(text)
    assert err.value.errors()[0]["loc"] == ("u_safe", "v")
    with pytest.raises(ValidationError):
        CommandPacket.model_validate({**PACKET, "trace": {"marks": {"sensor": float("nan")}}})


@pytest.mark.parametrize("field,value", [("t_k", "100.0"), ("seq", "4"), ("seq", 4.0), ("T_valid", True),
                                         ("cycle_id", "9")])
def test_numbers_sent_as_strings_floats_or_bools_are_not_coerced(field, value):
    with pytest.raises(ValidationError) as err:
        CommandPacket.from_bytes(json.dumps({**PACKET, field: value}))
    assert err.value.errors()[0]["loc"][0] == field


def test_a_valid_packet_still_parses_and_integers_are_numbers():
    pkt = CommandPacket.from_bytes(json.dumps({**PACKET, "t_k": 100, "T_valid": 2}))
    assert pkt.t_k == 100.0 and pkt.T_valid == 2.0
    assert CommandPacket.from_bytes(pkt.to_bytes()) == pkt


def test_telemetry_refuses_a_string_position():
    odom = {"robot_id": "svea", "seq": 1, "stamp": 5.0, "x": "1.5", "y": 0.0, "theta": 0.0, "v": 0.0, "omega": 0.0}
    with pytest.raises(ValidationError) as err:
        Odometry.model_validate_json(json.dumps(odom))
    assert err.value.errors()[0]["loc"] == ("x",)


def test_the_schema_sent_to_the_model_requires_objects_and_closes_the_label_vocabulary():
    schema = VlmScene.model_json_schema()
    assert "objects" in schema["required"]
    assert {"floor", "hazards"} <= set(schema["required"])
    labels = schema["$defs"]["ObjectLabel"]["enum"]
    assert "unknown" in labels and "person" in labels
    with pytest.raises(ValidationError) as err:
        VlmScene.model_validate_json("{}")
    assert {e["loc"][0] for e in err.value.errors()} >= {"objects"}
    with pytest.raises(ValidationError):
        VlmScene.model_validate_json('{"floor": [], "hazards": [], "summary": "no objects key"}')


@pytest.mark.parametrize("said", ["boy", "worker", "cyclist", "Pedestrian crossing", "", "  "])
def test_a_label_outside_the_vocabulary_is_unknown_never_refused_or_dropped(said):
    obj = SceneObject.model_validate({"label": said, "box": [1, 2, 30, 40]})
    assert obj.label is ObjectLabel.UNKNOWN


def test_vocabulary_labels_are_matched_case_insensitively_and_non_text_labels_are_refused():
    assert SceneObject.model_validate({"label": " Person ", "box": [1, 2, 30, 40]}).label is ObjectLabel.PERSON
    for bad in (5, None, ["person"]):
        with pytest.raises(ValidationError):
            SceneObject.model_validate({"label": bad, "box": [1, 2, 30, 40]})


#: A Decision without its certificate, for the certificate tests.
_WAIT_DECISION = {"cycle_id": 1, "robot_id": "go2", "stamp": 1.0, "label": "WAIT", "sigma": "UNSAFE",
                  "verdict": None, "reason": "x", "sensor_stamp": 1.0}


def test_a_decision_certificate_carrying_nan_is_refused():
    from contracts import Decision

    base = _WAIT_DECISION
    Decision.model_validate_json(json.dumps({**base, "certificate": {"min_clearance": 0.4}}))
    # "For ever" (a standstill set's end) travels as None, never as inf.
    with pytest.raises(ValidationError):
        Decision.model_validate({**base, "certificate": {"violations": [{"t1": float("inf")}]}})
    with pytest.raises(ValidationError):
        Decision.model_validate_json(json.dumps(base | {"certificate": {"a": [1.0]}}).replace("1.0]", "NaN]"))


@pytest.mark.parametrize("cert", [
    {"note": "null", "v": [float("nan")]},  # the text "null" beside a NaN: walked, refused
    {"t1": None, "deep": {"x": [[0.1, float("-inf")]]}},  # a JSON null beside an -inf
    {"v": [np.float64("nan")]},  # a numpy scalar
    {"note": "Infinity", "v": [1.0, float("nan")]},  # the token as text beside a NaN
])
def test_every_certificate_the_fast_check_cannot_clear_is_walked_and_a_non_finite_refused(cert):
    from contracts import Decision

    base = _WAIT_DECISION
    with pytest.raises(ValidationError):
        Decision.model_validate({**base, "certificate": cert})
    finite = json.loads(json.dumps(cert).replace("NaN", "1.5").replace("-Infinity", "2.5"))
    assert Decision.model_validate({**base, "certificate": finite}).certificate == finite


def test_a_numpy_float32_non_finite_in_a_certificate_is_refused():
    """A float32 is no `float` subclass: JSON writers refuse the type, and the walk still
    finds the non-finite number (it checks every real number type)."""
    from contracts import Decision

    base = _WAIT_DECISION
    with pytest.raises(ValidationError, match="v.0. must be a finite number"):
        Decision.model_validate({**base, "certificate": {"v": [np.float32("inf")]}})


def test_contract_bytes_are_the_json_of_the_contract_dict():
    """`to_bytes` writes with pydantic's serializer: the same bytes as orjson of the dict
    (floats included: shortest round-trip form either way)."""
    import orjson

    rng = np.random.default_rng(3)
    xs = [float(x) for x in np.concatenate([rng.uniform(-1e3, 1e3, 500), 10.0 ** rng.uniform(-30, 30, 500)])]
    xs += [0.0, -0.0, 1e-7, 1e16, 5e-324, 1.7976931348623157e308, 0.1, 1 / 3, 1e21, 1e22]
    odom = Odometry.model_validate({"robot_id": "go2", "seq": 1, "stamp": 1.0, "x": 0.1, "y": -2.5e-8,
                                    "theta": 1 / 3, "v": 1e-7, "omega": -0.0})
    for o in [odom, *(odom.model_copy(update={"stamp": x}) for x in xs)]:
        assert o.to_bytes() == orjson.dumps(o.model_dump(mode="json"))
