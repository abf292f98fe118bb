"""Builders for geometry tests: camera, poses, scenes with objects standing on the floor."""

from __future__ import annotations

import math

import numpy as np

from contracts.pipeline import (
    FrameRef,
    ImageRegion,
    Polygon,
    Pose,
    SceneInterpretation,
    SceneObject,
    VlmScene,
)
from shared.geometry.bench import panel_box
from shared.geometry.camera import CameraCalibration, CameraModel
from shared.geometry.convert import GeometrySettings, MapPrior
from shared.team import RobotConfig

CAL = CameraCalibration()
MODEL = CameraModel(CAL)
NOW = 50.0


def floor_image_polygon(model: CameraModel = MODEL, rows_below_horizon: float = 25.0) -> list[tuple[float, float]]:
    c = model.calibration
    hv = model.horizon_v()
    return [(0.0, c.height - 1.0), (c.width - 1.0, c.height - 1.0), (c.width - 1.0, hv + rows_below_horizon), (0.0, hv + rows_below_horizon)]


def interp_with(
    objects: list[SceneObject] = (),  # type: ignore[assignment]
    *,
    floor: list[ImageRegion] | None = None,
    hazards: list[ImageRegion] = (),  # type: ignore[assignment]
    camera_pose: Pose | None = None,
    stamp: float = NOW - 0.2,
    cal: CameraCalibration = CAL,
    camera_id: str | None = None,
) -> SceneInterpretation:
    pose = camera_pose or Pose(x=0.0, y=0.0, theta=0.0)
    if floor is None:
        floor = [ImageRegion(label="floor", polygon=floor_image_polygon(CameraModel(cal)))]
    frame = FrameRef(
        robot_id="go2", camera_id=camera_id or cal.camera_id, seq=7, stamp=stamp, width=cal.width,
        height=cal.height, camera_pose=pose,
    )
    return SceneInterpretation(
        cycle_id=3, frame=frame, scene=VlmScene(objects=list(objects), floor=list(floor), hazards=list(hazards)), backend="test",
    )


def box_on_floor(x: float, y: float, width: float = 0.5, label: str = "chair", confidence: float | None = 0.8, pose: Pose | None = None) -> SceneObject:
    """Detection of a panel standing at body-frame (x, y) of the camera robot."""
    box = panel_box(MODEL, pose or Pose(x=0, y=0, theta=0), (x, y), width, 1.0)
    return SceneObject(label=label, box=box, confidence=confidence)


ROBOTS = {
    "go2": RobotConfig(platform="go2", camera=True, footprint_radius=0.35, v_max=0.8),
    "svea": RobotConfig(platform="svea", footprint_radius=0.30, v_max=1.0),
}


def poses(go2: Pose | None = None, svea: Pose | None = None) -> dict[str, Pose]:
    return {
        "go2": go2 or Pose(x=0.0, y=0.0, theta=0.0, sigma_xy=0.02, sigma_theta=0.01),
        "svea": svea or Pose(x=0.0, y=-2.0, theta=0.0, sigma_xy=0.04),
    }


WORKSPACE = Polygon(exterior=[(-2.0, -4.0), (10.0, -4.0), (10.0, 4.0), (-2.0, 4.0)])


def map_prior(**kw: object) -> MapPrior:
    base: dict[str, object] = {"workspace": WORKSPACE, "goal": (6.0, -2.0)}
    base.update(kw)
    return MapPrior(**base)  # type: ignore[arg-type]


def run(interp, *, settings: GeometrySettings | None = None, robots=None, pose_map=None, mp=None, now: float = NOW, report: bool = False):
    from shared.geometry.convert import convert, convert_with_report

    fn = convert_with_report if report else convert
    return fn(
        interp, calibration=CAL, robots=robots or ROBOTS, poses=pose_map or poses(), map_prior=mp or map_prior(),
        settings=settings or GeometrySettings(), now=now, cycle_id=3,
    )


def rot(theta: float) -> np.ndarray:
    return np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
