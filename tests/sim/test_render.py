from __future__ import annotations

import cv2
import numpy as np
import pytest

from services.scene.backends.pixels import CLASS_TABLE
from shared.geometry.camera import CameraModel
from shared.sim import FrameRenderer, World, load_scenario
from shared.sim.render import PALETTE

from .groundtruth import iou, object_boxes
from .scenes import scene


def _class_mask(img: np.ndarray, cls: str) -> np.ndarray:
    h, s, _ = PALETTE[cls]
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV).astype(int)
    return (np.abs(hsv[..., 0] - h) <= 3) & (np.abs(hsv[..., 1] - s) <= 12) & (hsv[..., 2] > 40)


def _bbox(mask: np.ndarray) -> tuple[float, float, float, float]:
    ys, xs = np.nonzero(mask)
    return (float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1))


def test_a_box_appears_where_its_corners_project() -> None:
    sc = scene(objects=[{"name": "c", "kind": "cabinet", "center": [3.0, 0.6], "size": [0.6, 0.4], "height": 1.2, "yaw": 0.4}])
    world = World(sc)
    r = FrameRenderer(sc, "go2")
    img = r.render(world, clean=True)
    pose = world.true_pose("go2")
    truth = object_boxes(world, CameraModel(r.calibration), pose)["c"][1]
    got = _bbox(_class_mask(img, "cabinet"))
    assert iou(got, truth) > 0.9
    assert max(abs(a - b) for a, b in zip(got, truth, strict=True)) <= 2.0


def test_depth_test_hides_a_person_behind_a_wall_and_shows_one_in_front() -> None:
    walls = [{"segment": [[0.5, 1.0], [6.0, 1.0]]}]
    front = scene(walls=walls, doors=[], pedestrians=[{"name": "p", "waypoints": [[4.0, 0.3]], "speed": 0.0}])
    behind = scene(walls=walls, doors=[], pedestrians=[{"name": "p", "waypoints": [[4.0, 2.0]], "speed": 0.0}])
    for sc, visible in ((front, True), (behind, False)):
        img = FrameRenderer(sc, "go2").render(World(sc), clean=True)
        assert bool(_class_mask(img, "person").sum() > 500) is visible


def test_walls_reaching_behind_the_camera_are_clipped_at_the_near_plane() -> None:
    sc = scene(walls=[{"segment": [[-2.0, -0.6], [5.0, -0.6]]}], doors=[])
    img = FrameRenderer(sc, "go2").render(World(sc), clean=True)
    wall = _class_mask(img, "wall") | (cv2.cvtColor(img, cv2.COLOR_BGR2HSV)[..., 1] < 30) & (img[..., 0] > 180)
    assert wall[240, 639]  # the wall runs past the camera on the right
    assert not wall[300:, :300].any()  # and nothing of it wraps round to the left
    assert _class_mask(img, "floor")[470, 100]  # floor under the camera's view is drawn


def test_stairwell_is_drawn_dark_and_striped() -> None:
    sc = load_scenario("S2")
    world = World(sc)
    r = FrameRenderer(sc, "go2")
    img = r.render(world, clean=True)
    model = CameraModel(r.calibration)
    uv, _ = model.world_to_pixels(np.array([[4.8, 2.3, 0.0]]), world.true_pose("go2"))
    u, v = (int(x) for x in uv[0])
    patch = cv2.cvtColor(img[v - 6:v + 6, u - 20:u + 20], cv2.COLOR_BGR2HSV)[..., 2]
    assert patch.max() <= PALETTE["hazard"][2] + 1 and patch.min() <= PALETTE["hazard_edge"][2] + 1


def test_frames_are_deterministic_per_frame_index() -> None:
    sc = load_scenario("S3")
    world = World(sc)
    r = FrameRenderer(sc, "go2")
    a = r.render_jpeg(world, frame_index=4)
    assert a == r.render_jpeg(world, frame_index=4)
    assert a != r.render_jpeg(world, frame_index=5)


@pytest.mark.parametrize("cls", sorted(PALETTE))
def test_palette_colours_fall_in_exactly_their_interpreter_class(cls: str) -> None:
    h, s, v = PALETTE[cls]
    expected = {"hazard_edge": "hazard"}.get(cls, cls)
    for shade in (0.7, 0.85, 1.0):
        vv = round(v * shade)
        hits = {name for name, cc in CLASS_TABLE.items()
                if cc.h[0] <= h <= cc.h[1] and cc.s[0] <= s <= cc.s[1] and cc.v[0] <= vv <= cc.v[1]}
        want = {expected} if expected in CLASS_TABLE else set()
        if cls in ("floor", "hazard", "hazard_edge") and shade < 1.0:
            continue  # floor-level classes are never shaded
        assert hits == want, (cls, shade, hits)
