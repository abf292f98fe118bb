"""Fused perception uncertainty of static obstacles (issue 12): one object, its best sighting.

A static obstacle seen several times is kept with the smallest sound uncertainty among
its sightings (the world model's memory, `world_model.WorldModel`): furniture first seen
at 7 m (placement error about 1.85 m) and then at 2 m (0.3 m) keeps the 2 m set, so far
furniture shrinks as the robot approaches instead of closing the room. Dropping the far
sighting's set is sound only if both sightings are of the *same* object; otherwise the far
one may hold a second object. `same_object` therefore merges two sightings only when that
follows from what both frames saw; when unsure, both are kept (unknown never means free).

Notation. A sighting o of a frame has a footprint F_o and a placement uncertainty
u_o = r_loc + r_perc (camera pose at frame time, confidence, reprojection error: the terms
of O⁺ that do not depend on the robot being verified); its set S_o = F_o ⊕ u_o holds the
object (the inflation's claim). A frame's `FrameView` holds the camera's eye, its view V
(the camera's field of view on the floor up to the detection range, less what the map's
walls hide (their shadows grown by the eye's position error), plus the camera robot's own
disc: it stands there, so no object can; eroded by the camera pose's error), every detection's set and each set's shadow from the eye
(grown by the eye's position error).

Assumptions (those the world model already makes; README, "World model"):
  (A1) static objects do not move while remembered;
  (A2) detection is complete in view: an object with a part inside a frame's V that no
       other object hides is detected, with a set that holds it (the same assumption that
       lets observed-free floor count as free, here up to `WorldModelSettings.
       detection_range_m`: the floor range the calibration can measure plus a margin,
       since an object past that range is still seen and placed along its rays);
  (A3) no static object is put down in view within the memory horizon (the assumption
       that lets observed-free floor stay free of static objects for that long), here also
       where a frame's view was hidden behind another static object. The proof below
       needs the new sighting's object X to have stood where it stands at frame A's time;
       a box put down behind a cabinet (as seen from A) after A would break it. So the
       two frames of a proof are at most `memory_horizon_s` apart (`same_object`'s
       `window_s`), and an older last sighting is never used for a proof.

`same_object(track, b)`, track = the sightings of one object so far, its evidence set E
(the intersection of its sightings' sets, less floor later observed free outside every
detection's set: where its object Y can still be), its last sighting a in frame A; b the
new sighting (object X ⊆ S_b) in frame B, at most the memory horizon after A (A3).
Conditions:
  (b1) in A no detection but a has a set meeting S_b;   (b2) in B none but b meets E;
  (c1) S_b ⊆ V_A and S_b meets no shadow of A's other detections;
  (c2) E ⊆ V_B and E meets no shadow of B's other detections;
  (d) the segment between A's and B's eyes misses conv(E ∪ S_b) (by more than the
      eyes' position errors);
  (e) E meets S_b.
Proof that X = Y. Suppose not. In A, X is in view and hidden by no other detection (c1),
so by (A2) either A detected it, with a set meeting S_b, which by (b1) is a, so X = Y; or
X is wholly behind Y as seen from A. Likewise in B (c2, b2): Y is wholly behind X as seen
from B. By (d) a line ℓ separates both eyes from conv(E ∪ S_b) ⊇ X ∪ Y; let f be a linear
function, negative at the eyes and positive beyond ℓ. Along a ray from an eye into the
far side f increases, so "x behind y from A" gives f(y) < f(x): every point of X has a
point of Y with smaller f, so min f(Y) < min f(X); from B, min f(X) < min f(Y). A
contradiction: X = Y. Then the object is in S_a ∩ S_b, and keeping either set alone is
sound; the smaller one is kept.

What is kept without a proof, still sound: a new sighting whose set lies inside a kept
one adds nothing to where objects may be (`absorb`), a kept one no more certain inside a
new one is replaced by it, and two sightings of one class whose footprints are within max(`MERGE_HAUSDORFF_M`,
the smaller uncertainty) of each other (the jitter of one object between frames, or two
neighbours) become one entry over the hull of both footprints with the larger
uncertainty, covering both objects, whichever they are. Such an entry keeps the evidence
of each of its (up to `MAX_MEMBERS`) sightings and is fused with a new sighting only if
the proof holds for every one of them (then they are all the new sighting's object).
Everything else is a new entry.

The evidence is what keeps a later fusion sound: an entry may stand for several objects
once a rule without a proof put a second sighting into it, and a fusion drops every set
but the best one. So each unproven rule keeps the evidence of *both* sightings (absorb:
the kept entry's members plus the new sighting's; replace: the new sighting's plus the
replaced entry's; merge: both), and a fusion needs the proof for every member; past
`MAX_MEMBERS`, or when either side has no evidence (a member set lost before), the entry
keeps none and is never fused again (it keeps its set: conservative, never smaller). One
exception, a still camera: a new sighting from the same camera robot at the same camera
pose with the same footprint and uncertainty as the entry's best sighting is the same
measurement of the same floor contact (two static objects do not stand in one place, A1
and A3), so it is that sighting's object and adds no member.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from shared.geometry.inflation import QUAD_SEGS, erode_polygon, inflate_polygons
from shared.geometry.occlusion import occlusion_shadows
from shared.geometry.polygons import polygons_of

EMPTY = shapely.Polygon()
#: Footprints of one class this close (Hausdorff distance, m) merge into their hull when
#: no other rule applies: the jitter of one object between frames, not two objects.
MERGE_HAUSDORFF_M = 0.15
#: An entry merged from more sightings than this is never fused (the proof per member
#: would cost too much; the entry still covers every one of them).
MAX_MEMBERS = 4


@dataclass(frozen=True, eq=False)
class FrameView:
    """What one frame could see (module docstring): the basis of `same_object`.

    `footprints`/`uncertainty` list every detection of the frame (static and dynamic,
    known furniture, team robots' bodies with 0), so that "no other detection" and "no
    other shadow" mean all of them. The sets, shadows and the strict observed-free floor
    are computed when first asked for (a still camera's repeated frame never needs them).
    """

    t: float
    eye: tuple[float, float]
    #: The camera's field of view on the floor up to the detection range (world frame).
    wedge: BaseGeometry
    blind: BaseGeometry
    footprints: tuple[BaseGeometry, ...]
    uncertainty: tuple[float, ...]
    #: The frame's observed-free floor F (world_model.observed_free).
    free: BaseGeometry
    reach_m: float
    #: How far the true eye may be from `eye` (camera pose error, k_σ·(σ_xy + σ_θ·mount)):
    #: the shadows are those of the sets grown by it, which hold the shadows of the sets
    #: from any eye that near (a segment from such an eye to a point passes within this of
    #: the segment from `eye`), and the eye test (d) keeps this far from the hull.
    eye_error_m: float = 0.0
    #: How far the true view may be from the estimated one (k_σ·(σ_xy + σ_θ·reach)): V is
    #: eroded by it.
    view_error_m: float = 0.0
    #: The site map's walls: nothing behind one (as seen from the eye) is in view. One
    #: polygon per wall as the map lists them (convex pieces: the hull of a room's walls
    #: joined into one ring would be the whole room), or their union.
    walls: BaseGeometry | tuple[BaseGeometry, ...] = EMPTY
    quad_segs: int = QUAD_SEGS

    @cached_property
    def view(self) -> BaseGeometry:
        """V: the wedge less what walls hide, plus the robot's disc (`blind`), less the view error."""
        v = self.wedge
        pieces = list(self.walls) if isinstance(self.walls, tuple) else polygons_of(self.walls)
        hulls = [p.convex_hull for p in pieces if not p.is_empty and v.intersects(p)]
        if hulls:
            # A wall part's hull hides at least what the part hides (convex footprints
            # for the shadow sweep), grown by the eye error like the detections' sets: the
            # true eye's shadow reaches past the estimated one's far behind a near corner
            # (red-team finding: two objects, the one the wall hid taken for the other).
            if self.eye_error_m > 0.0:
                hulls = inflate_polygons(hulls, [self.eye_error_m] * len(hulls), self.quad_segs)
            v = v.difference(shapely.union_all(occlusion_shadows(hulls, self.eye, self.reach_m)))
        if not self.blind.is_empty:
            v = shapely.union(v, self.blind)
        if self.view_error_m > 0.0:
            v = erode_polygon(v, self.view_error_m, self.quad_segs)
        shapely.prepare(v)
        return v

    @cached_property
    def sets(self) -> np.ndarray:
        """S_o = F_o ⊕ u_o of every detection (outer approximations)."""
        return np.array(inflate_polygons(list(self.footprints), list(self.uncertainty), self.quad_segs), dtype=object)

    @cached_property
    def shadows(self) -> np.ndarray:
        """Each set swept away from the eye (the set included)."""
        grown = inflate_polygons(list(self.sets), [self.eye_error_m] * len(self.sets), self.quad_segs)
        return np.array(occlusion_shadows(grown, self.eye, self.reach_m), dtype=object)

    @cached_property
    def strict_free(self) -> BaseGeometry:
        """F outside every detection's shadow (sets included): floor this frame saw free
        whatever the placement error of its detections. No static object stands there."""
        if self.free.is_empty or not len(self.shadows):
            return self.free
        return self.free.difference(shapely.disjoint_subset_union_all(list(self.shadows)))

    def others(self, index: int) -> np.ndarray:
        return np.array([i for i in range(len(self.footprints)) if i != index], dtype=int)


@dataclass(frozen=True, eq=False)
class Sighting:
    """One static detection: its frame, its index there, its uncertainty."""

    key: str
    view: FrameView
    index: int

    @property
    def region(self) -> BaseGeometry:
        region: BaseGeometry = self.view.sets[self.index]
        return region

    @property
    def u_m(self) -> float:
        return self.view.uncertainty[self.index]


@dataclass(frozen=True, eq=False)
class Evidence:
    """Where a remembered object can still be (E), and the frame that last sighted it.
    An entry holds one Evidence per sighting not proven to be of the same object as the
    others (`world_model.RememberedObstacle.members`)."""

    last: Sighting
    #: E; None: the last sighting's own set (a first sighting).
    where: BaseGeometry | None = None
    #: The sighting's record (a `world_model.RememberedObstacle`), to stand for the
    #: object once every member is proven to be it.
    record: object = None

    @property
    def region(self) -> BaseGeometry:
        return self.last.region if self.where is None else self.where

    def less_free(self, view: FrameView) -> Evidence:
        """E without `view`'s strict observed-free floor (A1, A2)."""
        if view is self.last.view:
            return self
        e, sf = self.region, view.strict_free
        if sf.is_empty or not e.intersects(sf):
            return self
        return Evidence(self.last, e.difference(sf), self.record)


def same_object(ev: Evidence, b: Sighting, window_s: float = math.inf) -> bool:
    """Conditions (b1)–(e) of the module docstring: the last sighting's object and b's are
    one object. False when any condition fails, either frame is unknown, or the frames are
    more than `window_s` apart (A3: the world model passes its memory horizon)."""
    if ev.region.is_empty:
        return False
    va, vb = ev.last.view, b.view
    if not abs(vb.t - va.t) <= window_s:  # (A3)
        return False
    s_b, e = b.region, ev.region
    if not e.intersects(s_b):  # (e)
        return False
    oa, ob = va.others(ev.last.index), vb.others(b.index)
    if len(oa) and shapely.intersects(va.sets[oa], s_b).any():  # (b1)
        return False
    if len(ob) and shapely.intersects(vb.sets[ob], e).any():  # (b2)
        return False
    if not va.view.covers(s_b) or (len(oa) and shapely.intersects(va.shadows[oa], s_b).any()):  # (c1)
        return False
    if not vb.view.covers(e) or (len(ob) and shapely.intersects(vb.shadows[ob], e).any()):  # (c2)
        return False
    hull = shapely.convex_hull(shapely.union(e, s_b))
    seg = shapely.Point(va.eye) if va.eye == vb.eye else shapely.LineString([va.eye, vb.eye])
    return bool(hull.distance(seg) > va.eye_error_m + vb.eye_error_m)  # (d), for the true eyes
