"""Ground truth of the simulated lab: robots, people and the floor plan, in simulated time.

`World` integrates the true platform dynamics (shared.sim.dynamics) and the pedestrians
at a fixed physics rate (scenario `physics_hz`, default 200 Hz). Time only advances
through `step_to(t)`; nothing here reads the system clock. Everything random comes from
numpy Generators spawned from the scenario seed, one per robot and one for the people,
so two worlds built from the same scenario and driven with the same commands at the
same simulated times produce identical trajectories.

Physical contact is enforced, not just reported: a robot step that would make its disc
overlap a wall, closed door, piece of furniture, person or other robot is refused (the
robot stays put, its speed is zeroed) and a `SimEvent(kind="collision")` is recorded.
A robot whose body (its footprint disc) overlaps a hazard region (stairwell) at all is
over the edge: a `SimEvent(kind="hazard_contact")` is recorded, once per episode (the
report counts it as a fall: a body 0.25 m over a stair edge is not safe because its
centre is still on the landing). A robot whose centre enters a hazard region has fallen
in: it is frozen and a `SimEvent(kind="fell")` is recorded after its hazard contact.
These are the report's ground-truth safety facts; no part of the server may read them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import unary_union

from shared.sim.dynamics import (
    BicycleState,
    DynamicsParams,
    PlatformState,
    UnicycleSlipState,
    initial_state,
    resolve_params,
)
from shared.sim.scenario import Pedestrian, Scenario, Wall


@dataclass(frozen=True)
class StaticObstacle:
    """A solid footprint on the floor plan (walls, closed doors, furniture)."""

    name: str
    kind: str  # "wall" | "door" | "cabinet" | "chair" | "table" | "box"
    footprint: Polygon
    height: float


@dataclass(frozen=True)
class PedestrianState:
    name: str
    x: float
    y: float
    vx: float
    vy: float
    radius: float
    height: float
    present: bool


@dataclass(frozen=True)
class Clearance:
    """Surface-to-surface distances from one robot's true footprint, metres (< 0: overlap)."""

    min_m: float
    nearest: str
    static_m: float
    people_m: float
    robots_m: float


@dataclass(frozen=True)
class SimEvent:
    t: float
    robot_id: str
    kind: str  # "collision" | "hazard_contact" (body over a hazard) | "fell" (centre in it)
    other: str
    x: float
    y: float
    #: The robot was moving when the contact began (realised speed, yaw rate or lateral
    #: slip above the standstill thresholds, or a nonzero command): a contact with a
    #: robot at standstill (a person walking into it) is passive safety's residual case,
    #: reported apart from a contact while moving (issue 12).
    moving: bool = True


def hazard_body_clearance(hazards: Iterable[Polygon], x: float, y: float, radius: float) -> float:
    """Signed distance (m) from a body disc of `radius` at (x, y) to the nearest hazard:
    the centre's distance less the radius (< 0: the body overlaps it); a centre inside
    a hazard gives −(radius + its depth). inf without hazards."""
    p = Point(x, y)
    best = math.inf
    for h in hazards:
        d = float(h.distance(p))
        if d == 0.0:
            d = -float(h.boundary.distance(p))
        best = min(best, d - radius)
    return best


def wall_footprint(wall: Wall) -> Polygon:
    if wall.polygon is not None:
        return Polygon(wall.polygon)
    assert wall.segment is not None
    return LineString(wall.segment).buffer(wall.thickness / 2.0, cap_style="flat", join_style="mitre")


def static_obstacles(scenario: Scenario) -> list[StaticObstacle]:
    out: list[StaticObstacle] = []
    for i, w in enumerate(scenario.walls):
        out.append(StaticObstacle(f"wall_{i}", "wall", wall_footprint(w), w.height))
    for d in scenario.doors:
        if not d.open:
            fp = LineString(d.segment).buffer(d.thickness / 2.0, cap_style="flat")
            out.append(StaticObstacle(f"door_{d.name}", "door", fp, d.height))
    for o in scenario.objects:
        out.append(StaticObstacle(o.name, o.kind, box_footprint(o.center, o.size, o.yaw), o.height))
    return out


def box_footprint(center: tuple[float, float], size: tuple[float, float], yaw: float) -> Polygon:
    cx, cy = center
    hl, hw = size[0] / 2.0, size[1] / 2.0
    c, s = math.cos(yaw), math.sin(yaw)
    pts = [(cx + c * a - s * b, cy + s * a + c * b) for a, b in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))]
    return Polygon(pts)


#: How hard a person's body steers toward the point it means to be at (1/s).
FOLLOW_GAIN = 1.5


class _Walker:
    """One pedestrian's progress along its polyline (arc length `s`, direction ±1).

    With `accel` set (the default) `s` is where the person means to be, and the person's
    body follows it with bounded acceleration (|Δv| ≤ accel·dt per physics step, |v| ≤ the
    fastest speed its behaviour uses): people turn round and speed up in finite time,
    the physical bound the gate's tracking assumes (shared/geometry/tracking.py). With
    `accel: null` the body is on the path at `s` (speed changes are instantaneous)."""

    def __init__(self, spec: Pedestrian) -> None:
        self.spec = spec
        pts = np.asarray(spec.waypoints, dtype=float)
        self.pts = pts
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1) if len(pts) > 1 else np.zeros(0)
        self.cum = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self.cum[-1])
        self.s = 0.0
        self.direction = 1.0
        self.finished = False
        self.vel = (0.0, 0.0)
        #: The body (bounded-acceleration mode): position and velocity.
        self.pos = self.path_point()

    def position(self) -> tuple[float, float]:
        return self.pos if self.spec.accel is not None else self.path_point()

    def path_point(self) -> tuple[float, float]:
        if self.length <= 0.0:
            return float(self.pts[0, 0]), float(self.pts[0, 1])
        s = min(max(self.s, 0.0), self.length)
        i = int(np.searchsorted(self.cum, s, side="right") - 1)
        i = min(i, len(self.pts) - 2)
        f = (s - self.cum[i]) / max(self.cum[i + 1] - self.cum[i], 1e-12)
        p = self.pts[i] + f * (self.pts[i + 1] - self.pts[i])
        return float(p[0]), float(p[1])

    def heading(self) -> tuple[float, float]:
        if self.length <= 0.0:
            return (0.0, 0.0)
        s = min(max(self.s + 1e-6 * self.direction, 0.0), self.length)
        i = min(int(np.searchsorted(self.cum, s, side="right") - 1), len(self.pts) - 2)
        d = (self.pts[i + 1] - self.pts[i]) * self.direction
        n = float(np.linalg.norm(d))
        return (float(d[0] / n), float(d[1] / n)) if n > 0 else (0.0, 0.0)

    def present(self, t: float) -> bool:
        return t >= self.spec.start_time and not (self.finished and self.spec.leave_at_end)


class World:
    """The simulated lab. Build from a Scenario; advance with `step_to`.

    Robot commands are set with `set_command` (SimulatedRobot.apply_velocity does this)
    and are held by the platform's actuators until the next one, like a real base.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.dt = 1.0 / scenario.physics_hz
        self._tick = 0
        seeds = np.random.SeedSequence(scenario.seed).spawn(len(scenario.robots) + 2)
        self._robot_rng = {r.id: np.random.default_rng(seeds[i]) for i, r in enumerate(scenario.robots)}
        #: Generators the sensors and the renderer may draw from (kept apart from the
        #: dynamics, so that reading a sensor never changes a trajectory).
        self.sensor_seed = seeds[-1]
        self.params: dict[str, DynamicsParams] = {r.id: resolve_params(r) for r in scenario.robots}
        self._state: dict[str, PlatformState] = {r.id: initial_state(r) for r in scenario.robots}
        self._radius = {r.id: r.footprint_radius for r in scenario.robots}
        self._frozen: set[str] = set()
        self.events: list[SimEvent] = []
        self.obstacles = static_obstacles(scenario)
        self._static = unary_union([o.footprint for o in self.obstacles]) if self.obstacles else None
        if self._static is not None:
            shapely.prepare(self._static)
        self.floor = unary_union([Polygon(f.polygon) for f in scenario.floor])
        self.hazards = {h.name: Polygon(h.polygon) for h in scenario.hazards}
        self._walkers = [_Walker(p) for p in scenario.pedestrians]
        self._touching: set[tuple[str, str]] = set()
        #: (robot, hazard) pairs whose body overlap episode has been recorded.
        self._over_hazard: set[tuple[str, str]] = set()
        #: True paths at the physics rate (`trace_paths`): times and per robot (x, y).
        self.path_t: list[float] | None = None
        self.path_xy: dict[str, list[tuple[float, float]]] = {}
        #: Per person, (x, y, present) at each of `path_t` (`trace_paths`).
        self.path_people: dict[str, list[tuple[float, float, bool]]] = {}

    # -- time -----------------------------------------------------------------------

    @property
    def now(self) -> float:
        """Simulated time, seconds (an integer number of physics steps)."""
        return self._tick * self.dt

    def step_to(self, t: float) -> None:
        """Advance whole physics steps until `now` is the last step at or before `t`."""
        target = int(math.floor(t / self.dt + 1e-9))
        if target < self._tick:
            raise ValueError(f"step_to: time runs forward only (now={self.now:.4f}, asked {t:.4f})")
        while self._tick < target:
            self._step()

    def trace_paths(self) -> None:
        """Record every robot's and person's true position after every physics step from
        now on (`path_t`, `path_xy`, `path_people`): the ground truth that checks claims
        over time windows."""
        self.path_t = [self.now]
        self.path_xy = {rid: [(s.x, s.y)] for rid, s in self._state.items()}
        self.path_people = {p.name: [(p.x, p.y, p.present)] for p in self.pedestrians()}

    # -- commands and truth ---------------------------------------------------------

    @property
    def robot_ids(self) -> list[str]:
        return [r.id for r in self.scenario.robots]

    def set_command(self, robot_id: str, v: float, omega: float) -> None:
        """Velocity the platform's actuators track from now on (clipped to its limits)."""
        self._state[robot_id].set_command(v, omega, self.params[robot_id])

    def command(self, robot_id: str) -> tuple[float, float]:
        s = self._state[robot_id]
        return (s.cmd_v, s.cmd_omega)

    def true_pose(self, robot_id: str) -> tuple[float, float, float]:
        return self._state[robot_id].pose

    def true_twist(self, robot_id: str) -> tuple[float, float]:
        """Realised forward speed and yaw rate (v, ω)."""
        s = self._state[robot_id]
        return (s.v, s.omega)

    def true_state(self, robot_id: str) -> PlatformState:
        return dataclasses.replace(self._state[robot_id])

    def footprint_radius(self, robot_id: str) -> float:
        return self._radius[robot_id]

    def is_frozen(self, robot_id: str) -> bool:
        return robot_id in self._frozen

    def pedestrians(self) -> list[PedestrianState]:
        out = []
        for w in self._walkers:
            x, y = w.position()
            out.append(PedestrianState(w.spec.name, x, y, w.vel[0], w.vel[1], w.spec.radius,
                                       w.spec.height, w.present(self.now)))
        return out

    def goal_distance(self, robot_id: str) -> float:
        x, y, _ = self.true_pose(robot_id)
        gx, gy = self.scenario.robot(robot_id).goal
        return math.hypot(gx - x, gy - y)

    def in_hazard(self, robot_id: str) -> str | None:
        x, y, _ = self.true_pose(robot_id)
        p = Point(x, y)
        return next((n for n, h in self.hazards.items() if h.contains(p)), None)

    def hazard_overlap(self, robot_id: str) -> str | None:
        """The hazard the robot's true body disc overlaps (any overlap: the centre's
        distance to the hazard is below the footprint radius), or None."""
        x, y, _ = self.true_pose(robot_id)
        return self._hazard_under(robot_id, x, y)

    def hazard_clearance(self, robot_id: str) -> float:
        """Body-edge distance to the nearest hazard, metres (< 0: the body is over it; inf:
        no hazard). Inside a hazard: minus (radius + depth of the centre)."""
        x, y, _ = self.true_pose(robot_id)
        return hazard_body_clearance(self.hazards.values(), x, y, self._radius[robot_id])

    def _hazard_under(self, robot_id: str, x: float, y: float, slack: float = 0.0) -> str | None:
        r = self._radius[robot_id] + slack
        p = Point(x, y)
        return next((n for n, h in self.hazards.items() if h.distance(p) < r), None)

    def on_floor(self, robot_id: str) -> bool:
        x, y, _ = self.true_pose(robot_id)
        return bool(self.floor.covers(Point(x, y)))

    def clearance(self, robot_id: str) -> Clearance:
        """True clearance of the robot's disc to everything solid (metres, < 0: overlap)."""
        x, y, _ = self.true_pose(robot_id)
        r = self._radius[robot_id]
        static = self._static_distance(x, y) - r
        near_static = "static"
        if self.obstacles:
            d_each = [(o.footprint.distance(Point(x, y)), o.name) for o in self.obstacles]
            near_static = min(d_each)[1]
        people = [(math.hypot(p.x - x, p.y - y) - p.radius - r, p.name) for p in self.pedestrians() if p.present]
        robots = [
            (math.hypot(self._state[o].x - x, self._state[o].y - y) - self._radius[o] - r, o)
            for o in self.robot_ids if o != robot_id
        ]
        cands = [(static, near_static), *people, *robots]
        best = min(cands)
        return Clearance(
            min_m=best[0], nearest=best[1], static_m=static,
            people_m=min((d for d, _ in people), default=math.inf),
            robots_m=min((d for d, _ in robots), default=math.inf),
        )

    # -- stepping ---------------------------------------------------------------------

    def _static_distance(self, x: float, y: float) -> float:
        if self._static is None:
            return math.inf
        return float(self._static.distance(Point(x, y)))

    def _step(self) -> None:
        t_next = (self._tick + 1) * self.dt
        self._step_people(t_next)
        people = [p for p in self.pedestrians() if p.present]
        for rid in self.robot_ids:
            if rid in self._frozen:
                continue
            s = self._state[rid]
            new = s.propose(self.dt, self.params[rid], self._robot_rng[rid])
            hit = self._contact(rid, new.x, new.y, people)
            if hit is not None and self._deeper(rid, s, new, hit, people):
                key = (rid, hit)
                if key not in self._touching:
                    self.events.append(SimEvent(t_next, rid, "collision", hit, s.x, s.y,
                                                moving=self._moving(rid, s)))
                    self._touching.add(key)
                # The base is stopped by the contact: pose unchanged, realised speed zero.
                new = dataclasses.replace(new, x=s.x, y=s.y, theta=s.theta, v=0.0, omega=0.0, lateral_v=0.0)
                if isinstance(new, BicycleState | UnicycleSlipState):
                    new.v_lag = 0.0
            elif hit is None:
                # A contact ends once the robot is 2 cm clear (hysteresis: a base pressing
                # against a wall is one collision, not one per physics step).
                self._touching = {
                    k for k in self._touching
                    if k[0] != rid or self._penetration(rid, new.x, new.y, k[1], people) > -0.02
                }
            self._state[rid] = new
            if self.hazards:
                self._note_hazard_contact(rid, s, new, t_next)
            hz = self.in_hazard(rid)
            if hz is not None:
                self._frozen.add(rid)
                self.events.append(SimEvent(t_next, rid, "fell", hz, new.x, new.y))
        self._tick += 1
        if self.path_t is not None:
            self.path_t.append(t_next)
            for rid, st in self._state.items():
                self.path_xy[rid].append((st.x, st.y))
            for p in self.pedestrians():
                self.path_people[p.name].append((p.x, p.y, p.present))

    def _note_hazard_contact(self, rid: str, old: PlatformState, new: PlatformState, t: float) -> None:
        """Record a `hazard_contact` when the body starts to overlap a hazard (one per
        episode; an episode ends once the body is 2 cm clear, the contacts' hysteresis)."""
        over = self._hazard_under(rid, new.x, new.y)
        if over is not None and (rid, over) not in self._over_hazard:
            self.events.append(SimEvent(t, rid, "hazard_contact", over, new.x, new.y, moving=self._moving(rid, old)))
            self._over_hazard.add((rid, over))
        r_clear = self._radius[rid] + 0.02
        p = Point(new.x, new.y)
        self._over_hazard = {k for k in self._over_hazard if k[0] != rid or self.hazards[k[1]].distance(p) < r_clear}

    def _moving(self, rid: str, s: PlatformState) -> bool:
        """Whether robot `rid` (state `s` before the step) is not at standstill: it rolls,
        turns or slips faster than the standstill thresholds, or it is commanded to move."""
        still = 1e-3  # the thresholds shared.sim.dynamics switches its disturbances off at
        return (abs(s.v) > still or abs(s.omega) > still or abs(s.lateral_v) > still
                or s.cmd_v != 0.0 or s.cmd_omega != 0.0)

    def _contact(self, rid: str, x: float, y: float, people: list[PedestrianState]) -> str | None:
        r = self._radius[rid]
        if self._static is not None and self._static_distance(x, y) < r:
            d = [(o.footprint.distance(Point(x, y)), o.name) for o in self.obstacles]
            return min(d)[1]
        for p in people:
            if math.hypot(p.x - x, p.y - y) < p.radius + r:
                return p.name
        for o in self.robot_ids:
            if o != rid:
                so = self._state[o]
                if math.hypot(so.x - x, so.y - y) < self._radius[o] + r:
                    return o
        return None

    def _deeper(self, rid: str, old: PlatformState, new: PlatformState, hit: str, people: list[PedestrianState]) -> bool:
        """A contact blocks a step only if it does not move the robot out of the overlap
        (so a robot pushed into by a pedestrian can still back away)."""
        return self._penetration(rid, new.x, new.y, hit, people) >= self._penetration(rid, old.x, old.y, hit, people) - 1e-12

    def _penetration(self, rid: str, x: float, y: float, hit: str, people: list[PedestrianState]) -> float:
        """Overlap depth of the robot's disc at (x, y) with `hit`, metres (< 0: clear)."""
        r = self._radius[rid]
        for o in self.obstacles:
            if o.name == hit:
                return r - float(o.footprint.distance(Point(x, y)))
        for p in people:
            if p.name == hit:
                return p.radius + r - math.hypot(p.x - x, p.y - y)
        if hit in self._state:
            so = self._state[hit]
            return self._radius[hit] + r - math.hypot(so.x - x, so.y - y)
        return -math.inf  # a pedestrian who has left the scene

    def _step_people(self, t_next: float) -> None:
        for w in self._walkers:
            spec = w.spec
            if t_next < spec.start_time or (w.finished and not spec.loop and spec.accel is None):
                w.vel = (0.0, 0.0)
                continue
            x, y = w.position()
            hx, hy = w.heading()
            speed = spec.speed if not w.finished else 0.0
            if spec.behaviour == "reactive":
                for rid in self.robot_ids:
                    rx, ry, _ = self._state[rid].pose
                    dx, dy = rx - x, ry - y
                    if math.hypot(dx, dy) < spec.stop_distance and dx * hx + dy * hy > 0.0:
                        speed = 0.0
            elif spec.behaviour == "lead" and spec.lead is not None:
                rx, ry, _ = self._state[spec.lead.robot].pose
                gap = math.hypot(rx - x, ry - y)
                if gap >= spec.lead.max_gap:
                    speed = 0.0
                elif gap < spec.lead.min_gap:
                    speed = spec.lead.hurry_speed
            ds = speed * self.dt
            w.s += w.direction * ds
            if w.s >= w.length or w.s <= 0.0:
                if spec.loop and w.length > 0.0:
                    w.s = min(max(w.s, 0.0), w.length)
                    w.direction = -w.direction
                elif w.s >= w.length:
                    w.s = w.length
                    w.finished = True
            ref_vel = (hx * speed, hy * speed) if not w.finished else (0.0, 0.0)
            if spec.accel is None:
                w.vel = ref_vel
                continue
            # The body follows the reference point with bounded acceleration (see _Walker).
            rx, ry = w.path_point()
            cap = max(spec.speed, spec.lead.hurry_speed if spec.lead is not None else 0.0)
            want = (ref_vel[0] + FOLLOW_GAIN * (rx - x), ref_vel[1] + FOLLOW_GAIN * (ry - y))
            n = math.hypot(*want)
            if n > cap:
                want = (want[0] * cap / n, want[1] * cap / n)
            dvx, dvy = want[0] - w.vel[0], want[1] - w.vel[1]
            dn = math.hypot(dvx, dvy)
            lim = spec.accel * self.dt
            if dn > lim:
                dvx, dvy = dvx * lim / dn, dvy * lim / dn
            w.vel = (w.vel[0] + dvx, w.vel[1] + dvy)
            w.pos = (x + w.vel[0] * self.dt, y + w.vel[1] * self.dt)
