r"""Tracked people (issue 12): a velocity estimate with a sound bound, set-based prediction.

DESIGN rule 2 bounds an untracked person by the pedestrian speed v_ped: at age τ after the
frame, their body lies in F ⊕ B(e + v_ped·τ) (F the detected footprint, e its placement
error: the camera robot's pose transfer + perception, the r_loc + r_perc of its
inflation). A person seen in consecutive scenes can do better, under one more bound,
their acceleration |p̈| ≤ a (set-based prediction of traffic participants under bounded
speed and acceleration: Koschi and Althoff, "SPOT", IV 2017):

* **velocity**: with centres c_i = p(t_i) + η_i, |η_i| ≤ e_i, the mean velocity over
  [t_i, t_n] is (c_n − c_i)/Δ ± (e_n + e_i)/Δ, and with |p̈| ≤ a the velocity at t_n
  differs from that mean by at most a·Δ/2 (v(t_n) − v̄ = (1/Δ)∫(v(t_n) − v(s))ds, each
  term ≤ a·(t_n − s)). So v(t_n) ∈ v̂_i ⊕ B(δ_i), δ_i = (e_n + e_i)/Δ + a·Δ/2, for every
  earlier sighting i of the same person; the smallest δ_i is kept;
* **prediction**: p(t_n + τ) − p(t_n) ∈ v̂·τ ⊕ B(δ·τ + a·τ²/2), so the body lies in
  (F + v̂·τ) ⊕ B(e + δ·τ + a·τ²/2). That set *intersected* with the untracked one is
  still sound (both contain the body) and never larger than either: `predicted`.

**Association** is where a wrong answer would be unsound (a velocity of someone else).
A detection n continues track T (last seen in the previous accepted scene, Δ ≤
`max_gap_s` ago) only when all of these hold, else it starts a new, untracked track:

1. gating both ways: T's last centre is within e_T + e_n + v_ped·Δ of c_n (anyone at n's
   place was that close at t_T), n is the only detection within T's gate and T the only
   track within n's: two candidates either way is ambiguous → untracked;
2. visibility, either way round (perception assumption, as for observed-free floor,
   DESIGN rule 7: every person in view is detected): *origin* — the region
   R = B(c_n, e_n + v_ped·Δ) a person at n's place came from lay, at t_T, inside the
   camera's view (frustum shrunk by the placement error for the camera pose) and outside
   the occlusion shadow of every *other* thing of that scene (detections, mapped
   furniture, walls), so whoever is at n's place was detected at t_T, and the only
   candidate (1) is T; or *destination* — the region B(c_T, e_T + v_ped·Δ) T's person can
   have reached was in view at t_n in the same sense, so T's person is among the
   detections of t_n, inside T's gate, and the only one there (1) is n;
3. consistency (SPOT's "remove an assumption once it is violated"): if T has a velocity,
   c_n must lie within T's own prediction widened by e_n; a person who moved otherwise
   (faster acceleration than assumed, or a mis-association) is untracked from then on.

Residual assumption (like "nobody hides directly behind a team robot" of the world
model): nobody stays fully hidden in the occlusion shadow of the tracked person itself
(their detection at either end of the interval) and takes their place within one scene
interval. Close to the camera the view is too narrow to vouch for either region over a
scene interval (a person 1.2 m ahead can step out of an 80° view in 0.35 s): such
detections stay untracked. Only `person` detections with a compact
footprint (circumradius ≤ `max_footprint_radius_m`, i.e. not placed along viewing rays)
are tracked; `unknown` and everything else keeps the untracked bound.

Pure functions; no I/O. Frames: world; metres, seconds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import shapely
import shapely.affinity
from pydantic import BaseModel, ConfigDict, Field
from shapely.geometry.base import BaseGeometry

from contracts import GeometricScene
from shared.geometry.camera import CameraModel
from shared.geometry.inflation import InflationSettings, inflate_polygon
from shared.geometry.occlusion import occlusion_shadow
from shared.geometry.polygons import polygon_contract, to_shapely
from shared.geometry.world_model import frustum_world

__all__ = ["Detection", "Estimate", "TrackerState", "TrackingSettings", "predicted", "track_scene", "update_tracks"]


class TrackingSettings(BaseModel):
    """Person tracking (issue 12); see the module docstring."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    enabled: bool = True
    #: Bound on a person's acceleration, m/s² (an assumption like the speed bound of
    #: DESIGN rule 2: walking people; configure what the site's people do).
    accel_mps2: float = Field(default=1.0, gt=0.0)
    #: Sightings kept per track for the velocity estimate, s.
    window_s: float = Field(default=3.0, gt=0.0)
    #: A track continues only from the previous accepted scene, at most this long ago, s.
    max_gap_s: float = Field(default=1.0, gt=0.0)
    #: Labels tracked, and the largest footprint circumradius (m) of a tracked detection.
    labels: tuple[str, ...] = ("person",)
    max_footprint_radius_m: float = Field(default=0.6, gt=0.0)


@dataclass(frozen=True)
class Detection:
    """One dynamic detection of a scene: id, footprint centre, placement error e (m)."""

    obstacle_id: str
    centre: tuple[float, float]
    error_m: float


@dataclass(frozen=True)
class Estimate:
    """A tracked detection's velocity at its observation time and the bound on its error."""

    track_id: str
    velocity: tuple[float, float]
    error_mps: float


@dataclass(frozen=True)
class _Sighting:
    t: float
    centre: tuple[float, float]
    error_m: float


@dataclass(frozen=True)
class _Track:
    track_id: str
    sightings: tuple[_Sighting, ...]
    estimate: Estimate | None = None


@dataclass(frozen=True)
class TrackerState:
    """Tracks of the last accepted scene and what that scene's camera could see."""

    tracks: tuple[_Track, ...] = ()
    t: float | None = None
    #: Where a person was visible at `t`: the frustum (shrunk later per detection) and the
    #: occlusion shadows of everything in the scene, keyed by obstacle id ("" for walls
    #: and map furniture, never excused).
    frustum: BaseGeometry | None = None
    shadows: tuple[tuple[str, BaseGeometry], ...] = ()
    #: Which track each obstacle id of the last scene belongs to.
    of_obstacle: Mapping[str, str] = field(default_factory=dict)
    next_id: int = 0


def _dist(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _velocity(sightings: Sequence[_Sighting], accel: float, v_ped: float) -> tuple[tuple[float, float], float] | None:
    """Best (v̂, δ) at the newest sighting from every earlier one (module docstring)."""
    n = sightings[-1]
    best: tuple[tuple[float, float], float] | None = None
    for s in sightings[:-1]:
        dt = n.t - s.t
        if not dt > 0.0:
            continue
        v = ((n.centre[0] - s.centre[0]) / dt, (n.centre[1] - s.centre[1]) / dt)
        err = (n.error_m + s.error_m) / dt + 0.5 * accel * dt
        if best is None or err < best[1]:
            best = (v, err)
    if best is None or not best[1] < 2.0 * v_ped:
        return None  # no better than the speed bound alone: stay untracked
    return best


def update_tracks(
    state: TrackerState,
    detections: Sequence[Detection],
    *,
    t: float,
    frustum: BaseGeometry,
    shadows: Sequence[tuple[str, BaseGeometry]],
    v_ped: float,
    settings: TrackingSettings,
) -> tuple[TrackerState, dict[str, Estimate]]:
    """Associate this scene's detections (at time `t`) with the previous scene's tracks.

    Returns the new state (one track per detection, continued or new) and the estimate
    of every detection whose track has one. `frustum`/`shadows` describe what this
    scene's camera saw (kept for the next association)."""
    prev = state.tracks if state.t is not None and 0.0 < t - state.t <= settings.max_gap_s else ()
    dt = (t - state.t) if state.t is not None else 0.0
    a = settings.accel_mps2

    def gates(tr: _Track, d: Detection) -> bool:
        last = tr.sightings[-1]
        return _dist(last.centre, d.centre) <= last.error_m + d.error_m + v_ped * dt

    cands = {d.obstacle_id: [tr for tr in prev if gates(tr, d)] for d in detections}
    claimed = {tr.track_id: [d for d in detections if gates(tr, d)] for tr in prev}
    own_obstacle = {tid: oid for oid, tid in state.of_obstacle.items()}
    out_tracks: list[_Track] = []
    estimates: dict[str, Estimate] = {}
    of_obstacle: dict[str, str] = {}
    next_id = state.next_id
    for d in detections:
        cont = None
        cs = cands[d.obstacle_id]
        if len(cs) == 1 and len(claimed[cs[0].track_id]) == 1:
            tr = cs[0]
            last = tr.sightings[-1]
            seen = (_visible(d.centre, d.error_m + v_ped * dt, d.error_m, state.frustum, state.shadows,
                             own_obstacle.get(tr.track_id))
                    or _visible(last.centre, last.error_m + v_ped * dt, d.error_m, frustum, shadows, d.obstacle_id))
            if seen and _consistent(tr, d, dt, a):
                cont = tr
        if cont is None:
            track = _Track(f"t{next_id}", (_Sighting(t, d.centre, d.error_m),))
            next_id += 1
        else:
            keep = tuple(s for s in cont.sightings if t - s.t <= settings.window_s)
            sightings = (*keep, _Sighting(t, d.centre, d.error_m))
            est = _velocity(sightings, a, v_ped)
            track = _Track(cont.track_id, sightings,
                           Estimate(cont.track_id, est[0], est[1]) if est is not None else None)
        out_tracks.append(track)
        of_obstacle[d.obstacle_id] = track.track_id
        if track.estimate is not None:
            estimates[d.obstacle_id] = track.estimate
    new = TrackerState(tracks=tuple(out_tracks), t=t, frustum=frustum, shadows=tuple(shadows),
                       of_obstacle=of_obstacle, next_id=next_id)
    return new, estimates


def _visible(centre: tuple[float, float], radius: float, pose_margin: float, frustum: BaseGeometry | None,
             shadows: Sequence[tuple[str, BaseGeometry]], own: str | None) -> bool:
    """Guard 2: the disc B(centre, radius) was in view: inside the frustum shrunk by
    `pose_margin` (it was placed with the camera's estimated pose; a detection's placement
    error holds that pose's transfer term) and in no occlusion shadow but `own`'s."""
    if frustum is None or frustum.is_empty:
        return False
    region = shapely.Point(centre).buffer(radius, quad_segs=8)
    if not frustum.buffer(-pose_margin, quad_segs=4).covers(region):
        return False
    return not any(key != own and shadow.intersects(region) for key, shadow in shadows)


def _consistent(tr: _Track, d: Detection, dt: float, a: float) -> bool:
    """Guard 3: a track with a velocity must have moved as it predicted."""
    if tr.estimate is None:
        return True
    last = tr.sightings[-1]
    v, err = tr.estimate.velocity, tr.estimate.error_mps
    expect = (last.centre[0] + v[0] * dt, last.centre[1] + v[1] * dt)
    return _dist(expect, d.centre) <= last.error_m + d.error_m + err * dt + 0.5 * a * dt * dt


def predicted(footprint: BaseGeometry, base_m: float, age_s: float, *, v_ped: float,
              velocity: tuple[float, float] | None = None, error_mps: float | None = None,
              accel: float | None = None, quad_segs: int = 4) -> BaseGeometry:
    """Where a dynamic obstacle may be `age_s` after its frame, grown by `base_m` (its
    other inflation terms): F ⊕ B(base + v_ped·τ), intersected, for a tracked person,
    with (F + v̂·τ) ⊕ B(base + δ·τ + a·τ²/2) (module docstring). Sound outer sets."""
    tau = max(0.0, age_s)
    untracked = inflate_polygon(footprint, base_m + v_ped * tau, quad_segs)
    if velocity is None or error_mps is None or accel is None:
        return untracked
    moved = shapely.affinity.translate(footprint, velocity[0] * tau, velocity[1] * tau)
    tracked = inflate_polygon(moved, base_m + error_mps * tau + 0.5 * accel * tau * tau, quad_segs)
    both = untracked.intersection(tracked)
    if both.is_empty or not isinstance(both, shapely.Polygon):
        # Both contain the body, so they overlap; a degenerate intersection (numerics)
        # falls back to the smaller of the two sound sets.
        return untracked if untracked.area <= tracked.area else tracked
    return both


def predicted_over(footprint: BaseGeometry, base_m: float, age_lo_s: float, age_hi_s: float, *, v_ped: float,
                   velocity: tuple[float, float] | None = None, error_mps: float | None = None,
                   accel: float | None = None, quad_segs: int = 4) -> BaseGeometry:
    """Where a dynamic obstacle may be at ANY age in [age_lo_s, age_hi_s]: one set for a
    band of tube steps (the reach gate's `StepwiseInflation`).

    The untracked disc only grows with the age, so its largest age covers the band. The
    tracked set moves with v̂ while it grows, so its set at the band's last age leaves the
    person's earlier positions behind (red-team finding: 0.09 m at the first step of a
    default band): it is the convex hull of the tracked sets at both ends. Sound: with
    τ = (1−λ)τ_lo + λτ_hi its radius r(τ) = base + δτ + aτ²/2 is convex, so r(τ) ≤
    (1−λ)r(τ_lo) + λr(τ_hi), and every f + v̂τ + b (f ∈ F, |b| ≤ r(τ)) is the same convex
    combination of points of the two end sets. Intersected with the untracked disc at the
    largest age, which holds the person at every age of the band."""
    lo, hi = max(0.0, age_lo_s), max(0.0, age_hi_s)
    untracked = inflate_polygon(footprint, base_m + v_ped * hi, quad_segs)
    if velocity is None or error_mps is None or accel is None:
        return untracked
    ends = [inflate_polygon(shapely.affinity.translate(footprint, velocity[0] * tau, velocity[1] * tau),
                            base_m + error_mps * tau + 0.5 * accel * tau * tau, quad_segs) for tau in (lo, hi)]
    tracked = shapely.union_all(ends).convex_hull
    both = untracked.intersection(tracked)
    if both.is_empty or not isinstance(both, shapely.Polygon):
        return untracked if untracked.area <= tracked.area else tracked
    return both


def track_scene(
    state: TrackerState,
    scene: GeometricScene,
    *,
    model: CameraModel,
    walls: Sequence[BaseGeometry],
    inflation: InflationSettings,
    settings: TrackingSettings,
    now: float,
) -> tuple[GeometricScene, TrackerState]:
    """Track the people of an accepted camera scene and publish their prediction.

    Each tracked detection carries its velocity and error bound; each robot's published
    O⁺ of it becomes `predicted` at the scene's age (what the reasoner and the path
    search see; the reach gate predicts every tube step itself)."""
    frame = scene.frame
    if frame is None or not settings.enabled:
        return scene, state
    pose = frame.camera_pose
    any_robot = next(iter(scene.robots.values()), None)
    dets: list[Detection] = []
    shapes: dict[str, BaseGeometry] = {}
    for o in scene.obstacles:
        shapes[o.obstacle_id] = to_shapely(o.footprint)
        if not (o.dynamic and o.source == "perception" and o.label in settings.labels
                and o.observed_at == scene.observed_at and any_robot is not None
                and o.obstacle_id in any_robot.terms):
            continue
        fp = shapes[o.obstacle_id]
        c = fp.centroid
        radius = max(math.hypot(x - c.x, y - c.y) for x, y in fp.exterior.coords)
        if radius > settings.max_footprint_radius_m:
            continue  # placed along its viewing rays: no centre to track
        terms = any_robot.terms[o.obstacle_id]
        dets.append(Detection(o.obstacle_id, (float(c.x), float(c.y)), terms.r_loc + terms.r_perc))
    reach = model.calibration.max_range_m
    frustum = frustum_world(model.visible_floor_body, pose, reach)
    eye = CameraModel.body_to_world(model.t_body_cam[:2].reshape(1, 2), (pose.x, pose.y, pose.theta))[0]
    eye_xy = (float(eye[0]), float(eye[1]))
    own = {d.obstacle_id for d in dets}
    shadows = [(oid if oid in own else "", occlusion_shadow(g, eye_xy, reach + 1.0)) for oid, g in shapes.items()]
    shadows += [("", occlusion_shadow(w, eye_xy, reach + 1.0)) for w in walls if not w.is_empty]
    new_state, estimates = update_tracks(state, dets, t=scene.observed_at, frustum=frustum, shadows=shadows,
                                         v_ped=inflation.pedestrian_speed_mps, settings=settings)
    if not estimates:
        return scene, new_state
    obstacles = [o.model_copy(update={"track_id": estimates[o.obstacle_id].track_id,
                                      "velocity": estimates[o.obstacle_id].velocity,
                                      "velocity_error_mps": estimates[o.obstacle_id].error_mps})
                 if o.obstacle_id in estimates else o for o in scene.obstacles]
    age = now + inflation.horizon_s - scene.observed_at
    robots = {}
    for rid, rc in scene.robots.items():
        inflated = dict(rc.inflated)
        for oid, est in estimates.items():
            if oid not in rc.terms:
                continue
            t = rc.terms[oid]
            g = predicted(shapes[oid], t.r_safe - t.r_motion, age, v_ped=inflation.pedestrian_speed_mps,
                          velocity=est.velocity, error_mps=est.error_mps, accel=settings.accel_mps2,
                          quad_segs=inflation.quad_segs)
            inflated[oid] = polygon_contract(g)
        robots[rid] = rc.model_copy(update={"inflated": inflated})
    return scene.model_copy(update={"obstacles": obstacles, "robots": robots}), new_state
