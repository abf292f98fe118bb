"""Gate 3's decision, pure: one scene (or a map-only tick) and the robots' poses → the
GeometricScene to publish, or the refusal to publish instead, and the gate's next memory.

The memory is the world model (DESIGN rule 7: only an accepted scene enters it) and the
people tracks (issue 12: a refused scene ends every track, since an unobserved interval
can hide a swap of people). The conversion itself is `shared.geometry.convert`, the
tracking `shared.geometry.tracking`; this module decides what the gate keeps and says.
No I/O, no clock: `now` is passed in. `service.py` subscribes, calls `decide_scene` and
publishes what it returns.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from shapely.geometry.base import BaseGeometry

from contracts import GeometricScene, Pose, SceneInterpretation
from services.settings import Settings
from shared.geometry.camera import CameraCalibration
from shared.geometry.convert import (
    GeometryRejection,
    GeometrySettings,
    MapPrior,
    camera_model,
    convert_with_report,
)
from shared.geometry.polygons import to_shapely
from shared.geometry.projection import ItemRejection
from shared.geometry.tracking import TrackerState, track_scene
from shared.geometry.world_model import WorldModel
from shared.limits import at_most
from shared.model_grid import model_pixel_scale
from shared.team import RobotConfig

__all__ = ["GeometryMemory", "SceneOutcome", "decide_scene", "model_grid_conversion", "scene_admission"]


def model_grid_conversion(settings: Settings) -> GeometrySettings:
    """Conversion settings with the reprojection budget in frame pixels.

    The box-edge uncertainty (quantisation + jitter) is a property of the model's answer,
    so it is in the pixels of the grid the model saw (Qwen2.5-VL's resized image). When
    that grid is coarser than the frame, one model pixel is `model_pixel_scale` frame
    pixels and the budget grows by that factor; it never shrinks below the configured one.
    """
    conv = settings.geometry.conversion
    if settings.scene.backend != "ollama" or settings.camera_robot is None:
        return conv
    cal = settings.geometry.camera
    scale = model_pixel_scale(cal.width, cal.height, **settings.scene.image_bounds())
    if scale <= 1.0:
        return conv
    rep = conv.projection.reprojection
    rep = rep.model_copy(update={"quantisation_px": rep.quantisation_px * scale,
                                 "box_jitter_px": rep.box_jitter_px * scale})
    return conv.model_copy(update={"projection": conv.projection.model_copy(update={"reprojection": rep})})


def scene_admission(stamp: float, *, newest_frame: float, now: float, clock_tolerance_s: float) -> str | None:
    """Whether a scene that just arrived is queued for conversion: None when it is, else
    why not — `scene_from_future` (a refusal: HOLD) or `scene_out_of_order` (a counted
    drop: a newer frame's scene was already taken, so downstream loses nothing).

    The future bound comes first, with the conversion's own tolerance: the newest-frame
    mark moves only for a stamp the conversion could accept, so one stamp far ahead of
    the clock cannot make every later real scene look older than it and be dropped
    without an event until the clock catches up (red-team F2). A NaN stamp refuses."""
    if not at_most(stamp - now, clock_tolerance_s):
        return "scene_from_future"
    if not stamp > newest_frame:
        return "scene_out_of_order"
    return None


@dataclass(frozen=True)
class GeometryMemory:
    """What gate 3 keeps between scenes."""

    #: The persistent world model; None only when it is switched off.
    world: WorldModel | None
    tracks: TrackerState = field(default_factory=TrackerState)


@dataclass(frozen=True)
class SceneOutcome:
    """One conversion's result: a scene to publish or the refusal, and the next memory."""

    memory: GeometryMemory
    #: The scene to publish, or the refusal to publish instead (a HOLD FailureEvent).
    result: GeometricScene | GeometryRejection
    #: Items dropped inside an accepted scene, or kept placed along their viewing rays.
    items: tuple[ItemRejection, ...] = ()
    #: People of the published scene that carry a tracked velocity.
    tracked: int = 0


def decide_scene(
    memory: GeometryMemory, interp: SceneInterpretation | None, *, poses: dict[str, Pose],
    calibration: CameraCalibration, robots: Mapping[str, RobotConfig], map_prior: MapPrior,
    settings: GeometrySettings, now: float, cycle_id: int, walls: Sequence[BaseGeometry] | None = None,
) -> SceneOutcome:
    """Convert `interp` (None: a map-only tick) with the robots at `poses`.

    Accepted: the world model that observed it and the tracks that followed it become the
    next memory. Refused: the world model is left as it was, every track ends. `walls`
    (the map's, as shapely) may be passed in so a caller builds them once."""
    try:
        result = convert_with_report(
            interp, calibration=calibration, robots=robots, poses=poses, map_prior=map_prior,
            settings=settings, now=now, cycle_id=cycle_id, world=memory.world)
    except GeometryRejection as exc:
        return SceneOutcome(memory=GeometryMemory(world=memory.world), result=exc)
    world = result.world if result.world is not None else memory.world
    scene, tracks, tracked = result.scene, memory.tracks, 0
    if interp is not None and settings.tracking.enabled:
        shapes = list(walls) if walls is not None else [to_shapely(w) for w in map_prior.walls]
        scene, tracks = track_scene(tracks, scene, model=camera_model(calibration), walls=shapes,
                                    inflation=settings.inflation, settings=settings.tracking, now=now)
        tracked = sum(o.velocity is not None for o in scene.obstacles)
    return SceneOutcome(memory=GeometryMemory(world=world, tracks=tracks), result=scene,
                        items=tuple(result.rejections), tracked=tracked)
