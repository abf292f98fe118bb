"""Qwen2.5-VL geometry: the model answers on its own 28-px grid; ranges must not suffer.

The fake Ollama server answers the way Qwen2.5-VL does: in the pixels of the image its
processor resized the frame to (640×480 → 644×476, 1280×720 → 1288×728, the sizes
Ollama's qwen25vl produces). The backend must map those answers back to frame pixels.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from contracts import FrameRef, Pose, VlmScene
from services.geometry.decide import model_grid_conversion
from services.scene.backends.ollama import OllamaSceneBackend, to_frame_pixels
from services.scene.decide import Refusal, validate_scene
from services.settings import Settings
from shared.geometry.camera import CameraCalibration, CameraModel, load_calibration
from shared.geometry.reprojection import ReprojectionSettings, reprojection_error_m
from shared.model_grid import model_pixel_scale, smart_resize
from tests.fakes.ollama_server import FakeOllama, reply

#: What Ollama's Qwen2.5-VL processor makes of these frames (issue 13, measured there).
MODEL_SIZE = {(640, 480): (644, 476), (1280, 720): (1288, 728)}
GO2 = "config/cameras/go2_front.yaml"


def _lab_camera() -> CameraCalibration:
    """The simulated lab's Go2 camera (640×480, f = 380 px): the one issue 13 measured on."""
    from shared.sim.scenario import load_scenario

    return next(r for r in load_scenario("S1").robots if r.camera).camera_calibration


def _jpeg(width: int, height: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", np.full((height, width, 3), 120, np.uint8))
    assert ok
    return buf.tobytes()


def _frame(cal: CameraCalibration) -> FrameRef:
    return FrameRef(robot_id="go2", camera_id=cal.camera_id, seq=1, stamp=10.0, width=cal.width,
                    height=cal.height, camera_pose=Pose(x=0.0, y=0.0, theta=0.0))


def _floor_pixel(model: CameraModel, range_m: float) -> tuple[float, float]:
    uv, depth = model.body_to_pixels(np.array([[range_m, 0.0, 0.0]]))
    assert depth[0] > 0
    return float(uv[0, 0]), float(uv[0, 1])


def _range_of(model: CameraModel, u: float, v: float) -> float:
    pts, ok = model.pixels_to_floor_body(np.array([[u, v]]))
    assert ok[0]
    return float(pts[0, 0])


def test_smart_resize_gives_the_sizes_qwen_keeps() -> None:
    for (w, h), expected in MODEL_SIZE.items():
        assert smart_resize(w, h) == expected
    w, h = smart_resize(1920, 1080)  # over 28·28·1280 pixels: shrunk, aspect kept
    assert w % 28 == 0 and h % 28 == 0 and w * h <= 28 * 28 * 1280
    assert abs(w / h - 1920 / 1080) < 0.05
    w, h = smart_resize(40, 30)  # under 56·56: grown
    assert w % 28 == 0 and h % 28 == 0 and w * h >= 56 * 56
    assert model_pixel_scale(1920, 1080) > 1.4  # one model pixel is ~1.5 frame pixels


@pytest.mark.parametrize("calibration", ["lab", "go2"])
async def test_ranges_from_a_model_answering_in_resized_pixels_stay_in_budget(calibration: str) -> None:
    cal = _lab_camera() if calibration == "lab" else load_calibration(GO2)
    model = CameraModel(cal)
    mw, mh = MODEL_SIZE[(cal.width, cal.height)]
    sx, sy = mw / cal.width, mh / cal.height
    ranges = (3.0, 5.0, 7.0)
    boxes = []
    for d in ranges:
        u, v = _floor_pixel(model, d)
        boxes.append([u - 20.0, v - 60.0, u + 20.0, v])
    answer = json.dumps({"objects": [{"label": "box", "box": [b[0] * sx, b[1] * sy, b[2] * sx, b[3] * sy],
                                      "confidence": 0.9} for b in boxes], "floor": [], "hazards": [],
                         "summary": "three boxes"})
    with FakeOllama() as server:
        server.script(reply(answer))
        backend = OllamaSceneBackend(server.url)
        try:
            out = await backend.interpret(_jpeg(cal.width, cal.height), _frame(cal))
        finally:
            await backend.aclose()
    scene = validate_scene(out.text, _frame(cal))
    assert isinstance(scene, VlmScene)
    # Systematic error must not eat the jitter allowance: each range is within the
    # half-pixel quantisation bound alone, and so within the full budget.
    quantisation_only = ReprojectionSettings(box_jitter_px=0.0)
    budget_settings = model_grid_conversion(Settings(scene={"backend": "ollama"},
                                                     geometry={"camera": cal})).projection.reprojection
    for d, obj, b in zip(ranges, scene.objects, boxes, strict=True):
        u = (obj.box[0] + obj.box[2]) / 2.0
        v = obj.box[3]
        err = abs(_range_of(model, u, v) - _range_of(model, (b[0] + b[2]) / 2.0, b[3]))
        tight = float(reprojection_error_m(model, np.array([[u, v]]), quantisation_only)[0])
        budget = float(reprojection_error_m(model, np.array([[u, v]]), budget_settings)[0])
        assert err <= tight < budget, (d, err, tight)

        # The old behaviour (answer taken as frame pixels) reads the range too far by
        # more than the quantisation bound: this is what the mapping fixes.
        raw_v = b[3] * sy
        raw_err = abs(_range_of(model, ((b[0] + b[2]) / 2.0) * sx, raw_v) - d)
        assert raw_err > tight, (d, raw_err, tight)
        if calibration == "lab":  # the numbers: 0.12, 0.34, 0.67 m too far
            assert raw_err == pytest.approx({3.0: 0.12, 5.0: 0.337, 7.0: 0.673}[d], abs=0.005)


def test_a_box_on_the_bottom_edge_of_the_go2_frame_is_kept_once_mapped_back() -> None:
    cal = load_calibration(GO2)
    frame = _frame(cal)
    # Qwen2.5-VL reports the bottom edge of its 1288x728 image.
    answer = json.dumps({"objects": [{"label": "box", "box": [600, 500, 700, 728], "confidence": 0.8}],
                         "floor": [], "hazards": [], "summary": "a box at the bottom edge"})
    assert isinstance(validate_scene(answer, frame), Refusal)  # as frame pixels: 8 px outside
    mapped = to_frame_pixels(answer, 1280 / 1288, 720 / 728)
    scene = validate_scene(mapped, frame)
    assert isinstance(scene, VlmScene)
    assert scene.objects[0].box[3] == pytest.approx(720.0)


def test_mapping_back_leaves_what_is_not_a_coordinate_for_the_gate() -> None:
    weird = json.dumps({"objects": [{"label": "box", "box": [1, 2, "x", 4]}], "floor": "none", "summary": 3})
    assert json.loads(to_frame_pixels(weird, 2.0, 2.0)) == json.loads(weird)
    assert to_frame_pixels("not json", 2.0, 2.0) == "not json"


def test_reprojection_budget_grows_when_the_model_grid_is_coarser() -> None:
    wide = CameraCalibration(width=1920, height=1080, fx=1300.0, fy=1300.0, cx=960.0, cy=540.0)
    base = Settings(geometry={"camera": wide}).geometry.conversion.projection.reprojection
    scaled = model_grid_conversion(Settings(scene={"backend": "ollama"}, geometry={"camera": wide}))
    rep = scaled.projection.reprojection
    scale = model_pixel_scale(1920, 1080)
    assert rep.delta_px == pytest.approx(base.delta_px * scale)
    # A pixels backend reads frame pixels: no change.
    assert model_grid_conversion(Settings(geometry={"camera": wide})).projection.reprojection == base
