"""A tracked person the red-team pass used to break the reach gate's band sets (tests/
reach/test_people_bands.py, tests/sim/test_people_bands_truth.py): walking +x at the speed
bound at the first sighting and braking at the acceleration bound since; two sightings one
scene interval apart, placed `E` behind and then `E` ahead of the truth (within the
detection error the tracker assumes). The gate's own tracker then estimates v̂ 2.47 m/s
with δ 1.32 m/s against a true 1.15 m/s: the tracked set races ahead of the person."""

from __future__ import annotations

from shapely.geometry import Point, box

from contracts import InflationTerms, Obstacle, RobotConstraints
from shared.geometry.polygons import polygon_contract
from shared.geometry.tracking import (
    Detection,
    Estimate,
    TrackerState,
    TrackingSettings,
    update_tracks,
)

ACCEL, V_PED, E = 1.0, 1.5, 0.2  # |a| <= 1 m/s², |v| <= 1.5 m/s; detections within 0.2 m
R_BODY, R_ROBOT = 0.25, 0.35
T_I, T_N = 10.0, 10.35  # the two sightings
DT, BAND_STEPS = 0.1, 3  # the reach gate's default: 15 steps in 5 bands


def braking_person(t: float) -> tuple[float, float]:
    """The person's true centre at `t`."""
    s = t - T_I
    return (1.5 * s - 0.5 * ACCEL * s * s, 0.0)


def tracked() -> Estimate:
    """The gate's own tracker on the two sightings (everything in view, no shadows)."""
    view = box(-50, -50, 50, 50)
    state, _ = update_tracks(TrackerState(), [Detection("o1", (braking_person(T_I)[0] - E, 0.0), E)], t=T_I,
                             frustum=view, shadows=[], v_ped=V_PED, settings=TrackingSettings())
    _, est = update_tracks(state, [Detection("o2", (braking_person(T_N)[0] + E, 0.0), E)], t=T_N, frustum=view,
                           shadows=[], v_ped=V_PED, settings=TrackingSettings())
    return est["o2"]


def tracked_obstacle() -> tuple[Obstacle, RobotConstraints]:
    """The second sighting as the scene's dynamic obstacle, and a robot's constraints on it."""
    track = tracked()
    footprint = Point(braking_person(T_N)[0] + E, 0.0).buffer(R_BODY, quad_segs=16)
    terms = InflationTerms(r_robot=R_ROBOT, r_loc=0.1, r_perc=0.1, r_delay=0.0, r_margin=0.05, r_motion=0.0)
    person = Obstacle(obstacle_id="o2", label="person", source="perception", footprint=polygon_contract(footprint),
                      dynamic=True, observed_at=T_N, velocity=track.velocity, velocity_error_mps=track.error_mps,
                      track_id=track.track_id)
    rc = RobotConstraints(robot_id="go2", inflated={"o2": polygon_contract(footprint.buffer(1.0))},
                          terms={"o2": terms}, corridor=None)
    return person, rc
