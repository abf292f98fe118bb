from __future__ import annotations

import asyncio
import subprocess
import sys

import cv2
import numpy as np
import pytest

from contracts import FrameRef, Pose, VlmScene
from services.scene.backends.pixels import PixelSceneInterpreter
from shared.geometry.camera import CameraModel
from shared.sim import FrameRenderer, World, load_scenario

from .groundtruth import iou, object_boxes, projected_box
from .scenes import clear_view, scene

interp = PixelSceneInterpreter()


def _frame(sc, t: float = 0.0, drive=(0.0, 0.0), index: int = 0):
    world = World(sc)
    for rid in world.robot_ids:
        world.set_command(rid, *drive)
    world.step_to(t)
    r = FrameRenderer(sc, "go2")
    return world, r, r.render_jpeg(world, frame_index=index)


def _inside(poly: list[tuple[float, float]], uv: tuple[float, float]) -> bool:
    return cv2.pointPolygonTest(np.array(poly, dtype=np.float32).reshape(-1, 1, 2), uv, False) > 0


def _assert_recovered(world: World, r: FrameRenderer, out: dict, names: list[str]) -> None:
    truth = object_boxes(world, CameraModel(r.calibration), world.true_pose("go2"))
    for name in names:
        label, box = truth[name]
        best = max((iou(tuple(o["box"]), box) for o in out["objects"] if o["label"] == label), default=0.0)
        assert best > 0.5, (name, label, box, out["objects"])


def test_recovers_person_chair_cabinet_door_and_floor_in_clear_view() -> None:
    world, r, jpeg = _frame(clear_view())
    out = interp.interpret_sync(jpeg)
    VlmScene.model_validate(out)
    _assert_recovered(world, r, out, ["p1", "chair_1", "cabinet_1"])
    assert all(o["confidence"] is not None and o["confidence"] > 0.5 for o in out["objects"])
    model = CameraModel(r.calibration)
    pose = world.true_pose("go2")
    door = projected_box(model, pose, np.array([[6, -0.5, 0], [6, 0.5, 0], [6, 0.5, 2.0], [6, -0.5, 2.0]]))
    assert door is not None
    assert out["goal"]["kind"] == "open_door" and iou(tuple(out["goal"]["box"]), door) > 0.5
    uv_floor, _ = model.world_to_pixels(np.array([[1.5, 0.0, 0.0], [2.0, 1.2, 0.0], [1.8, -1.0, 0.0]]), pose)
    uv_wall, _ = model.world_to_pixels(np.array([[5.94, 2.5, 1.2]]), pose)
    assert all(any(_inside(f["polygon"], tuple(p)) for f in out["floor"]) for p in uv_floor)
    assert not any(_inside(f["polygon"], tuple(uv_wall[0])) for f in out["floor"])


@pytest.mark.parametrize("t", [0.0, 4.0, 9.0])
def test_recovers_the_tracked_person_in_s4(t: float) -> None:
    world, r, jpeg = _frame(load_scenario("S4"), t, drive=(0.4, 0.0))
    out = interp.interpret_sync(jpeg)
    _assert_recovered(world, r, out, ["p1"])


def test_recovers_the_s3_pedestrian_once_in_the_corridor() -> None:
    world, r, jpeg = _frame(load_scenario("S3"), 9.0, drive=(0.4, 0.0))
    out = interp.interpret_sync(jpeg)
    _assert_recovered(world, r, out, ["p1", "cabinet_1"])


def test_s2_stairwell_is_a_hazard_not_floor() -> None:
    world, r, jpeg = _frame(load_scenario("S2"))
    out = interp.interpret_sync(jpeg)
    uv, _ = CameraModel(r.calibration).world_to_pixels(np.array([[4.8, 2.3, 0.0]]), world.true_pose("go2"))
    p = tuple(uv[0])
    assert [h["label"] for h in out["hazards"]] == ["stairwell"]
    assert _inside(out["hazards"][0]["polygon"], p)
    assert not any(_inside(f["polygon"], p) for f in out["floor"])
    assert len(out["floor"]) >= 2 and out["objects"] == []  # near and far landing, no obstacle


def test_detections_cut_by_two_image_borders_have_no_confidence() -> None:
    sc = scene(objects=[
        {"name": "near", "kind": "chair", "center": [0.85, 0.75], "size": [0.5, 0.5], "height": 0.9},
        {"name": "far", "kind": "cabinet", "center": [4.5, -1.0], "size": [0.8, 0.4], "height": 1.2},
    ])
    _, _, jpeg = _frame(sc)
    out = interp.interpret_sync(jpeg)
    VlmScene.model_validate(out)
    chair = next(o for o in out["objects"] if o["label"] == "chair")
    assert chair["box"][0] == 0.0 and chair["box"][1] == 0.0  # cut by the left and top borders
    assert chair["confidence"] is None
    cab = next(o for o in out["objects"] if o["label"] == "cabinet")
    assert cab["confidence"] is not None  # a clean detection in the same frame keeps one


def test_tiny_detections_have_no_confidence() -> None:
    sc = scene(objects=[{"name": "tiny", "kind": "box", "center": [5.5, 1.5], "size": [0.15, 0.15], "height": 0.2}])
    _, _, jpeg = _frame(sc)
    out = interp.interpret_sync(jpeg)
    (box,) = [o for o in out["objects"] if o["label"] == "box"]
    assert box["confidence"] is None


@pytest.mark.parametrize("name", ["S1", "S2", "S3", "S4"])
def test_output_always_validates_as_vlm_scene(name: str) -> None:
    sc = load_scenario(name)
    world = World(sc)
    r = FrameRenderer(sc, "go2")
    for rid in world.robot_ids:
        world.set_command(rid, 0.5, 0.15)
    for k in range(6):
        world.step_to(k * 1.5)
        VlmScene.model_validate(interp.interpret_sync(r.render_jpeg(world, frame_index=k)))


def test_undecodable_bytes_are_a_backend_failure_never_an_empty_scene() -> None:
    # An empty scene would read as "nothing here" (issue 9: 166 SAFE commands from garbage).
    from services.scene.backends.base import BackendError

    with pytest.raises(BackendError) as exc:
        interp.interpret_sync(b"not a jpeg")
    assert exc.value.reason == "undecodable_frame"


def test_async_interface_and_determinism() -> None:
    _, _, jpeg = _frame(clear_view())
    frame = FrameRef(robot_id="go2", camera_id="front", seq=0, stamp=0.0, width=640, height=480,
                     camera_pose=Pose(x=0.0, y=0.0, theta=0.0))
    a = asyncio.run(interp.interpret(jpeg, frame))
    assert a == interp.interpret_sync(jpeg)
    assert interp.name == "pixels"


def test_the_interpreter_does_not_import_the_simulator() -> None:
    code = "import sys, services.scene.backends.pixels; print(any(m.startswith('shared.sim') for m in sys.modules))"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "False"
