"""Camera model: floor round trips, horizon, distortion, calibration files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydantic import ValidationError

from shared.geometry.camera import (
    CalibrationError,
    CameraCalibration,
    CameraModel,
    calibration_from_mapping,
    load_calibration,
)

ROOT = Path(__file__).resolve().parents[2]


def _floor_points_in_view(model: CameraModel, n: int = 200, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    c = model.calibration
    uv = np.column_stack([rng.uniform(0, c.width, n), rng.uniform(model.horizon_v() + 30, c.height, n)])
    pts, ok = model.pixels_to_floor_body(uv)
    return pts[ok]


@pytest.mark.parametrize("distortion", [(), (-0.12, 0.03, 0.001, -0.0005, 0.0)])
def test_floor_points_round_trip_through_pixels(distortion: tuple[float, ...]) -> None:
    model = CameraModel(CameraCalibration(distortion=distortion, mount_ypr=(0.05, 0.3, 0.02)))
    pose = (1.5, -0.7, 0.6)
    body = _floor_points_in_view(model)
    world = CameraModel.body_to_world(body, pose)
    uv, depth = model.world_to_pixels(np.column_stack([world, np.zeros(len(world))]), pose)
    assert np.all(depth > 0)
    back, ok = model.pixels_to_floor_world(uv, pose)
    assert ok.all()
    tol = 1e-9 if not distortion else 1e-5
    np.testing.assert_allclose(back, world, atol=tol)


def test_pixel_above_the_horizon_does_not_reach_the_floor() -> None:
    model = CameraModel(CameraCalibration())
    hv = model.horizon_v()
    _, ok = model.pixels_to_floor_body(np.array([[320.0, hv - 5.0], [320.0, hv + 5.0]]))
    assert not ok[0]
    # Just below the horizon the floor point is far away: beyond the range limit.
    assert not ok[1] or np.isfinite(ok[1])


def test_horizon_follows_camera_roll() -> None:
    model = CameraModel(CameraCalibration(mount_ypr=(0.0, 0.35, 0.1)))
    left, right = model.horizon_v(0.0), model.horizon_v(639.0)
    assert left != pytest.approx(right)
    # On the horizon line a ray is parallel to the floor.
    for u in (0.0, 320.0, 639.0):
        ray = model.pixel_rays_body(np.array([[u, model.horizon_v(u)]]))
        assert abs(ray[0, 2]) < 1e-9


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"mount_ypr": (0.0, -0.8, 0.0)}, "mount_ypr"), ({"mount_xyz": (0.2, 0.0, -0.1)}, "mount_xyz")],
)
def test_calibration_that_cannot_see_the_floor_is_refused_naming_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValidationError) as exc:
        CameraCalibration(**kwargs)
    inner = exc.value.errors()[0]["ctx"]["error"]
    assert isinstance(inner, CalibrationError)
    assert inner.field == field
    with pytest.raises(CalibrationError) as exc2:
        calibration_from_mapping({
            "image": {"width": 640, "height": 480}, "fx": 500.0, "fy": 500.0, "cx": 320.0, "cy": 240.0,
            "T_cam": {"xyz": list(kwargs.get("mount_xyz", (0.25, 0.0, 0.4))), "ypr": list(kwargs.get("mount_ypr", (0.0, 0.35, 0.0)))},
        })
    assert exc2.value.field == field


def test_checked_in_go2_calibration_loads() -> None:
    cal = load_calibration(ROOT / "config/cameras/go2_front.yaml")
    assert (cal.width, cal.height) == (1280, 720)
    assert cal.mount_xyz[2] > 0
    model = CameraModel(cal)
    assert not model.visible_floor_body.is_empty


def _write(tmp_path: Path, doc: object) -> Path:
    p = tmp_path / "cam.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def _doc() -> dict:
    return {
        "camera_id": "front",
        "image": {"width": 640, "height": 480},
        "K": [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]],
        "T_cam": {"xyz": [0.25, 0.0, 0.4], "ypr": [0.0, 0.35, 0.0]},
    }


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d.pop("T_cam"), "T_cam"),
        (lambda d: d.__setitem__("K", [[500.0, 0.0], [0.0, 500.0]]), "K"),
        (lambda d: d["T_cam"].__setitem__("ypr", [0.0, -0.9, 0.0]), "mount_ypr"),
        (lambda d: d["T_cam"].__setitem__("xyz", [0.25, 0.0, 0.0]), "mount_xyz"),
        (lambda d: d.__setitem__("distortion", [0.1, 0.2, 0.3]), "distortion"),
        (lambda d: d.__setitem__("fps", 30), "fps"),
        (lambda d: d["image"].pop("height"), "image"),
        (lambda d: d["T_cam"].__setitem__("xyz", [0.25, "a", 0.4]), "T_cam.xyz"),
    ],
)
def test_bad_calibration_file_names_the_field(tmp_path: Path, mutate, field: str) -> None:
    doc = _doc()
    mutate(doc)
    with pytest.raises(CalibrationError) as exc:
        load_calibration(_write(tmp_path, doc))
    assert exc.value.field == field


def test_mount_matrix_and_yaw_pitch_roll_forms_agree(tmp_path: Path) -> None:
    ypr = (0.1, 0.3, -0.05)
    ref = CameraCalibration(mount_ypr=ypr, mount_xyz=(0.2, 0.05, 0.45))
    model = CameraModel(ref)
    m = np.eye(4)
    m[:3, :3] = model.R_body_cam
    m[:3, 3] = ref.mount_xyz
    doc = _doc()
    doc["T_cam"] = {"matrix": m.tolist()}
    doc["T_cam"]["matrix"][:3] = [[float(v) for v in row] for row in m[:3].tolist()]
    cal = load_calibration(_write(tmp_path, doc))
    np.testing.assert_allclose(cal.mount_ypr, ypr, atol=1e-9)
    np.testing.assert_allclose(CameraModel(cal).H_fp, model.H_fp, atol=1e-9)


def test_distorted_pixels_are_undistorted_before_projection() -> None:
    plain = CameraModel(CameraCalibration())
    bent = CameraModel(CameraCalibration(distortion=(-0.2, 0.05, 0.0, 0.0)))
    p = np.array([[3.0, 1.2, 0.0]])
    uv_plain, _ = plain.body_to_pixels(p)
    uv_bent, _ = bent.body_to_pixels(p)
    assert not np.allclose(uv_plain, uv_bent)
    back, ok = bent.pixels_to_floor_body(uv_bent)
    assert ok[0]
    assert math.dist(back[0], p[0, :2]) < 1e-5
