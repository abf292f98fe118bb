"""Gate 2 refuses what a misbehaving model returns: each reason, and what still passes."""

from __future__ import annotations

import json

import pytest

from contracts import FrameRef, ObjectLabel, Pose, VlmScene
from services.scene.decide import Refusal, validate_scene

FRAME = FrameRef(robot_id="go2", camera_id="front", seq=1, stamp=1.0, width=640, height=480,
                 camera_pose=Pose(x=0.0, y=0.0, theta=0.0))
EMPTY = {"floor": [], "hazards": [], "goal": None}


def _reason(raw) -> str:
    out = validate_scene(raw, FRAME)
    assert isinstance(out, Refusal), out
    return out.reason


def test_boxes_in_zero_to_one_are_refused_as_normalised_coordinates():
    raw = {**EMPTY, "objects": [{"label": "person", "box": [0.42, 0.30, 0.55, 0.95], "confidence": 0.9}],
           "floor": [{"label": "floor", "polygon": [[0, 1], [1, 1], [1, 0.6], [0, 0.6]]}]}
    assert _reason(raw) == "normalised_coordinates"
    # The same scene in pixels passes.
    px = {**raw, "objects": [{"label": "person", "box": [269, 144, 352, 456], "confidence": 0.9}],
          "floor": [{"label": "floor", "polygon": [[0, 479], [639, 479], [639, 290], [0, 290]]}]}
    assert isinstance(validate_scene(px, FRAME), VlmScene)


def test_a_sub_pixel_box_is_refused_as_normalised_coordinates():
    raw = {**EMPTY, "objects": [{"label": "chair", "box": [300, 300, 300.4, 380]},
                                {"label": "box", "box": [10, 400, 90, 470]}]}
    assert _reason(raw) == "normalised_coordinates"


def test_a_normalised_goal_alone_is_refused():
    raw = {**EMPTY, "objects": [], "goal": {"kind": "open_door", "box": [0.4, 0.2, 0.6, 0.9]}}
    assert _reason(raw) == "normalised_coordinates"


def test_small_frames_are_not_mistaken_for_normalised():
    tiny = FRAME.model_copy(update={"width": 2, "height": 2})
    raw = {**EMPTY, "objects": [{"label": "box", "box": [0.0, 0.0, 1.5, 1.5]}]}
    assert isinstance(validate_scene(raw, tiny), VlmScene)


@pytest.mark.parametrize("raw,reason", [
    ("{}", "schema_invalid"),                                    # an empty object
    (json.dumps({"floor": [], "hazards": []}), "schema_invalid"),  # no `objects`
    (json.dumps({**EMPTY, "objects": [{"label": "person", "box": ["10", "20", "110", "400"]}]}), "schema_invalid"),
    (json.dumps({**EMPTY, "objects": [{"label": "person", "box": [10, 20, 110, 400], "confidence": "0.9"}]}),
     "schema_invalid"),
    ('{"objects": [{"label": "person", "box": [10, 20, NaN, 400]}], "floor": [], "hazards": []}', "malformed_json"),
    ("[]", "schema_invalid"),
    ("{not json", "malformed_json"),
])
def test_partial_coerced_or_non_finite_replies_are_refused(raw, reason):
    assert _reason(raw) == reason


def test_a_nan_coordinate_from_a_python_backend_is_refused():
    raw = {**EMPTY, "objects": [{"label": "person", "box": [10.0, 20.0, float("nan"), 400.0]}]}
    assert _reason(raw) == "schema_invalid"


def test_unknown_labels_pass_as_unknown_with_and_without_a_goal():
    obj = {"label": "cyclist", "box": [100, 200, 180, 420], "confidence": 0.8}
    for goal in (None, {"kind": "open_door", "box": [400, 150, 470, 330]}):
        out = validate_scene({**EMPTY, "objects": [obj], "goal": goal}, FRAME)
        assert isinstance(out, VlmScene)
        assert out.objects[0].label is ObjectLabel.UNKNOWN
