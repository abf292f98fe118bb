"""Figures of the simulated lab, drawn from recorded runs (matplotlib, Agg, files only).

- `overlay_frames`: camera frames with the gates' sets projected into them, like the
  paper's Figs. 3 and 5: free space, VLM boxes, inflated regions O⁺, candidate path,
  the reachable tube of the camera robot's decision, the goal region and a status panel.
- `birdseye`: the floor plan with hazards, furniture, pedestrian paths, the corridor and
  O⁺ of a representative scene, tubes of approved decisions, both robots' true
  trajectories and collision markers (Fig. "Reconstructed Go2 and SVEA trajectories").
- `perception_radius`: r_perc / r_safe against confidence and reprojection error
  (Figs. "Confidence, reprojection error, and safety-radius surface" and "VLM
  confidence versus conservative safety radius").
- `risk_timeline`: cycle risk per robot with the issued decision label as coloured bands.

Only `matplotlib.figure.Figure` with the Agg canvas is used (no pyplot, no windows):
every function writes PNG files and returns their paths. Projections of world-frame
floor sets into a frame use `CameraModel.world_to_pixels` with the camera robot's pose
at frame time (`packet.frame.camera_pose`); sets are clipped in the world frame to the
half-space in front of the camera (optical depth ≥ `NEAR_M`) before projecting — depth
is affine on the floor plane, so the cut is exact and no point behind the camera is drawn.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.patches import Polygon as MplPolygon
from shapely.geometry import LineString, MultiPolygon, Point
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from shared.geometry.camera import CameraModel
from shared.sim.run import APPROVED_LABELS, NO_DECISION, SAFE_BELOW, WARNING_BELOW, Run
from shared.sim.world import box_footprint, wall_footprint

__all__ = [
    "LABEL_COLOURS",
    "birdseye",
    "overlay_frames",
    "perception_radius",
    "risk_timeline",
    "write_figures",
    "zonotope_polygon",
]

#: Nearest optical depth drawn in an overlay, metres; farthest floor distance drawn.
NEAR_M = 0.05
FAR_M = 15.0
#: An overlay shows the camera robot's decision taken within this long after the frame (s).
DECISION_WINDOW_S = 2.0

LABEL_COLOURS: dict[str, str] = {
    "PROCEED": "#2ca02c",
    "AVOID_AND_PROCEED": "#17becf",
    "TURN_LEFT": "#1f77b4",
    "TURN_RIGHT": "#9467bd",
    "WAIT": "#ff7f0e",
    "CAUTION": "#d62728",
    "HOLD": "#7f7f7f",
    "STOP": "#000000",
    NO_DECISION: "#d9d9d9",
}
ROBOT_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b")
DPI = 110


# -- shared helpers ---------------------------------------------------------------------


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI)
    return path


def zonotope_polygon(center: Sequence[float], generators: Iterable[Sequence[float]]) -> np.ndarray:
    """(K, 2) vertices, counter-clockwise, of the 2-D zonotope ⟨center, generators⟩."""
    c = np.asarray(center, dtype=float).reshape(2)
    G = np.asarray(list(generators), dtype=float).reshape(-1, 2)
    G = G[np.linalg.norm(G, axis=1) > 1e-12]
    if len(G) == 0:
        return c[None, :]
    flip = (G[:, 1] < 0) | ((G[:, 1] == 0) & (G[:, 0] < 0))
    G = np.where(flip[:, None], -G, G)
    G = G[np.argsort(np.arctan2(G[:, 1], G[:, 0]))]
    p0 = c - G.sum(axis=0)
    up = p0 + 2.0 * np.cumsum(G, axis=0)
    top = up[-1]
    down = top - 2.0 * np.cumsum(G, axis=0)[:-1]
    return np.vstack([p0[None, :], up, down])


def _tube_shape(tube: list[dict[str, Any]]) -> BaseGeometry:
    parts = []
    for s in tube or []:
        v = zonotope_polygon(s["center"], s["generators"])
        parts.append(ShapelyPolygon(v) if len(v) >= 3 else Point(v[0]).buffer(0.01))
    return unary_union(parts) if parts else ShapelyPolygon()


def _polys(x: Any) -> list[ShapelyPolygon]:
    """Polygon contract dict(s) (exterior/holes), or None → shapely polygons."""
    if x is None:
        return []
    if isinstance(x, list):
        return [p for item in x for p in _polys(item)]
    if isinstance(x, dict) and "exterior" in x:
        p = ShapelyPolygon(x["exterior"], x.get("holes") or [])
        return [p if p.is_valid else p.buffer(0)]
    return []


def _parts(g: BaseGeometry) -> list[ShapelyPolygon]:
    if g is None or g.is_empty:
        return []
    if isinstance(g, ShapelyPolygon):
        return [g]
    if isinstance(g, MultiPolygon):
        return list(g.geoms)
    return [p for p in getattr(g, "geoms", []) if isinstance(p, ShapelyPolygon)]


def _draw_poly(ax: Any, poly: ShapelyPolygon, **kw: Any) -> None:
    kw.setdefault("closed", True)
    ax.add_patch(MplPolygon(np.asarray(poly.exterior.coords), **kw))


def _camera_robot(run: Run) -> str | None:
    cam = getattr(run.settings, "camera_robot", None)
    if cam:
        return str(cam)
    return next((r.id for r in run.scenario.robots if r.camera), None)


def _robot_colour(run: Run, rid: str) -> str:
    ids = [r.id for r in run.scenario.robots]
    return ROBOT_COLOURS[ids.index(rid) % len(ROBOT_COLOURS)] if rid in ids else "k"


def _distinct_scenes(run: Run) -> list[dict[str, Any]]:
    seen: dict[int, dict[str, Any]] = {}
    for s in run.scenes:
        seen.setdefault(int(s["cycle_id"]), s)
    return list(seen.values())


# -- camera overlays --------------------------------------------------------------------


class _Projector:
    """World floor sets (z = 0) → pixel polygons for one camera pose."""

    def __init__(self, model: CameraModel, pose: tuple[float, float, float]) -> None:
        self.model = model
        self.pose = pose
        # Optical depth of a body-frame floor point (x, y, 0) is a·x + b·y + c.
        r = model.R_body_cam[:, 2]
        a, b = float(r[0]), float(r[1])
        c = -float(model.t_body_cam @ r)
        disc = Point(0.0, 0.0).buffer(FAR_M, quad_segs=32)
        n = math.hypot(a, b)
        if n < 1e-9:
            region_body = disc if c >= NEAR_M else ShapelyPolygon()
        else:
            nx, ny = a / n, b / n
            d0 = (NEAR_M - c) / n  # signed distance of the near line from the body origin
            px, py = nx * d0, ny * d0
            tx, ty = -ny, nx
            L = 4.0 * FAR_M
            half = ShapelyPolygon([(px + L * tx, py + L * ty), (px - L * tx, py - L * ty),
                                   (px - L * tx + 2 * L * nx, py - L * ty + 2 * L * ny),
                                   (px + L * tx + 2 * L * nx, py + L * ty + 2 * L * ny)])
            region_body = half.intersection(disc)
        ring = np.asarray(region_body.exterior.coords) if not region_body.is_empty else np.zeros((0, 2))
        self.region = ShapelyPolygon(CameraModel.body_to_world(ring, pose)) if len(ring) >= 3 else ShapelyPolygon()

    def _px(self, xy: np.ndarray) -> np.ndarray:
        pts = np.column_stack([xy, np.zeros(len(xy))])
        uv, _ = self.model.world_to_pixels(pts, self.pose)
        return uv

    def polygons(self, geoms: Iterable[ShapelyPolygon]) -> list[np.ndarray]:
        """Exterior rings in pixels of the visible parts of `geoms`."""
        out = []
        for g in geoms:
            if g.is_empty:
                continue
            for part in _parts(g.intersection(self.region)):
                ring = np.asarray(part.segmentize(0.05).exterior.coords)
                if len(ring) >= 3:
                    out.append(self._px(ring[:, :2]))
        return out

    def line(self, xy: Sequence[Sequence[float]]) -> list[np.ndarray]:
        if len(xy) < 2:
            return []
        clipped = LineString(xy).intersection(self.region)
        lines = [clipped] if isinstance(clipped, LineString) else list(getattr(clipped, "geoms", []))
        return [self._px(np.asarray(seg.segmentize(0.05).coords)[:, :2])
                for seg in lines if isinstance(seg, LineString) and not seg.is_empty]

    def point(self, xy: Sequence[float]) -> np.ndarray | None:
        if not self.region.contains(Point(xy)):
            return None
        return self._px(np.asarray([xy], dtype=float))[0]


def _nearest(items: Sequence[Any], t: float, key: Any) -> Any:
    return min(items, key=lambda x: abs(key(x) - t)) if items else None


def _frame_context(run: Run, stamp: float, cam: str | None) -> tuple[dict | None, dict | None, dict | None]:
    """The scene, interpretation and camera-robot decision that belong to a frame."""
    scenes = _distinct_scenes(run)
    same = [s for s in scenes if s.get("frame") and abs(float(s["frame"]["stamp"]) - stamp) < 1e-6]
    scene = same[0] if same else _nearest(scenes, stamp, lambda s: float(s["observed_at"]))
    interps = [i for i in run.interpretations if abs(float(i["stamp"]) - stamp) < 1e-6]
    interp = interps[0] if interps else _nearest(run.interpretations, stamp, lambda i: float(i["stamp"]))
    decisions = [r["decision"] for r in run.records if r.get("decision") and r["robot_id"] == cam]
    if scene is not None:
        using = [d for d in decisions if d.get("scene_cycle_id") == scene["cycle_id"]]
        decisions = using or decisions
    # Only a decision taken while this frame was current tells the frame's story.
    decisions = [d for d in decisions if -0.1 <= float(d["stamp"]) - stamp <= DECISION_WINDOW_S]
    decision = _nearest(decisions, stamp, lambda d: float(d["stamp"]))
    return scene, interp, decision


def _pick_frames(run: Run, k: int) -> list[int]:
    n = len(run.frames)
    if n <= k:
        return list(range(n))
    return sorted({int(round(i)) for i in np.linspace(0, n - 1, k)})


def overlay_frames(run: Run, out_dir: Path, max_frames: int = 4) -> list[Path]:
    """Camera frames with the gates' sets overlaid: `overlay_<scenario>_<k>.png`."""
    out_dir = Path(out_dir)
    cam = _camera_robot(run)
    calib = getattr(getattr(run.settings, "geometry", None), "camera", None)
    if cam is None or calib is None or not run.frames:
        return []
    model = CameraModel(calib)
    paths = []
    for k, idx in enumerate(_pick_frames(run, max_frames)):
        stamp, jpeg, meta = run.frames[idx]
        img = cv2.imdecode(np.frombuffer(jpeg, dtype=np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            continue
        rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        frame = (meta.get("packet") or {}).get("frame") or {}
        cp = frame.get("camera_pose") or {}
        pose = (float(cp.get("x", 0.0)), float(cp.get("y", 0.0)), float(cp.get("theta", 0.0)))
        scene, interp, decision = _frame_context(run, float(stamp), cam)
        paths.append(_overlay_one(run, out_dir / f"overlay_{run.scenario.name}_{k}.png", rgb, float(stamp),
                                  _Projector(model, pose), cam, scene, interp, decision))
    return paths


def _overlay_one(run: Run, path: Path, rgb: np.ndarray, stamp: float, proj: _Projector, cam: str,
                 scene: dict | None, interp: dict | None, decision: dict | None) -> Path:
    h, w = rgb.shape[:2]
    fig = Figure(figsize=(12.5, 5.6))
    ax = fig.add_axes((0.01, 0.03, 0.66, 0.92))
    panel = fig.add_axes((0.685, 0.03, 0.305, 0.92))
    ax.imshow(rgb, extent=(0, w, h, 0), interpolation="bilinear")
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_axis_off()
    handles: list[Any] = []
    if scene is not None:
        for ring in proj.polygons(_polys(scene.get("free_space"))):
            ax.add_patch(MplPolygon(ring, closed=True, facecolor="#3cb44b", alpha=0.28, edgecolor="#3cb44b", lw=1.0))
        handles.append(Patch(facecolor="#3cb44b", alpha=0.4, label="free space"))
        for ring in proj.polygons(_polys(scene.get("hazards"))):
            ax.add_patch(MplPolygon(ring, closed=True, facecolor="none", edgecolor="#ffe119", hatch="//", lw=1.2))
        rc = (scene.get("robots") or {}).get(cam) or {}
        for ring in proj.polygons(_polys(rc.get("corridor"))):
            ax.add_patch(MplPolygon(ring, closed=True, facecolor="none", edgecolor="#4363d8", lw=1.0, ls=":"))
        handles.append(Line2D([], [], color="#4363d8", ls=":", label=f"corridor C_safe ({cam})"))
        inflated = [p for v in (rc.get("inflated") or {}).values() for p in _polys(v)]
        for ring in proj.polygons(inflated):
            ax.add_patch(MplPolygon(ring, closed=True, facecolor="#e6194b", alpha=0.12, edgecolor="#e6194b",
                                    lw=1.6, ls="--"))
        if inflated:
            handles.append(Line2D([], [], color="#e6194b", ls="--", label="inflated O⁺"))
        goal = scene.get("goal")
        if goal:
            for ring in proj.polygons(_polys(goal.get("region"))):
                ax.add_patch(MplPolygon(ring, closed=True, facecolor="#ffd700", alpha=0.35, edgecolor="#b8860b", lw=1.5))
            handles.append(Patch(facecolor="#ffd700", alpha=0.5, label=f"goal region ({goal.get('source')})"))
        for seg in proj.line(rc.get("candidate_path") or []):
            ax.plot(seg[:, 0], seg[:, 1], color="#00e5ff", lw=2.2)
        if rc.get("candidate_path"):
            handles.append(Line2D([], [], color="#00e5ff", lw=2.2, label="candidate path"))
    if decision is not None and decision.get("tube"):
        tube = _tube_shape(decision["tube"])
        safe = decision.get("sigma") == "SAFE"
        colour = "#00bcd4" if safe else "#ff9800"
        for ring in proj.polygons(_parts(tube)):
            ax.add_patch(MplPolygon(ring, closed=True, facecolor=colour, alpha=0.25, edgecolor=colour, lw=1.4))
        handles.append(Patch(facecolor=colour, alpha=0.4, edgecolor=colour,
                             label=f"reach tube R([0,T]) ({'verified' if safe else 'rejected'})"))
    if interp is not None:
        same = abs(float(interp["stamp"]) - stamp) < 1e-6
        for o in interp.get("objects") or []:
            u0, v0, u1, v1 = o["box"]
            conf = o.get("confidence")
            ax.add_patch(MplPolygon([(u0, v0), (u1, v0), (u1, v1), (u0, v1)], closed=True, fill=False,
                                    edgecolor="#ff1744", lw=2.0, ls="-" if same else "-."))
            ax.text(u0, max(v0 - 4, 8), f"{o['label']} {'n/a' if conf is None else f'{conf:.2f}'}",
                    color="white", fontsize=8, va="bottom",
                    bbox={"facecolor": "#ff1744", "alpha": 0.8, "pad": 1.2, "lw": 0})
        if interp.get("objects"):
            handles.append(Line2D([], [], color="#ff1744", lw=2.0,
                                  label="VLM boxes" + ("" if same else f" (frame t={float(interp['stamp']):.2f}s)")))
    ax.set_title(f"{run.scenario.name} — camera frame of {cam}, t = {stamp:.2f} s", fontsize=11, loc="left")
    if handles:
        ax.legend(handles=handles, loc="lower left", fontsize=7.5, framealpha=0.85)
    _status_panel(panel, run, stamp, cam, scene, decision)
    return _save(fig, path)


def _status_panel(ax: Any, run: Run, stamp: float, cam: str, scene: dict | None, decision: dict | None) -> None:
    ax.set_axis_off()
    ax.add_patch(MplPolygon([(0, 0), (1, 0), (1, 1), (0, 1)], closed=True, transform=ax.transAxes,
                            facecolor="#f7f7f7", edgecolor="#999999"))
    lines: list[tuple[str, str, str]] = [("scenario", run.scenario.name, "k"), ("frame t", f"{stamp:.2f} s", "k")]
    if scene is not None:
        perc = [o for o in scene.get("obstacles") or [] if o.get("source") == "perception"]
        lines += [("scene", f"cycle {scene['cycle_id']}, observed {float(scene['observed_at']):.2f} s", "k"),
                  ("obstacles", f"{len(scene.get('obstacles') or [])} ({len(perc)} perceived)", "k")]
    if decision is None:
        lines += [("decision", f"none for {cam} within {DECISION_WINDOW_S:g} s", "#7f7f7f")]
    else:
        label = str(decision["label"])
        col = LABEL_COLOURS.get(label, "k")
        u = decision.get("u_safe") or {}
        cert = decision.get("certificate") or {}
        verdicts = cert.get("verdicts") or []
        risk = float(decision.get("risk", 0.0))
        state = "SAFE" if risk < SAFE_BELOW else "WARNING" if risk < WARNING_BELOW else "UNSAFE"
        clr = decision.get("clearance_m")
        lines += [
            ("robot", f"{decision['robot_id']}, cycle {decision['cycle_id']} "
                      f"(t={float(decision['stamp']):.2f} s, Δ{float(decision['stamp']) - stamp:+.2f} s)", "k"),
            ("decision", label, col),
            ("σ / verdict", f"{decision.get('sigma')} / {decision.get('verdict')}", col),
            ("reason", str(decision.get("reason", ""))[:44], "k"),
            ("proposal", str(decision.get("proposal")), "k"),
            ("risk", f"{risk:.3f} ({state})", "k"),
            ("clearance", "–" if clr is None else f"{float(clr):.2f} m", "k"),
            ("u_safe", f"v={float(u.get('v', 0.0)):.2f} m/s, ω={float(u.get('omega', 0.0)):.2f} rad/s", "k"),
            ("candidates", f"{len(cert.get('inputs') or [])} verified, {sum(v == 'SAFE' for v in verdicts)} SAFE", "k"),
        ]
        if decision.get("verified_until") is not None:
            lines.append(("valid until", f"{float(decision['verified_until']):.2f} s", "k"))
        if decision.get("sigma") == "SAFE":
            lines.append(("predicates", "R∩O⁺=∅, R⊆C_safe, η_int ✓", "#2ca02c"))
        elif cert.get("reason"):
            lines.append(("failed", str(cert.get("reason"))[:44], "#d62728"))
    ax.text(0.05, 0.96, "Reachability status", fontsize=12, weight="bold", va="top", transform=ax.transAxes)
    y = 0.88
    for key, val, col in lines:
        ax.text(0.05, y, key, fontsize=8.5, color="#555555", va="top", transform=ax.transAxes)
        ax.text(0.36, y, val, fontsize=8.5, color=col, va="top", transform=ax.transAxes,
                weight="bold" if key == "decision" else "normal")
        y -= 0.058


# -- bird's-eye view --------------------------------------------------------------------


def _representative_scene(run: Run) -> dict[str, Any] | None:
    scenes = _distinct_scenes(run)
    if not scenes:
        return None
    return max(scenes, key=lambda s: (len(s.get("obstacles") or []), float(s["observed_at"])))


def _world_layers(ax: Any, scene: dict[str, Any], plan: BaseGeometry) -> list[Any]:
    """The gate's world model in that scene (DESIGN rule 7): map known-free floor,
    observed-free floor (aged), unobserved space (everything else), remembered obstacles."""
    world = scene["world"]
    known = unary_union(_polys(world.get("known_free"))) if world.get("known_free") else ShapelyPolygon()
    seen = unary_union(_polys(world.get("observed_free"))) if world.get("observed_free") else ShapelyPolygon()
    for poly in _parts(plan.difference(unary_union([known, seen]))):
        _draw_poly(ax, poly, facecolor="#9e9e9e", alpha=0.35, edgecolor="none", hatch="..")
    for poly in _parts(known):
        _draw_poly(ax, poly, facecolor="#90caf9", alpha=0.35, edgecolor="#1e88e5", lw=0.6)
    for poly in _parts(seen):
        _draw_poly(ax, poly, facecolor="#81c784", alpha=0.55, edgecolor="#2e7d32", lw=0.8)
    remembered = set(world.get("remembered_obstacles") or [])
    for o in scene.get("obstacles") or []:
        if o.get("obstacle_id") in remembered:
            for poly in _polys(o.get("footprint")):
                _draw_poly(ax, poly, facecolor="none", edgecolor="#6a1b9a", lw=1.6)
    out: list[Any] = [
        Patch(facecolor="#9e9e9e", alpha=0.35, hatch="..", label="unobserved (never free)"),
        Patch(facecolor="#90caf9", alpha=0.35, edgecolor="#1e88e5", label="map known-free"),
        Patch(facecolor="#81c784", alpha=0.55, edgecolor="#2e7d32", label="observed-free (aged)"),
    ]
    if remembered:
        out.append(Patch(facecolor="none", edgecolor="#6a1b9a", lw=1.6, label="remembered obstacle (out of view)"))
    return out


def birdseye(run: Run, out_dir: Path, tubes_per_robot: int = 30) -> list[Path]:
    """Floor plan, sets of a representative scene, tubes and true trajectories:
    `birdseye_<scenario>.png`."""
    sc = run.scenario
    # The view is the floor plan (and wherever a robot went): inflated sets reaching past
    # the walls are clipped by the axes, not allowed to shrink the room.
    plan = unary_union([ShapelyPolygon(f.polygon) for f in sc.floor] + [wall_footprint(w) for w in sc.walls])
    xs = [plan.bounds[0], plan.bounds[2]] + [r.goal[0] for r in sc.robots]
    ys = [plan.bounds[1], plan.bounds[3]] + [r.goal[1] for r in sc.robots]
    for traj in run.trajectories.values():
        if traj:
            a = np.asarray(traj, dtype=float)
            xs += [float(a[:, 1].min()), float(a[:, 1].max())]
            ys += [float(a[:, 2].min()), float(a[:, 2].max())]
    vx0, vx1, vy0, vy1 = min(xs) - 0.4, max(xs) + 0.4, min(ys) - 0.4, max(ys) + 0.4
    aspect = (vy1 - vy0) / max(vx1 - vx0, 1e-6)
    ax_w = 8.5 if aspect <= 7.0 / 8.5 else 7.0 / aspect
    ax_h = max(2.2, ax_w * aspect)
    left, bottom, top, legend_w = 0.75, 0.6, 0.75, 3.4
    fig_w, fig_h = left + ax_w + 0.2 + legend_w, bottom + ax_h + top
    fig = Figure(figsize=(fig_w, fig_h))
    ax = fig.add_axes((left / fig_w, bottom / fig_h, ax_w / fig_w, ax_h / fig_h))
    handles: list[Any] = []
    for f in sc.floor:
        _draw_poly(ax, ShapelyPolygon(f.polygon), facecolor="#eef2f7", edgecolor="#c8d0da", lw=0.6)
    for hz in sc.hazards:
        _draw_poly(ax, ShapelyPolygon(hz.polygon), facecolor="#fde0c5", edgecolor="#d35400", hatch="///", lw=1.0)
    if sc.hazards:
        handles.append(Patch(facecolor="#fde0c5", edgecolor="#d35400", hatch="///", label="hazard (non-traversable)"))
    for wl in sc.walls:
        _draw_poly(ax, wall_footprint(wl), facecolor="#444444", edgecolor="#222222", lw=0.4)
    for d in sc.doors:
        (x0, y0), (x1, y1) = d.segment
        ax.plot([x0, x1], [y0, y1], color="#2ca02c" if d.open else "#8b4513", lw=4 if d.goal else 2.5,
                solid_capstyle="butt")
    for o in sc.objects:
        _draw_poly(ax, box_footprint(o.center, o.size, o.yaw), facecolor="#b59b7c", edgecolor="#6b4f2f", lw=0.8)
        ax.text(o.center[0], o.center[1], o.kind, fontsize=6.5, ha="center", va="center", color="#3b2a17")
    if sc.objects:
        handles.append(Patch(facecolor="#b59b7c", edgecolor="#6b4f2f", label="furniture (truth)"))
    for p in sc.pedestrians:
        wp = np.asarray(p.waypoints, dtype=float)
        ax.plot(wp[:, 0], wp[:, 1], color="#c2185b", ls="--", lw=1.2)
        ax.plot(wp[0, 0], wp[0, 1], marker="^", color="#c2185b", ms=7)
        ax.text(wp[0, 0] + 0.08, wp[0, 1] + 0.08, f"{p.name} (t≥{p.start_time:g}s)", fontsize=7, color="#c2185b")
    if sc.pedestrians:
        handles.append(Line2D([], [], color="#c2185b", ls="--", marker="^", label="pedestrian path"))

    scene = _representative_scene(run)
    cam = _camera_robot(run)
    if scene is not None and scene.get("world"):
        handles += _world_layers(ax, scene, plan)
    if scene is not None:
        rc: dict[str, Any] = (scene.get("robots") or {}).get(cam) or next(iter((scene.get("robots") or {}).values()), {})
        for poly in _polys(rc.get("corridor")):
            _draw_poly(ax, poly, facecolor="#4363d8", alpha=0.08, edgecolor="#4363d8", lw=1.0, ls=":")
            for hole in poly.interiors:
                ax.plot(*np.asarray(hole.coords).T, color="#4363d8", lw=0.8, ls=":")
        handles.append(Patch(facecolor="#4363d8", alpha=0.2, edgecolor="#4363d8", ls=":",
                             label=f"corridor of {rc.get('robot_id', cam)} (scene {scene['cycle_id']})"))
        for poly in [p for v in (rc.get("inflated") or {}).values() for p in _polys(v)]:
            _draw_poly(ax, poly, facecolor="#e6194b", alpha=0.10, edgecolor="#e6194b", lw=1.2, ls="--")
        for o in scene.get("obstacles") or []:
            for poly in _polys(o.get("footprint")):
                _draw_poly(ax, poly, facecolor="#e6194b", alpha=0.55, edgecolor="#8b0000", lw=0.8)
        if scene.get("obstacles"):
            handles.append(Patch(facecolor="#e6194b", alpha=0.3, edgecolor="#e6194b", ls="--",
                                 label="obstacles O and O⁺"))
        goal = scene.get("goal")
        if goal:
            for poly in _polys(goal.get("region")):
                _draw_poly(ax, poly, facecolor="#ffd700", alpha=0.5, edgecolor="#b8860b", lw=1.0)
            handles.append(Patch(facecolor="#ffd700", alpha=0.6, edgecolor="#b8860b", label="goal region"))
        path = np.asarray(rc.get("candidate_path") or [], dtype=float).reshape(-1, 2)
        if len(path) > 1:
            ax.plot(path[:, 0], path[:, 1], color="#00acc1", lw=1.4, ls="-.")
            handles.append(Line2D([], [], color="#00acc1", lw=1.4, ls="-.", label="candidate path (that scene)"))

    for r in sc.robots:
        rid = r.id
        col = _robot_colour(run, rid)
        approved = [rec["decision"] for rec in run.records
                    if rec["robot_id"] == rid and rec.get("decision") and rec["decision"].get("sigma") == "SAFE"
                    and rec["decision"].get("tube")]
        step = max(1, math.ceil(len(approved) / max(1, tubes_per_robot)))
        for d in approved[::step]:
            for part in _parts(_tube_shape(d["tube"])):
                ax.plot(*np.asarray(part.exterior.coords).T, color=col, lw=0.5, alpha=0.55)
        path_xy = np.asarray(run.trajectories.get(rid) or [], dtype=float).reshape(-1, 4)
        if len(path_xy):
            ax.plot(path_xy[:, 1], path_xy[:, 2], color=col, lw=2.0)
            ax.plot(path_xy[0, 1], path_xy[0, 2], marker="o", color=col, ms=8, mec="k")
            ax.plot(path_xy[-1, 1], path_xy[-1, 2], marker="s", color=col, ms=7, mec="k")
            ax.add_patch(MplPolygon(np.asarray(Point(path_xy[-1, 1], path_xy[-1, 2]).buffer(r.footprint_radius).exterior.coords),
                                    closed=True, fill=False, edgecolor=col, lw=0.8, ls="-"))
        else:
            ax.plot(r.start.x, r.start.y, marker="o", color=col, ms=8, mec="k")
        ax.plot(r.goal[0], r.goal[1], marker="*", color=col, ms=15, mec="k")
        reached = run.goal_reached.get(rid)
        handles.append(Line2D([], [], color=col, lw=2.0, marker="o",
                              label=f"{rid} true path ({f'goal at {reached:.1f}s' if reached is not None else 'goal not reached'})"))
        if approved:
            handles.append(Line2D([], [], color=col, lw=0.6, alpha=0.7, label=f"{rid} verified tubes (every {step})"))
    events = [e for e in run.sim_events if e.get("kind") in ("collision", "hazard_contact", "fell")]
    for e in events:
        ax.plot(e["x"], e["y"], marker="X", color="#d62728", ms=13, mec="k")
        ax.annotate(f"{e['kind']} {e['robot_id']}↔{e['other']} t={float(e['t']):.1f}s", (e["x"], e["y"]),
                    xytext=(8, 8), textcoords="offset points", fontsize=7, color="#d62728",
                    bbox={"facecolor": "white", "alpha": 0.8, "lw": 0, "pad": 1})
    if events:
        handles.append(Line2D([], [], ls="", marker="X", color="#d62728", mec="k", ms=10, label="collision / fall"))
    handles += [Line2D([], [], ls="", marker="o", color="grey", mec="k", label="start"),
                Line2D([], [], ls="", marker="s", color="grey", mec="k", label="end"),
                Line2D([], [], ls="", marker="*", color="grey", mec="k", ms=12, label="goal")]
    ax.set_xlim(vx0, vx1)
    ax.set_ylim(vy0, vy1)
    ax.set_aspect("equal", adjustable="datalim" if ax_h > ax_w * aspect + 1e-6 else "box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, lw=0.3, alpha=0.5)
    first = textwrap.shorten(sc.description.strip().split(". ")[0].rstrip("."), 95, placeholder=" …")
    fig.text(left / fig_w, 1.0 - 0.2 / fig_h, f"{sc.name} — bird's-eye view: true trajectories, verified tubes, "
             f"sets of scene {scene['cycle_id'] if scene else '–'}", fontsize=10, va="top")
    fig.text(left / fig_w, 1.0 - 0.45 / fig_h, first, fontsize=8, color="#555555", va="top")
    fig.legend(handles=handles, loc="center left", bbox_to_anchor=((left + ax_w + 0.25) / fig_w, 0.5),
               fontsize=7.5, frameon=True)
    return [_save(fig, Path(out_dir) / f"birdseye_{sc.name}.png")]


# -- perception / radius ------------------------------------------------------------------


def _perception_samples(runs: Sequence[Run]) -> list[dict[str, Any]]:
    rows = []
    for run in runs:
        cam = _camera_robot(run)
        for s in _distinct_scenes(run):
            robots = s.get("robots") or {}
            rc = robots.get(cam) or next(iter(robots.values()), None)
            if rc is None:
                continue
            for o in s.get("obstacles") or []:
                if o.get("source") != "perception":
                    continue
                t = (rc.get("terms") or {}).get(o["obstacle_id"])
                if t is None:
                    continue
                r_safe = sum(float(t.get(k, 0.0)) for k in ("r_robot", "r_loc", "r_perc", "r_delay", "r_margin", "r_motion"))
                rows.append({"label": o.get("label"), "confidence": o.get("confidence"),
                             "reproj": float(o.get("reprojection_error_m") or 0.0), "range": o.get("range_m"),
                             "r_perc": float(t.get("r_perc", 0.0)), "r_safe": r_safe, "scenario": run.scenario.name})
    return rows


NONE_X = -0.12


def perception_radius(runs: Sequence[Run], out_dir: Path) -> list[Path]:
    """r_perc vs confidence (coloured by reprojection error), reprojection error vs range,
    r_safe vs confidence with binned mean ± sd: `perception_radius.png`."""
    rows = _perception_samples(runs)
    fig = Figure(figsize=(15.0, 4.6))
    axes = [fig.add_axes((x, 0.13, 0.235, 0.74)) for x in (0.055, 0.395, 0.73)]
    if not rows:
        for ax in axes:
            ax.text(0.5, 0.5, "no perception obstacles recorded", ha="center", va="center", transform=ax.transAxes)
            ax.set_axis_off()
        return [_save(fig, Path(out_dir) / "perception_radius.png")]
    rng = np.random.default_rng(0)
    conf = np.array([NONE_X if r["confidence"] is None else float(r["confidence"]) for r in rows])
    jitter = np.where(np.array([r["confidence"] is None for r in rows]), rng.uniform(-0.03, 0.03, len(rows)), 0.0)
    reproj = np.array([r["reproj"] for r in rows])
    r_perc = np.array([r["r_perc"] for r in rows])
    r_safe = np.array([r["r_safe"] for r in rows])
    classes = sorted({str(r["label"]) for r in rows})
    cls_col = {c: ROBOT_COLOURS[i % len(ROBOT_COLOURS)] for i, c in enumerate(classes)}

    ax = axes[0]
    sc = ax.scatter(conf + jitter, r_perc, c=reproj, cmap="viridis", s=14, alpha=0.8, edgecolors="none")
    cax = fig.add_axes((0.29, 0.13, 0.008, 0.74))
    fig.colorbar(sc, cax=cax, label="reprojection error (m)")
    ax.set_xlabel("VLM confidence α")
    ax.set_ylabel("r_perc (m)")
    ax.set_title("perception term vs confidence", fontsize=10)

    ax = axes[1]
    has_range = [i for i, r in enumerate(rows) if r["range"] is not None]
    for c in classes:
        idx = [i for i in has_range if rows[i]["label"] == c]
        ax.scatter([rows[i]["range"] for i in idx], reproj[idx], s=14, alpha=0.8, color=cls_col[c], label=f"{c} ({len(idx)})")
    ax.set_xlabel("range (m)")
    ax.set_ylabel("reprojection error (m)")
    ax.set_title("ground-plane reprojection error vs range", fontsize=10)
    ax.legend(fontsize=7.5, loc="upper left")
    ax.grid(True, lw=0.3, alpha=0.5)

    ax = axes[2]
    for c in classes:
        idx = [i for i, r in enumerate(rows) if r["label"] == c]
        ax.scatter(conf[idx] + jitter[idx], r_safe[idx], s=12, alpha=0.45, color=cls_col[c], label=c)
    known = conf >= 0
    if known.any():
        edges = np.linspace(0.0, 1.0, 11)
        mids, means, sds = [], [], []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            sel = known & (conf >= lo) & ((conf < hi) | (hi == 1.0) & (conf <= hi))
            if sel.sum() >= 1:
                mids.append(float(conf[sel].mean()))
                means.append(float(r_safe[sel].mean()))
                sds.append(float(r_safe[sel].std(ddof=1)) if sel.sum() > 1 else 0.0)
        ax.errorbar(mids, means, yerr=sds, color="k", ls="none", elinewidth=1.2, capsize=3, marker="o", ms=4,
                    label="mean ± sd per 0.1 of α")
    unknown = ~known
    if unknown.any():
        ax.errorbar([NONE_X], [float(r_safe[unknown].mean())],
                    yerr=[float(r_safe[unknown].std(ddof=1)) if unknown.sum() > 1 else 0.0],
                    color="k", ls="none", elinewidth=1.2, capsize=3, marker="D", ms=4)
    ax.set_xlabel("VLM confidence α")
    ax.set_ylabel("r_safe (m), camera robot")
    ax.set_title("conservative safety radius vs confidence", fontsize=10)
    ax.legend(fontsize=7.5, loc="best")
    for ax in (axes[0], axes[2]):
        ax.set_xlim(NONE_X - 0.08, 1.03)
        ticks = [NONE_X, 0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
        ax.set_xticks(ticks, ["none", "0", "0.2", "0.4", "0.6", "0.8", "1"])
        ax.axvline(NONE_X / 2, color="#999999", lw=0.8, ls=":")
        ax.grid(True, lw=0.3, alpha=0.5)
    n_none = int(unknown.sum())
    fig.suptitle(f"Perception obstacles: {len(rows)} (one per distinct scene), {n_none} without confidence "
                 f"({', '.join(sorted({r['scenario'] for r in rows}))})", fontsize=10, x=0.05, ha="left")
    return [_save(fig, Path(out_dir) / "perception_radius.png")]


# -- risk timeline -------------------------------------------------------------------------


def risk_timeline(run: Run, out_dir: Path) -> list[Path]:
    """Cycle risk per robot over time with the decision label as bands: `timeline_<scenario>.png`."""
    robots = [r.id for r in run.scenario.robots] or sorted({r["robot_id"] for r in run.records})
    period = 1.0 / float(run.scenario.rate_hz)
    fig = Figure(figsize=(12.0, 1.2 + 2.3 * len(robots)))
    top, bottom = 0.90, 0.10
    h = (top - bottom) / max(1, len(robots))
    used: set[str] = set()
    axes: list[Any] = []
    for i, rid in enumerate(robots):
        ax = fig.add_axes((0.07, top - (i + 1) * h + 0.03, 0.78, h - 0.05), sharex=axes[0] if axes else None)
        axes.append(ax)
        recs = sorted((r for r in run.records if r["robot_id"] == rid), key=lambda r: r["cycle"])
        t = np.array([float(r["t"]) for r in recs])
        labels = [r["decision"]["label"] if r.get("decision") else NO_DECISION for r in recs]
        risk = np.array([float(r["decision"].get("risk", 0.0)) if r.get("decision") else np.nan for r in recs])
        # Bands: runs of equal label, drawn as one broken_barh per label.
        spans: dict[str, list[tuple[float, float]]] = {}
        j = 0
        while j < len(recs):
            k = j
            while k + 1 < len(recs) and labels[k + 1] == labels[j]:
                k += 1
            spans.setdefault(labels[j], []).append((t[j], (t[k] - t[j]) + period))
            j = k + 1
        for lab, sp in spans.items():
            ax.broken_barh(sp, (-0.14, 0.10), facecolors=LABEL_COLOURS.get(lab, "#bbbbbb"))
            ax.broken_barh(sp, (0.0, 1.0), facecolors=LABEL_COLOURS.get(lab, "#bbbbbb"), alpha=0.13)
            used.add(lab)
        ax.axhline(SAFE_BELOW, color="#999999", lw=0.8, ls="--")
        ax.axhline(WARNING_BELOW, color="#999999", lw=0.8, ls="--")
        ax.plot(np.append(t, t[-1] + period) if len(t) else t, np.append(risk, risk[-1]) if len(risk) else risk,
                color="k", lw=1.2, drawstyle="steps-post")
        appr = np.array([lab in APPROVED_LABELS for lab in labels])
        if appr.any():
            ax.plot(t[appr], risk[appr], ls="", marker=".", ms=2.5, color="#2ca02c")
        for e in run.sim_events:
            if e.get("robot_id") == rid and e.get("kind") in ("collision", "hazard_contact", "fell"):
                ax.axvline(float(e["t"]), color="#d62728", lw=1.5)
                ax.text(float(e["t"]), 1.02, f"{e['kind']}: {e['other']}", color="#d62728", fontsize=7, rotation=0)
        goal_t = run.goal_reached.get(rid)
        if goal_t is not None:
            ax.axvline(float(goal_t), color="#2ca02c", lw=1.2, ls=":")
        ax.set_ylim(-0.16, 1.08)
        ax.set_ylabel(f"{rid}\nrisk")
        ax.set_yticks([0, SAFE_BELOW, WARNING_BELOW, 1.0])
        ax.grid(True, axis="x", lw=0.3, alpha=0.5)
        if i < len(robots) - 1:
            ax.tick_params(labelbottom=False)
    if axes:
        axes[-1].set_xlabel("simulated time (s)")
        axes[0].set_title(f"{run.scenario.name} — cycle risk and issued decision "
                          f"(dashed: safe < {SAFE_BELOW} ≤ warning < {WARNING_BELOW} ≤ unsafe)", fontsize=10, loc="left")
    order = [lab for lab in LABEL_COLOURS if lab in used]
    fig.legend(handles=[Patch(facecolor=LABEL_COLOURS[lab], label=lab) for lab in order],
               loc="center left", bbox_to_anchor=(0.86, 0.5), fontsize=8, frameon=False)
    return [_save(fig, Path(out_dir) / f"timeline_{run.scenario.name}.png")]


# -- everything --------------------------------------------------------------------------


def write_figures(runs: Sequence[Run], out_dir: Path, *, overlays_per_run: int = 4) -> list[Path]:
    """All figures of all runs into `out_dir`; returns the written paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    for run in runs:
        paths += overlay_frames(run, out_dir, overlays_per_run)
        paths += birdseye(run, out_dir)
        paths += risk_timeline(run, out_dir)
    paths += perception_radius(runs, out_dir)
    return paths

