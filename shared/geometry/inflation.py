"""Compound obstacle inflation (paper eq. 4) and sound polygon offsets.

    O⁺ = O ⊕ B(r_safe),  r_safe = r_robot + r_loc + r_perc + r_delay + r_margin (+ r_motion)

Each term comes from its physical source (units: metres, seconds, radians):

- r_robot: circumscribed radius of the robot being verified.
- r_loc = k_σ·(σ_xy(camera robot at frame time) + σ_θ(camera robot)·range): where the
  obstacle is. The camera robot's pose uncertainty enters every robot's inflation
  (DESIGN rule 5): its obstacles were placed in the world with that uncertain pose.
  `range` is the farthest footprint vertex from the camera robot (the lever arm of a
  heading error). Map obstacles are where the map says: r_loc = 0.
- r_perc = k_e·e·(1 + k_α·(1 − α)) + r_perc_base·(1 − α), with α the VLM confidence
  (None → α = 0: maximum perception uncertainty; the detection is kept) and e the
  reprojection error bound (shared.geometry.reprojection). Strictly increasing in e
  (k_e > 0) and strictly decreasing in α (when r_perc_base > 0); both lower confidence
  and higher reprojection error increase it, as the paper requires, and neither alone
  decides it. Map obstacles have α = 1, e = 0, so r_perc = 0.
- r_delay = v_max(robot)·pipeline_delay_s: an optional extra margin, 0 by default (the
  motion between sensing and execution is in the reach gate's initial set, below).
- r_margin: configured.
- r_motion (dynamic classes only) = v_ped·(t_now + T − t_observed) (DESIGN rule 2).

Noise budget (issue 12): uncertainty enters once, where it is. What places an *obstacle*
(the camera robot's pose at frame time, perception) is in O⁺; what places the *robot
being verified* is in the initial set of its tube (services/reach/decide.py
`initial_radius`): k_σ·σ of its own localisation plus the motion its inputs allow over
the largest age of its state (clock-offset bound included), and the tube propagates it.
Both use the one k_σ (`k_sigma`, 3: the settings refuse a reach gate with another); a
robot's own σ in O⁺ as well, or a delay term here, would count the same error twice
(before issue 12: 2σ + 0.2 s·v_max here and 3σ + the latency motion there).

`inflate_polygon` and `erode_polygon` are the sound offsets reused by the reach gate.
GEOS approximates each arc of a buffer by chords with vertices on the arc. It picks
round(angle / q) chords per arc (q = π / (2·quad_segs)), so one chord may span up to
1.5·q, and a chord dips inside the arc by the factor cos(1.5·q / 2) = cos(3π / (8·quad_segs)).
Offsetting by r / cos(3π / (8·quad_segs)) therefore circumscribes the true Minkowski sum
(and, for erosion, inscribes the true erosion). The 1/cos(π / (4·quad_segs)) factor that
assumes exactly q per chord is not enough for GEOS (measured: 0.957·r at quad_segs = 4).
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np
import shapely
from pydantic import BaseModel, ConfigDict, Field
from shapely.geometry.base import BaseGeometry

from contracts.pipeline import InflationTerms, Obstacle, Polygon, Pose
from shared.geometry.polygons import GeometryMemo, to_shapely

#: Default chords per quarter circle for offsets (16 per full circle).
QUAD_SEGS = 4


class InflationSettings(BaseModel):
    """Coefficients of the inflation terms (defaults documented in the module)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    k_sigma: float = Field(default=3.0, ge=0.0, description="sigmas of pose uncertainty to cover "
                           "(the one k_σ of the noise budget: reach.k_sigma must equal it)")
    k_e: float = Field(default=1.0, gt=0.0, description="weight of the reprojection error bound")
    k_alpha: float = Field(default=1.0, ge=0.0, description="growth of the reprojection term as confidence falls")
    r_perc_base: float = Field(default=0.15, ge=0.0, description="m at zero confidence, independent of geometry")
    r_margin: float = Field(default=0.05, ge=0.0)
    #: Extra margin v_max·this (s). 0: the robot's motion between sensing and execution is
    #: in the reach gate's initial set (noise budget, module docstring), not here.
    pipeline_delay_s: float = Field(default=0.0, ge=0.0)
    pedestrian_speed_mps: float = Field(default=1.5, ge=0.0)
    #: Horizon added to a dynamic obstacle's motion in the *published* O⁺. 0: O⁺ is the
    #: unsafe set now, [t_observed, t_now] (what the reasoner and the path search use);
    #: the reach gate adds the motion up to each tube step itself (StepwiseObstacles).
    horizon_s: float = Field(default=0.0, ge=0.0)
    quad_segs: int = Field(default=QUAD_SEGS, ge=1, le=64)


def offset_factor(quad_segs: int = QUAD_SEGS) -> float:
    """Radius scale that makes a GEOS buffer circumscribe the exact offset."""
    return 1.0 / math.cos(3.0 * math.pi / (8.0 * quad_segs))


def _effective(r: float, quad_segs: int) -> float:
    # The tiny additive slack absorbs floating-point rounding in GEOS.
    return r * offset_factor(quad_segs) * (1.0 + 1e-9) + 1e-9


def inflate_polygon(poly: BaseGeometry | Polygon, r: float, quad_segs: int = QUAD_SEGS) -> BaseGeometry:
    """Outer approximation of poly ⊕ B(r): contains every point within r of poly.

    A Polygon input gives a Polygon. r = 0 returns the input (never shrinks).
    """
    if r < 0.0 or not math.isfinite(r):
        raise ValueError(f"inflation radius must be finite and >= 0, got {r}")
    geom = to_shapely(poly) if isinstance(poly, Polygon) else poly
    if r == 0.0 or geom.is_empty:
        return geom
    out = shapely.buffer(geom, _effective(r, quad_segs), quad_segs=quad_segs, join_style="round")
    return _one_piece(geom, out, r, quad_segs)


def _one_piece(geom: BaseGeometry, out: BaseGeometry, r: float, quad_segs: int) -> BaseGeometry:
    """The dilation of one polygon is one polygon. GEOS can, on near-degenerate input
    (almost coincident vertices, coarse arcs), return stray extra pieces; retry with finer
    arcs, and fall back to the convex hull (a superset) if that fails too."""
    if not isinstance(geom, shapely.Polygon) or isinstance(out, shapely.Polygon):
        return out
    q = 2 * quad_segs
    again = shapely.buffer(geom, _effective(r, q), quad_segs=q, join_style="round")
    if isinstance(again, shapely.Polygon):
        return again
    return out.convex_hull


def inflate_polygons(polys: list[BaseGeometry], radii: list[float] | np.ndarray, quad_segs: int = QUAD_SEGS) -> list[BaseGeometry]:
    """`inflate_polygon` for many sets at once (one GEOS call)."""
    r = np.asarray(radii, dtype=float)
    if r.shape != (len(polys),):
        raise ValueError(f"need one radius per polygon, got {r.shape} for {len(polys)}")
    if len(polys) == 0:
        return []
    if np.any(~np.isfinite(r)) or np.any(r < 0.0):
        raise ValueError(f"inflation radii must be finite and >= 0, got {r}")
    geoms = np.array(polys, dtype=object)
    eff = r * offset_factor(quad_segs) * (1.0 + 1e-9) + 1e-9
    out = shapely.buffer(geoms, eff, quad_segs=quad_segs, join_style="round")
    return [
        _one_piece(p, g, ri, quad_segs) if ri > 0.0 else p
        for g, p, ri in zip(out.tolist(), polys, r.tolist(), strict=True)
    ]


#: Dilations of geometry objects (`inflate_polygons_memo`).
_dilations = GeometryMemo(per_geometry=8)


def inflate_polygons_memo(polys: list[BaseGeometry], radii: list[float] | np.ndarray, quad_segs: int = QUAD_SEGS,
                          keep: list[bool] | None = None) -> list[BaseGeometry]:
    """`inflate_polygons`, reusing the dilation of a geometry object by the same radius
    computed before (the same value: geometries are immutable). Obstacles that persist
    across scenes (remembered, map: `keep`) are then dilated once per robot and radius,
    not every cycle."""
    r = np.asarray(radii, dtype=float)
    if r.shape != (len(polys),):
        raise ValueError(f"need one radius per polygon, got {r.shape} for {len(polys)}")
    keys = [(ri, quad_segs) for ri in r.tolist()]
    out: list[BaseGeometry | None] = [_dilations.lookup(p, k) for p, k in zip(polys, keys, strict=True)]
    miss = [i for i, g in enumerate(out) if g is None]
    if miss:
        fresh = inflate_polygons([polys[i] for i in miss], r[miss], quad_segs)
        for i, g in zip(miss, fresh, strict=True):
            if keep is None or keep[i]:
                _dilations.put(polys[i], keys[i], g)
            out[i] = g
    return cast(list[BaseGeometry], out)


def erode_polygon(poly: BaseGeometry | Polygon, r: float, quad_segs: int = QUAD_SEGS) -> BaseGeometry:
    """Inner approximation of the erosion poly ⊖ B(r): every point of the result has the
    closed disc of radius r inside poly. May be empty or split into several parts."""
    if r < 0.0 or not math.isfinite(r):
        raise ValueError(f"erosion radius must be finite and >= 0, got {r}")
    geom = to_shapely(poly) if isinstance(poly, Polygon) else poly
    if r == 0.0 or geom.is_empty:
        return geom
    d = _effective(r, quad_segs)
    x0, y0, x1, y1 = geom.bounds
    if 2.0 * d >= min(x1 - x0, y1 - y0):
        # No disc of radius d fits in the bounding box: the erosion is empty (GEOS would
        # say so too, after building the offset curves).
        return shapely.Polygon()
    return shapely.buffer(geom, -d, quad_segs=quad_segs, join_style="round")


# -- the terms ------------------------------------------------------------------------


def perception_radius(confidence: float | None, reprojection_error_m: float, s: InflationSettings) -> float:
    """r_perc(α, e); None confidence is α = 0 (maximum uncertainty)."""
    if not math.isfinite(reprojection_error_m) or reprojection_error_m < 0.0:
        raise ValueError(f"reprojection error must be finite and >= 0, got {reprojection_error_m}")
    alpha = 0.0 if confidence is None else min(1.0, max(0.0, confidence))
    doubt = 1.0 - alpha
    return s.k_e * reprojection_error_m * (1.0 + s.k_alpha * doubt) + s.r_perc_base * doubt


def localization_radius(camera_pose: Pose | None, lever_arm_m: float, s: InflationSettings) -> float:
    """r_loc: where the obstacle is; `camera_pose` is the camera robot's pose at frame time
    (None: a map obstacle, exactly where the map says). The verified robot's own pose
    uncertainty is in its tube's initial set (noise budget, module docstring)."""
    if camera_pose is None:
        return 0.0
    return s.k_sigma * (camera_pose.sigma_xy + camera_pose.sigma_theta * max(0.0, lever_arm_m))


def delay_radius(v_max: float, s: InflationSettings) -> float:
    return abs(v_max) * s.pipeline_delay_s


def motion_radius(dynamic: bool, observed_at: float, now: float, s: InflationSettings) -> float:
    """How far a dynamic obstacle may have moved over [t_observed, t_now + T]."""
    if not dynamic:
        return 0.0
    return s.pedestrian_speed_mps * max(0.0, now + s.horizon_s - observed_at)


def inflation_terms(
    obstacle: Obstacle,
    *,
    r_robot: float,
    v_max: float,
    camera_pose: Pose | None,
    lever_arm_m: float,
    now: float,
    s: InflationSettings,
) -> InflationTerms:
    """The r_safe terms of one obstacle for one robot."""
    perception = obstacle.source == "perception"
    return InflationTerms(
        r_robot=r_robot,
        r_loc=localization_radius(camera_pose if perception else None, lever_arm_m, s),
        r_perc=perception_radius(obstacle.confidence, obstacle.reprojection_error_m, s) if perception else 0.0,
        r_delay=delay_radius(v_max, s),
        r_margin=s.r_margin,
        r_motion=motion_radius(obstacle.dynamic, obstacle.observed_at, now, s),
    )


def transfer_radius(camera_pose: Pose, lever_arm_m: float, s: InflationSettings) -> float:
    """Uncertainty of placing a camera-frame set in the world (camera robot pose only)."""
    return s.k_sigma * (camera_pose.sigma_xy + camera_pose.sigma_theta * max(0.0, lever_arm_m))
