"""Gate 3's persistent world model: what some camera has seen, kept in the world frame.

DESIGN rule 7: unobserved space is never free. A corridor may hold only space that a
camera observed free, or that the site map declares known-free. This module keeps the
layers that rule needs, fed by every accepted scene of every camera robot; the geometry
service owns one `WorldModel` and `shared.geometry.convert` reads it every cycle.

Layers (world frame, metres, shapely geometry; times in the gate's clock, seconds):

- *observed-free* P: floor a camera saw, inside its frustum and resolvable range,
  that the VLM labelled traversable, that no detected obstacle occludes (the shadow
  behind a footprint, as seen from the camera, is unobserved), shrunk by the camera
  pose's transfer uncertainty. P ages soundly against people: a person who was outside
  P at time t can be at most v_ped·(t' − t) inside it at t', and never comes through a
  wall. So P is carried forward by the recursion

      P(t') = (erode(P(t) ∪ W, v_ped·(t' − t)) − W) ∪ F(t')          (W: map walls)

  where F(t') is the newest observation. Each step is an inner approximation
  (`erode_polygon`), so every point of P(now) is free of static objects and of people
  at `now` (set-based occlusion handling: Orzechowski, Koschi and Althoff, "Tackling
  occlusions in autonomous driving", ITSC 2018, §III: the occluded set grows at the
  pedestrian bound). Floor not re-observed within the memory horizon is forgotten.
- *remembered static obstacles and hazards*: footprints and hazard regions kept after
  they leave the view, with the camera pose and lever arm they were observed with (so
  their inflation keeps that uncertainty), until re-observed as absent (mostly covered
  by newly observed free floor) or older than the memory horizon. Dynamic obstacles
  (people) are not remembered: once out of view they are inside unobserved space,
  which the erosion of P already accounts for.
- *site map* (`SiteMap`): walls, known-free floor K (trusted for static objects: no
  furniture or hazard the map does not list), known furniture, known hazards.

The corridor base of every robot is P ∪ K ∪ (the robots' own bodies), minus walls,
obstacles and hazards; `shared.geometry.convert` subtracts and erodes. This module never
does I/O and never reads a clock: every time is passed in.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Literal, overload

import numpy as np
import shapely
from pydantic import BaseModel, ConfigDict, Field
from shapely.geometry.base import BaseGeometry

from contracts.pipeline import Polygon, Pose
from shared.geometry.camera import CameraModel
from shared.geometry.fusion import MAX_MEMBERS, MERGE_HAUSDORFF_M, Evidence, Sighting, same_object
from shared.geometry.inflation import QUAD_SEGS, erode_polygon, inflate_polygon, offset_factor
from shared.geometry.occlusion import occlusion_shadows
from shared.geometry.polygons import disc, to_shapely

EMPTY = shapely.Polygon()
#: Observed floor whose edge lies this close to a wall is bounded by the wall, m.
WALL_CONTACT_M = 0.05
#: Arc segments per quarter circle of the people erosion (coarse: it is redone every
#: scene; `offset_factor` keeps it an outer approximation of the dilation it removes).
ERODE_QUAD_SEGS = 2
#: Tolerance of the vertex simplification of the carried observed-free layer, m.
SIMPLIFY_M = 0.02


class WorldModelSettings(BaseModel):
    """Parameters of the world model (gate 3)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    #: Off only to demonstrate the old corridor (map workspace minus the current frame);
    #: a deployment keeps it on.
    enabled: bool = True
    #: Map known-free floor counts as free of people too, unobserved or not: a site rule,
    #: declared by the lab, never assumed (issue 8). Off (the default) is the sound rule
    #: for people: they are handled in known-free floor like anywhere else, by the
    #: occlusion rule, so only floor a camera observed is free of them (README, "World
    #: model"). Under it one forward camera's observed floor in an open room is eroded away
    #: within about 1 s (v_ped·(age + people_lookahead_s)), so S1's robots never move: a lab
    #: whose protocol keeps people off the mapped floor or in view of the camera (the
    #: paper's supervised trials) declares it, as the paper's scenarios do in their `map`
    #: section. Scenario W5 shows what the declaration cannot see: a person stepping out
    #: from behind mapped furniture into floor no camera watches.
    known_free_clears_people: bool = False
    #: Observed floor, obstacles and hazards not re-observed for this long are forgotten, s.
    memory_horizon_s: float = Field(default=30.0, gt=0.0)
    #: Pedestrian speed bound for the erosion of observed-free space, m/s. None: the
    #: inflation's `pedestrian_speed_mps` (1.5 m/s), so both use one bound.
    pedestrian_speed_mps: float | None = Field(default=None, ge=0.0)
    #: How far past the scene's time the corridor must stay free of people, s: the scene
    #: may be used until it expires (1.5 s) and each command's tube runs 1.5 s from then,
    #: to standstill. Observed-free floor is eroded by v_ped × (age + this), so a person
    #: stepping out of unobserved space during any tube cannot reach a corridor point.
    people_lookahead_s: float = Field(default=3.0, ge=0.0)
    #: Farthest floor counted as observed, m from the camera robot. None: the
    #: calibration's `max_range_m` (beyond it a pixel row spans too much floor).
    observed_range_m: float | None = Field(default=None, gt=0.0)
    #: Width of the time buckets the memory horizon is enforced with, s.
    bucket_s: float = Field(default=1.0, gt=0.0)
    #: A remembered obstacle or hazard is forgotten when newly observed free floor covers
    #: at least this share of its area (re-observed as absent).
    absent_share: float = Field(default=0.6, gt=0.0, le=1.0)
    #: At most this many remembered obstacles (the oldest are forgotten first; their
    #: area stays out of observed-free space until a camera sees it free).
    max_obstacles: int = Field(default=48, ge=0)
    max_hazards: int = Field(default=24, ge=0)
    #: Gaps between observed floor and a wall narrower than twice this are closed (a
    #: person's body, radius ≥ 0.2 m, does not fit), m; 0 disables.
    wall_gap_m: float = Field(default=0.18, ge=0.0)
    #: Floor hidden behind a team robot (a known body, not an obstacle) counts as
    #: observed up to this far behind it, m, and the body by its radius plus the margin
    #: (motion since the frame). An assumption (README): nobody hides there.
    team_shadow_m: float = Field(default=3.0, ge=0.0)
    team_shadow_margin_m: float = Field(default=0.2, ge=0.0)
    #: How far from the camera robot a static object in view counts as detected, for the
    #: proof that two sightings are one object (shared/geometry/fusion.py, A2). None: the
    #: calibration's `max_range_m` plus 3 m (the range where a floor contact can be
    #: measured, plus the distance at which furniture is still seen and placed along rays).
    detection_range_m: float | None = Field(default=None, gt=0.0)
    #: Margin of a robot's own body disc beyond its radius, m: the body is known to be
    #: free of static objects, and this margin keeps the robot's centre inside its own
    #: (radius-eroded) corridor, so a robot in unobserved space WAITs instead of the
    #: whole scene being refused. No tube fits inside it.
    self_margin_m: float = Field(default=0.03, ge=0.0)


class SiteMap(BaseModel):
    """What the site map declares, world frame. Every layer is optional; the default is
    no knowledge at all (walls come from configuration when a site has them)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    walls: list[Polygon] = Field(default_factory=list)
    #: Floor the map declares free of static objects (furniture, hazards). People in it
    #: are left to perception (see README, "what is assumed").
    known_free: list[Polygon] = Field(default_factory=list)


@dataclass(frozen=True)
class _Bucket:
    """The observed-free frames of one `bucket_s` window (never changed once built)."""

    start: float
    parts: tuple[BaseGeometry, ...]

    @cached_property
    def region(self) -> BaseGeometry:
        return self.parts[0] if len(self.parts) == 1 else shapely.union_all(self.parts)


class _Horizon:
    """The observed-free frames within the memory horizon, in `bucket_s` windows, and
    the union of them all: where observed-free floor may still be.

    Forgetting the oldest window must not re-union every window (30 of them, each of
    ten frames). The closed windows are kept as a queue of unions on two stacks: `_front`
    holds suffix unions of the oldest closed windows (`_front[-1]` is all of them),
    `_back` the union of the windows closed after them; the open window is unioned when
    asked. Dropping a window pops `_front` (rebuilt from the closed windows when empty),
    so a drop costs one union amortised, plus one per closed window. The union is exact
    (the same set as the union of every window's frames). Copy on write: a twin model
    shares windows and unions, never mutates them.
    """

    def __init__(self, bucket_s: float) -> None:
        self.bucket_s = bucket_s
        self.buckets: deque[_Bucket] = deque()
        self._front: list[BaseGeometry] = []
        self._back: BaseGeometry = EMPTY

    def copy(self) -> _Horizon:
        twin = copy.copy(self)
        twin.buckets = deque(self.buckets)
        twin._front = list(self._front)
        return twin

    def add(self, t: float, free: BaseGeometry) -> None:
        b = self.buckets
        if b and t < b[-1].start + self.bucket_s:
            if not free.equals_exact(b[-1].parts[-1], 0.0):  # (a still camera: the same frame)
                b[-1] = _Bucket(b[-1].start, (*b[-1].parts, free))
            return
        if b:  # the open window closes
            closed = b[-1].region
            self._back = closed if self._back.is_empty else shapely.union(self._back, closed)
        b.append(_Bucket(t, (free,)))

    def drop_until(self, limit: float) -> bool:
        """Forget the windows whose newest possible frame is older than `limit`."""
        b = self.buckets
        dropped = False
        while b and b[0].start + self.bucket_s < limit:
            dropped = True
            if len(b) == 1:  # the open window: nothing is left
                b.popleft()
                self._front, self._back = [], EMPTY
                break
            if not self._front:
                acc: BaseGeometry = EMPTY
                front = []
                for w in reversed(list(b)[:-1]):
                    acc = w.region if acc.is_empty else shapely.union(acc, w.region)
                    front.append(acc)
                self._front, self._back = front, EMPTY
            self._front.pop()
            b.popleft()
        return dropped

    def union(self) -> BaseGeometry:
        if not self.buckets:
            return EMPTY
        parts = [g for g in (self._front[-1] if self._front else EMPTY, self._back, self.buckets[-1].region)
                 if not g.is_empty]
        return parts[0] if len(parts) == 1 else shapely.union_all(parts) if parts else EMPTY


@dataclass
class RememberedObstacle:
    """A static object kept in the world frame: its best sighting (the one with the
    smallest placement uncertainty among the sightings proven to be of this object,
    `shared.geometry.fusion`), kept after it leaves the view. Never changed in place (a
    twin model shares them): updates are new objects (`dataclasses.replace`)."""

    #: Key of the best sighting (`WorldModel.sighting_prefix` + "/index", unique in the
    #: model even when a camera's frame seq restarts): the scene's obstacle is `mem/<key>`.
    key: str
    label: str
    footprint: shapely.Polygon
    confidence: float | None
    reprojection_error_m: float
    range_m: float | None
    lever_arm_m: float
    camera_pose: Pose
    observed_at: float
    #: Last time a detection matched it (re-observed present).
    seen_at: float
    #: Placement uncertainty u = r_loc + r_perc of the best sighting, m (the O⁺ terms that
    #: do not depend on the robot being verified).
    u_m: float = 0.0
    #: The best sighting in its frame (None: built without a frame, e.g. in a unit test).
    sighting: Sighting | None = None
    #: Where the object can still be and the frame that last sighted it, one per
    #: sighting not proven to be of one object (empty: no proof of identity possible,
    #: only the sound rules that need none; shared/geometry/fusion.py).
    members: tuple[Evidence, ...] = ()
    #: Keys of the current frame's detections this entry stands for (set when a frame
    #: matched it: the scene then uses this entry, not those detections).
    stands_for: tuple[str, ...] = ()
    #: S = footprint ⊕ u when not the best sighting's own (a merged entry).
    region_override: BaseGeometry | None = None

    @property
    def region(self) -> BaseGeometry:
        """S = footprint ⊕ u: where the object is (outer approximation)."""
        if self.region_override is not None:
            return self.region_override
        if self.sighting is not None:
            return self.sighting.region
        return inflate_polygon(self.footprint, self.u_m) if self.u_m > 0.0 else self.footprint


@dataclass
class RememberedHazard:
    region: BaseGeometry  # already inflated by the transfer radius of its observation
    observed_at: float
    seen_at: float


@dataclass(frozen=True)
class Observation:
    """One accepted scene of one camera robot, placed in the world frame."""

    t: float
    #: Observed-free floor F: labelled traversable, in frustum and range, minus occlusion
    #: shadows, current footprints and hazards, eroded by the transfer radius.
    free: BaseGeometry
    #: Static detections of the scene (dynamic ones are not remembered).
    obstacles: list[RememberedObstacle]
    hazards: list[BaseGeometry]
    #: The frame's camera robot and seq (None: no frame): moves its sighting prefix on.
    source: tuple[str, int] | None = None
    #: Floor assumed free, not observed: the team shadow (a team robot's body and up to
    #: `team_shadow_m` behind it, README "what is assumed") and the camera robot's blind
    #: zone; `WorldModel.observe` adds the gaps next to walls. It joins the observed-free
    #: layer, less every remembered or detected obstacle and hazard, and is never evidence
    #: that one is absent (red-team: a box the SVEA hid was forgotten as "re-observed absent").
    assumed: BaseGeometry = EMPTY


@dataclass
class WorldLayersNow:
    """The model read at `now`: what convert uses and the cycle record shows."""

    now: float
    observed_free: BaseGeometry
    known_free: BaseGeometry
    walls: BaseGeometry
    obstacles: list[RememberedObstacle]
    hazards: list[BaseGeometry]
    #: Oldest observation time still in memory (None: nothing observed yet).
    oldest_observation: float | None
    observations: int


@dataclass
class WorldModel:
    """Persistent layers of gate 3. `observe` feeds one scene, `layers(now)` reads."""

    settings: WorldModelSettings
    pedestrian_speed_mps: float
    site: SiteMap = field(default_factory=SiteMap)
    quad_segs: int = QUAD_SEGS

    def __post_init__(self) -> None:
        self._wall_pieces = tuple(to_shapely(p) for p in self.site.walls)
        self._walls = shapely.unary_union(list(self._wall_pieces)) if self._wall_pieces else EMPTY
        self._known = shapely.unary_union([to_shapely(p) for p in self.site.known_free]) if self.site.known_free else EMPTY
        if not self._known.is_empty and not self._walls.is_empty:
            self._known = self._known.difference(self._walls)
        shapely.prepare(self._walls)
        # Boundary within this of a wall lies against it (people do not come through).
        self._wall_side = self._walls.buffer(WALL_CONTACT_M, quad_segs=2) if not self._walls.is_empty else EMPTY
        shapely.prepare(self._wall_side)
        g = self.settings.wall_gap_m
        self._wall_band = self._walls.buffer(g, quad_segs=1) if not self._walls.is_empty and g > 0 else EMPTY
        shapely.prepare(self._wall_band)
        self._free: BaseGeometry = EMPTY
        self._free_t: float | None = None
        # The raw observations of each `bucket_s` window: the memory horizon.
        self._horizon = _Horizon(self.settings.bucket_s)
        self._obstacles: list[RememberedObstacle] = []
        self._hazards: list[RememberedHazard] = []
        self._count = 0
        # Per camera robot: the seq of its last observed frame and its epoch (see
        # `sighting_prefix`).
        self._seq_marks: dict[str, tuple[int, int]] = {}

    # -- reading ---------------------------------------------------------------------

    def sighting_prefix(self, robot_id: str, seq: int) -> str:
        """`robot/seq` for the keys of a frame's sightings (`prefix/index`), unique in this
        model. A camera agent that restarts counts its frame seq from 0 again (the sync
        gate takes a lower seq with a newer stamp), so seq alone may name a frame whose
        sightings are still remembered: the old key made the new frame's detection stand
        in for the remembered object (it vanished from the scene), and two remembered
        objects with one key made duplicate obstacle ids (red-team F5). A seq that does
        not exceed the robot's last observed one starts a new epoch, `robot/seq~epoch`;
        while seqs increase the prefix is the plain `robot/seq`, as before."""
        return _prefix(robot_id, seq, self._next_epoch(robot_id, seq))

    def _next_epoch(self, robot_id: str, seq: int) -> int:
        mark = self._seq_marks.get(robot_id)
        if mark is None:
            return 0
        last, epoch = mark
        return epoch if seq > last else epoch + 1

    @property
    def walls(self) -> BaseGeometry:
        return self._walls

    @property
    def wall_pieces(self) -> tuple[BaseGeometry, ...]:
        """The map's walls one by one (each convex enough for a shadow sweep of its hull;
        their union may be a ring whose hull is the whole room)."""
        return self._wall_pieces

    @property
    def known_free(self) -> BaseGeometry:
        return self._known

    def layers(self, now: float, *, people_until: float | None = None) -> WorldLayersNow:
        """The layers at `now`, observed-free floor eroded for people up to `people_until`
        (default `now`): the end of the last tube that may use them."""
        self._forget(now)
        return WorldLayersNow(
            now=now, observed_free=self._aged(now if people_until is None else max(now, people_until)),
            known_free=self._known, walls=self._walls,
            obstacles=list(self._obstacles), hazards=[h.region for h in self._hazards],
            oldest_observation=self._horizon.buckets[0].start if self._horizon.buckets else None,
            observations=self._count,
        )

    def _aged(self, now: float) -> BaseGeometry:
        if self._free_t is None or self._free.is_empty:
            return EMPTY
        return self._erode_from_unobserved(self._free, max(0.0, now - self._free_t))

    def _erode_from_unobserved(self, region: BaseGeometry, dt: float, *, simplify: bool = False) -> BaseGeometry:
        """People enter from anywhere not observed free, except through walls: remove
        everything within v_ped·dt of the region's boundary where it does not lie
        against a wall (a person reaching a point of the region first crossed the
        boundary within that distance of it)."""
        r = self.pedestrian_speed_mps * dt
        if r <= 0.0 or region.is_empty:
            return region
        if simplify:
            # Unions of many frames pile up vertices. A simplified boundary lies within
            # SIMPLIFY_M of the original, so eroding it SIMPLIFY_M more stays inside.
            region = shapely.simplify(region, SIMPLIFY_M, preserve_topology=True)
            r += SIMPLIFY_M
        if self._walls.is_empty:
            return erode_polygon(region, r, ERODE_QUAD_SEGS)
        edge = region.boundary.difference(self._wall_side)
        if edge.is_empty:
            return region
        # Outer approximation of the edge's dilation (coarse arcs, radius scaled so the
        # polygon circumscribes the disc), so the removal is conservative.
        q = ERODE_QUAD_SEGS
        reach = shapely.buffer(edge, r * offset_factor(q) * (1.0 + 1e-9) + 1e-9, quad_segs=q)
        return region.difference(reach)

    # -- feeding ---------------------------------------------------------------------

    def with_observation(self, obs: Observation) -> WorldModel:
        """A copy that has also observed `obs`; this model is left as it was (so a scene
        refused later in the conversion does not enter the memory)."""
        twin = copy.copy(self)
        twin._horizon = self._horizon.copy()
        twin._obstacles = list(self._obstacles)
        twin._hazards = [RememberedHazard(h.region, h.observed_at, h.seen_at) for h in self._hazards]
        twin._seq_marks = dict(self._seq_marks)
        twin.observe(obs)
        return twin

    def observe(self, obs: Observation) -> None:
        """Merge one accepted scene. Older-than-model observations are aged to the model's
        time first, so scenes of several cameras may arrive slightly out of order."""
        self._count += 1
        if obs.source is not None:
            robot_id, seq = obs.source
            self._seq_marks[robot_id] = (seq, self._next_epoch(robot_id, seq))
        t = obs.t
        # `seen`: what this frame observed free, the only evidence of absence; `free`: the
        # floor layer's new part, the assumed floor included (never over something kept or
        # detected). Assumed: the team shadow, the camera robot's blind zone, and the gaps
        # between observed floor and a wall (red-team finding: the gaps and the blind zone
        # counted as observed, so a crate against a wall or just in front of the Go2 was
        # forgotten as "re-observed absent").
        seen = obs.free
        base = obs.free if obs.assumed.is_empty else shapely.union(obs.free, obs.assumed)
        gaps = self._wall_gaps(base) if not base.is_empty else EMPTY
        raw = obs.assumed if gaps.is_empty else (gaps if obs.assumed.is_empty else shapely.union(obs.assumed, gaps))
        assumed = self._assumed_part(raw, obs)
        free = seen if assumed.is_empty else (assumed if seen.is_empty else shapely.union(seen, assumed))
        if self._free_t is None:
            self._free, self._free_t = free, t
        elif t >= self._free_t:
            carried = self._erode_from_unobserved(self._free, t - self._free_t, simplify=True)
            self._free = shapely.union(carried, free) if not free.is_empty else carried
            self._free_t = t
        else:
            late = self._erode_from_unobserved(free, self._free_t - t)
            if not late.is_empty:
                self._free = shapely.union(self._free, late)
        if not free.is_empty:
            self._horizon.add(t, free)
        self._remember_obstacles(obs, seen)
        self._remember_hazards(obs, seen)
        self._forget(t)

    def _assumed_part(self, assumed: BaseGeometry, obs: Observation) -> BaseGeometry:
        """Assumed floor less every remembered obstacle's footprint and hazard, and this
        frame's static detections and hazards: an assumption about people (nobody hides
        behind a team robot, in a gap too narrow for a person) says nothing about a static
        object or a drop-off a camera saw there."""
        if assumed.is_empty:
            return EMPTY
        kept = [o.footprint for o in self._obstacles] + [h.region for h in self._hazards]
        kept += [o.footprint for o in obs.obstacles] + list(obs.hazards)
        kept = [g for g in kept if g.intersects(assumed)]
        if kept:
            assumed = assumed.difference(kept[0] if len(kept) == 1 else shapely.union_all(kept))
        return assumed if not assumed.is_empty else EMPTY

    def _wall_gaps(self, free: BaseGeometry) -> BaseGeometry:
        """The gaps narrower than 2·`wall_gap_m` between floor and a wall (left by the
        pose-transfer erosion and the floor labels' edges): no person fits there, so the
        wall, not the gap, bounds where people come from. Points within `wall_gap_m` of
        both the floor and a wall; assumed floor, not observed (`observe`)."""
        g = self.settings.wall_gap_m
        if g <= 0.0 or self._walls.is_empty or not free.intersects(self._wall_band):
            return EMPTY
        strip = shapely.buffer(free, g, quad_segs=1).intersection(self._wall_band).difference(self._walls)
        # Only this side of a wall: pieces beyond it do not touch the observed floor.
        near = [p for p in shapely.get_parts(strip) if p.intersects(free)] if not strip.is_empty else []
        return shapely.union_all(near).difference(free) if near else EMPTY

    def _forget(self, now: float) -> None:
        horizon = self.settings.memory_horizon_s
        # A bucket is forgotten once its newest possible observation is past the horizon.
        if self._horizon.drop_until(now - horizon):
            # Observed floor the map declares known-free is not forgotten: the horizon is
            # for static objects that may have appeared since, which the map rules out
            # there; people are the erosion's business, at every age.
            recent = self._horizon.union()
            if not self._known.is_empty:
                recent = shapely.union(recent, self._known) if not recent.is_empty else self._known
            self._free = self._free.intersection(recent) if not recent.is_empty else EMPTY
            if self._free.is_empty:
                self._free_t = None
        self._obstacles = [o for o in self._obstacles if now - o.seen_at <= horizon]
        self._hazards = [h for h in self._hazards if now - h.seen_at <= horizon]

    def _remember_obstacles(self, obs: Observation, free: BaseGeometry) -> None:
        """Match this frame's static sightings to the remembered objects (fusion module
        docstring: the rules and why each is sound). A remembered object no sighting
        matched is kept unless re-observed absent."""
        tracks = list(self._obstacles)
        matched: set[int] = set()
        out: list[RememberedObstacle] = []
        if tracks and obs.obstacles:
            # Boxes holding each set (footprint box grown by more than the buffer's reach).
            grow = np.array([t.u_m for t in tracks]) * 1.1 + 1e-6
            bounds = shapely.bounds(np.array([t.footprint for t in tracks], dtype=object)) + np.outer(grow, [-1, -1, 1, 1])
        for b in obs.obstacles:
            done = None
            if tracks:
                g = b.u_m * 1.1 + 1e-6
                x0, y0, x1, y1 = b.footprint.bounds
                near = (bounds[:, 0] <= x1 + g) & (x0 - g <= bounds[:, 2]) & (bounds[:, 1] <= y1 + g) & (y0 - g <= bounds[:, 3])
                cands = [i for i in np.flatnonzero(near).tolist() if i not in matched and tracks[i].label == b.label]
                # A still camera sees the same footprint with the same uncertainty again,
                # from the same pose: the same measurement as the entry's best sighting,
                # so the same object (fusion module docstring, the one exception); it
                # adds no member.
                same = next((i for i in cands if tracks[i].region_override is None and tracks[i].u_m == b.u_m
                             and tracks[i].camera_pose == b.camera_pose
                             and tracks[i].key.split("/", 1)[0] == b.key.split("/", 1)[0]
                             and tracks[i].footprint.equals_exact(b.footprint, 0.0)), None)
                if same is not None:
                    done = same, replace(tracks[same], seen_at=b.seen_at, stands_for=(b.key,))
                else:
                    sb = b.region
                    cands = [i for i in cands if tracks[i].region.intersects(sb)]
                    done = self._match(b, sb, [(i, tracks[i]) for i in cands], self.settings.memory_horizon_s)
            if done is None:
                out.append(b)
            else:
                i, entry = done
                matched.add(i)
                out.append(entry)
        for i, old in enumerate(tracks):
            if i in matched:
                continue
            if _covered(old.footprint, free, self.settings.absent_share):
                continue  # re-observed as absent
            out.append(replace(old, stands_for=()) if old.stands_for else old)
        out.sort(key=lambda o: o.seen_at)
        self._obstacles = out[-self.settings.max_obstacles:] if self.settings.max_obstacles else []

    @staticmethod
    def _match(b: RememberedObstacle, sb: BaseGeometry, cands: list[tuple[int, RememberedObstacle]],
               window_s: float = math.inf) -> tuple[int, RememberedObstacle] | None:
        """What b does to one of the remembered objects `cands` (same class, sets meeting
        b's), or None: b is a new object. In order (fusion module docstring):
        absorb (b's set inside a kept one that is no less certain, while the members fit),
        fuse (proven the same object, frames at most `window_s` apart: keep the smaller
        uncertainty), absorb, replace (a kept set, no more certain, inside b's), merge
        (footprints within MERGE_HAUSDORFF_M: their hull, the larger uncertainty). Each
        keeps every object somewhere in a kept set, and every rule but the fusion keeps
        both sightings' evidence (`_joined`), so that a later fusion needs a proof for
        each object the entry may stand for."""
        fresh = {"seen_at": b.seen_at, "stands_for": (b.key,)}
        for i, t in cands:
            if (b.u_m >= t.u_m and t.members and b.members and len(t.members) + len(b.members) <= MAX_MEMBERS
                    and t.region.covers(sb)):
                return i, replace(t, members=_joined(t.members, b.members), **fresh)  # type: ignore[arg-type]
        if b.sighting is not None:
            for i, t in cands:
                if not t.members:
                    continue
                evs = [m.less_free(b.sighting.view) for m in t.members]
                if all(same_object(ev, b.sighting, window_s) for ev in evs):
                    # Every member's object is b's: it is in b's set and in every E.
                    where = sb
                    for ev in evs:
                        where = where.intersection(ev.region)
                    recs = [b] + [ev.record for ev in evs if isinstance(ev.record, RememberedObstacle)]
                    if t.region_override is None:
                        recs.append(t)
                    best = min(recs, key=lambda r: r.u_m)  # (b first: on a tie the newest)
                    joined = (Evidence(b.sighting, where, record=best),)
                    return i, replace(best, observed_at=min(t.observed_at, b.observed_at), members=joined,
                                      **fresh)  # type: ignore[arg-type]
        for i, t in cands:
            if t.region.covers(sb):
                return i, replace(t, members=_joined(t.members, b.members), **fresh)  # type: ignore[arg-type]
            if sb.covers(t.region) and t.u_m >= b.u_m:
                # (a more certain sighting inside b's set is not replaced: it stays an
                # entry of its own, its object may be b's, and a later proof can use it)
                return i, replace(b, observed_at=min(t.observed_at, b.observed_at),
                                  members=_joined(b.members, t.members))
        for i, t in cands:
            if t.footprint.hausdorff_distance(b.footprint) <= max(MERGE_HAUSDORFF_M, min(t.u_m, b.u_m)):
                wide = b if b.u_m >= t.u_m else t
                hull = shapely.convex_hull(shapely.union(t.footprint, b.footprint))
                region = inflate_polygon(hull, wide.u_m) if wide.u_m > 0.0 else hull
                return i, replace(wide, footprint=hull, region_override=region, sighting=None,
                                  members=_joined(t.members, b.members),
                                  observed_at=min(t.observed_at, b.observed_at), **fresh)  # type: ignore[arg-type]
        return None

    def _remember_hazards(self, obs: Observation, free: BaseGeometry) -> None:
        merged: list[RememberedHazard] = []
        fresh = [RememberedHazard(region=h, observed_at=obs.t, seen_at=obs.t) for h in obs.hazards if not h.is_empty]
        for old in self._hazards:
            hit = next((f for f in fresh if f.region.intersects(old.region)), None)
            if hit is not None:
                # Keep the union: a hazard seen from two places is the larger of the two
                # (often the same region again: then the union is the old one).
                hit.region = old.region if old.region.covers(hit.region) else shapely.union(hit.region, old.region)
                hit.observed_at = min(hit.observed_at, old.observed_at)
                continue
            if _covered(old.region, free, self.settings.absent_share):
                continue
            merged.append(old)
        merged.extend(fresh)
        merged.sort(key=lambda h: h.seen_at)
        self._hazards = merged[-self.settings.max_hazards:] if self.settings.max_hazards else []


def _prefix(robot_id: str, seq: int, epoch: int) -> str:
    return f"{robot_id}/{seq}" if epoch == 0 else f"{robot_id}/{seq}~{epoch}"


def _joined(a: tuple[Evidence, ...], b: tuple[Evidence, ...]) -> tuple[Evidence, ...]:
    """The evidence of an entry that now stands for the objects of both a and b, when no
    proof says they are one (fusion module docstring): both lists; none (never fused
    again, conservative) when either is empty or together they exceed MAX_MEMBERS."""
    if not a or not b or len(a) + len(b) > MAX_MEMBERS:
        return ()
    return a + b


def _covered(region: BaseGeometry, free: BaseGeometry, share: float) -> bool:
    if free.is_empty or region.is_empty or not free.intersects(region):
        return False
    area = region.area
    return area > 0.0 and free.intersection(region).area >= share * area


# -- building an observation --------------------------------------------------------------


def frustum_world(visible_floor_body: shapely.Polygon, cam_pose: Pose, range_m: float | None) -> BaseGeometry:
    """The floor the camera can see (body-frame polygon of the calibration) placed at the
    camera robot's pose, clipped to `range_m` from the robot."""
    if visible_floor_body.is_empty:
        return EMPTY
    ring = np.asarray(visible_floor_body.exterior.coords)[:-1]
    world = shapely.Polygon(CameraModel.body_to_world(ring, (cam_pose.x, cam_pose.y, cam_pose.theta)))
    if not world.is_valid:
        world = world.buffer(0)
    if range_m is not None:
        world = world.intersection(disc(cam_pose.x, cam_pose.y, range_m, 16))
    return world


def observed_free(
    floor_seen: BaseGeometry,
    frustum: BaseGeometry,
    *,
    eye: tuple[float, float],
    occluders: list[BaseGeometry],
    hazards: list[BaseGeometry],
    reach_m: float,
) -> BaseGeometry:
    """F = (floor labelled traversable ∩ frustum) − shadows − occluders − hazards."""
    return observed_and_assumed_free(floor_seen, frustum, eye=eye, occluders=occluders, hazards=hazards,
                                     reach_m=reach_m)[0]


def observed_and_assumed_free(
    floor_seen: BaseGeometry,
    frustum: BaseGeometry,
    *,
    eye: tuple[float, float],
    occluders: list[BaseGeometry],
    hazards: list[BaseGeometry],
    reach_m: float,
    team: list[BaseGeometry] = (),  # type: ignore[assignment]
    assumed: BaseGeometry | None = None,
) -> tuple[BaseGeometry, BaseGeometry]:
    """(F, A): F as `observed_free`, where the `team` footprints (team robots' bodies and
    detections) occlude as well, so no floor behind a team robot is observed, at any
    range; A = `assumed` (the team shadow, the camera robot's blind zone) − the other
    occluders' shadows − hazards. Only F is observed (evidence that a remembered obstacle
    is gone); the blind zone joined F before (red-team finding)."""
    if floor_seen.is_empty or frustum.is_empty:
        f: BaseGeometry = EMPTY
    elif frustum.contains(floor_seen):
        f = floor_seen
    else:
        f = floor_seen.intersection(frustum)
    cut = occlusion_shadows(occluders, eye, reach_m) + [h for h in hazards if not h.is_empty]
    if team and not f.is_empty:
        # Only the labelled floor: the team shadow comes back as A.
        team_cut = occlusion_shadows(list(team), eye, reach_m)
        f = f.difference(team_cut[0] if len(team_cut) == 1 else shapely.disjoint_subset_union_all(team_cut))
    a = assumed if assumed is not None and not assumed.is_empty else EMPTY
    if cut and not (f.is_empty and a.is_empty):
        # (Shadows overlap each other, hazards mostly do not: the disjoint-subset union
        # unions only what overlaps; the same set as unary_union.)
        shade = cut[0] if len(cut) == 1 else shapely.disjoint_subset_union_all(cut)
        f = f.difference(shade) if not f.is_empty else f
        a = a.difference(shade) if not a.is_empty else a
    return (f if not f.is_empty else EMPTY), (a if not a.is_empty else EMPTY)


@overload
def body_discs(poses: dict[str, Pose], radii: dict[str, float], margin: float, quad_segs: int = ...,
               *, union: Literal[True] = ...) -> BaseGeometry: ...
@overload
def body_discs(poses: dict[str, Pose], radii: dict[str, float], margin: float, quad_segs: int = ...,
               *, union: Literal[False]) -> list[BaseGeometry]: ...
def body_discs(poses: dict[str, Pose], radii: dict[str, float], margin: float, quad_segs: int = QUAD_SEGS,
               *, union: bool = True) -> BaseGeometry | list[BaseGeometry]:
    """Each robot's own body (plus `margin`; inscribed polygon): free of static objects now.
    Their union, or (`union=False`) the discs, for a caller that unions them anyway."""
    discs = [
        disc(p.x, p.y, radii[rid] + margin, quad_segs)
        for rid, p in poses.items() if rid in radii and math.isfinite(p.x) and math.isfinite(p.y)
    ]
    if not union:
        return discs
    return shapely.unary_union(discs) if discs else EMPTY
