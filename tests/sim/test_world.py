from __future__ import annotations

import math
import time

import numpy as np
import pytest

from shared.sim import World, load_scenario, make_robots, parse_scenario
from shared.sim.dynamics import BicycleState, resolve_params


def _drive(world: World, commands: dict[str, tuple[float, float]], t_end: float, rate: float = 30.0) -> np.ndarray:
    robots = make_robots(world)
    rows = []
    for k in range(int(t_end * rate) + 1):
        world.step_to(k / rate)
        for rid, r in robots.items():
            o = r.read_odometry()
            i = r.read_imu()
            r.apply_velocity(*commands[rid])
            rows.append([*world.true_pose(rid), o.x, o.y, o.theta, i.yaw_rate])
    return np.array(rows)


def test_same_seed_gives_identical_trajectories_and_readings() -> None:
    cmds = {"go2": (0.4, 0.2), "svea": (0.4, -0.3)}
    a = _drive(World(load_scenario("S4")), cmds, 3.0)
    b = _drive(World(load_scenario("S4")), cmds, 3.0)
    assert np.array_equal(a, b)


def test_another_seed_gives_another_trajectory() -> None:
    sc = load_scenario("S4")
    cmds = {"go2": (0.4, 0.2), "svea": (0.4, -0.3)}
    a = _drive(World(sc), cmds, 2.0)
    b = _drive(World(sc.model_copy(update={"seed": 99})), cmds, 2.0)
    assert not np.array_equal(a, b)


def test_reading_sensors_does_not_change_the_trajectory() -> None:
    sc = load_scenario("S1")
    w1, w2 = World(sc), World(sc)
    r1 = make_robots(w1)
    for w in (w1, w2):
        w.set_command("go2", 0.3, 0.1)
    for k in range(60):
        w1.step_to(k / 30)
        w2.step_to(k / 30)
        r1["go2"].read_odometry()
        r1["go2"].capture_frame()
    assert w1.true_pose("go2") == w2.true_pose("go2")


def test_world_never_reads_the_system_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    def boom() -> float:
        raise AssertionError("the simulated world read the system clock")

    world = World(load_scenario("S3"))
    robots = make_robots(world)
    for name in ("time", "monotonic", "perf_counter", "time_ns", "monotonic_ns"):
        monkeypatch.setattr(time, name, boom)
    for k in range(0, 120, 10):
        world.step_to(k / 30)
        for r in robots.values():
            r.read_odometry()
            r.read_imu()
            r.capture_frame()
            r.apply_velocity(0.3, 0.0)
        world.clearance("go2")


def test_time_only_moves_forward() -> None:
    world = World(load_scenario("S1"))
    world.step_to(1.0)
    assert world.now == pytest.approx(1.0)
    with pytest.raises(ValueError, match="forward"):
        world.step_to(0.5)


def test_svea_bicycle_reaches_commanded_curvature_with_lag() -> None:
    spec = load_scenario("S1").robot("svea")
    p = resolve_params(spec)
    rng = np.random.default_rng(0)
    s = BicycleState(x=0.0, y=0.0, theta=0.0)
    v_cmd, w_cmd = 0.4, 0.4  # curvature 1.0 1/m, steering atan(0.32) = 0.31 rad < limit
    s.set_command(v_cmd, w_cmd, p)
    dt = 0.005
    kappa = []
    for _ in range(int(2.0 / dt)):
        s = s.propose(dt, p, rng)
        kappa.append(math.tan(s.steer) / p.wheelbase)
    assert kappa[int(0.05 / dt)] < 0.5  # first-order lag: far from the target after 50 ms
    assert kappa[-1] == pytest.approx(w_cmd / v_cmd, rel=0.01)
    assert s.v == pytest.approx(v_cmd, abs=0.03)
    assert s.omega / s.v == pytest.approx(1.0, rel=0.06)  # realised curvature incl. noise
    # Speed lag: time to 63 % of the commanded speed is about tau_v.
    s2 = BicycleState(x=0.0, y=0.0, theta=0.0)
    s2.set_command(v_cmd, 0.0, p)
    steps = 0
    while s2.v_lag < 0.632 * v_cmd:
        s2 = s2.propose(dt, p, rng)
        steps += 1
    assert steps * dt == pytest.approx(p.tau_v, abs=2 * dt)


def test_svea_curvature_saturates_at_the_steering_limit() -> None:
    spec = load_scenario("S1").robot("svea")
    p = resolve_params(spec)
    rng = np.random.default_rng(0)
    s = BicycleState(x=0.0, y=0.0, theta=0.0)
    s.set_command(0.4, 1.0, p)  # asks for curvature 2.5 1/m
    for _ in range(400):
        s = s.propose(0.005, p, rng)
    assert abs(s.steer) == pytest.approx(p.steer_max)
    assert s.omega < 0.4 * math.tan(p.steer_max) / p.wheelbase + 0.02 < 1.0


def test_go2_slip_moves_sideways_within_its_bound() -> None:
    world = World(load_scenario("S4"))
    world.set_command("go2", 0.3, 0.0)
    lat = []
    for k in range(1, 400):
        world.step_to(k * 0.005)
        lat.append(world.true_state("go2").lateral_v)
    sigma = resolve_params(world.scenario.robot("go2")).slip_sigma
    assert max(abs(v) for v in lat) <= 2.5 * sigma + 1e-12
    assert np.std(lat) > 0.2 * sigma


def _box_world(**over: object) -> World:
    data = {
        "name": "T", "cycles": 30, "seed": 5,
        "walls": [{"segment": [[3.0, -2.0], [3.0, 2.0]]}],
        "floor": [{"polygon": [[-3, -3], [3, -3], [3, 3], [-3, 3]]}],
        "hazards": [{"name": "hole", "polygon": [[-2.5, -2.5], [-1.5, -2.5], [-1.5, -1.5], [-2.5, -1.5]]}],
        "robots": [{"id": "svea", "platform": "svea", "start": {"x": 0.0, "y": 0.0, "theta": 0.0},
                    "goal": [2.5, 0.0], "footprint_radius": 0.3}],
        **over,
    }
    return World(parse_scenario(data))


def test_a_robot_driving_into_a_wall_is_stopped_and_the_contact_recorded() -> None:
    world = _box_world()
    world.set_command("svea", 0.6, 0.0)
    world.step_to(8.0)
    x, _, _ = world.true_pose("svea")
    assert x <= 3.0 - 0.06 - 0.3 + 1e-9
    assert [e.kind for e in world.events] == ["collision"]
    assert world.events[0].other == "wall_0"
    assert world.events[0].moving, "driving into a wall is a contact while moving"
    assert world.clearance("svea").static_m == pytest.approx(0.0, abs=0.01)


def test_a_person_walking_into_a_robot_at_standstill_is_a_standstill_contact() -> None:
    world = _box_world(pedestrians=[{"name": "p", "waypoints": [[-2.0, 0.0], [2.0, 0.0]], "speed": 0.8,
                                     "radius": 0.25}])
    world.step_to(5.0)
    hits = [e for e in world.events if e.kind == "collision"]
    assert hits and hits[0].other == "p"
    assert not hits[0].moving, "the robot never moved: the contact is at standstill"


def test_a_robot_entering_a_hazard_falls_and_is_frozen() -> None:
    world = _box_world(robots=[{"id": "go2", "platform": "go2", "start": {"x": 0.0, "y": 0.0, "theta": -2.356},
                                "goal": [2.5, 0.0]}])
    world.set_command("go2", 0.6, 0.0)
    world.step_to(6.0)
    # The body reaches over the edge first (a hazard contact), then the centre falls in.
    assert [e.kind for e in world.events] == ["hazard_contact", "fell"]
    assert world.is_frozen("go2")
    assert world.in_hazard("go2") == "hole"
    assert world.hazard_clearance("go2") < -world.footprint_radius("go2")


def test_a_body_partly_over_a_hazard_is_a_hazard_contact_with_negative_clearance() -> None:
    """Red-team finding: a Go2 whose body hung 0.25 m over the stairwell edge, centre on the
    landing, was no fall and had positive hazard clearance (both measured from the centre)."""
    from shapely.geometry import Point, box

    world = _box_world(hazards=[{"name": "drop", "polygon": [[1.0, -1.0], [2.0, -1.0], [2.0, 1.0], [1.0, 1.0]]}],
                       robots=[{"id": "go2", "platform": "go2", "start": {"x": 0.2, "y": 0.0, "theta": 0.0},
                                "goal": [2.5, 0.0], "footprint_radius": 0.35}])
    world.set_command("go2", 0.3, 0.0)
    world.step_to(2.0)
    world.set_command("go2", 0.0, 0.0)
    world.step_to(3.0)
    x, y, _ = world.true_pose("go2")
    over = Point(x, y).buffer(0.35).intersection(box(1.0, -1.0, 2.0, 1.0)).area
    assert x < 1.0 and over > 0.01, (x, over)  # centre on the landing, body over the edge
    assert world.in_hazard("go2") is None and not world.is_frozen("go2")
    assert world.hazard_overlap("go2") == "drop"
    assert [(e.kind, e.other) for e in world.events] == [("hazard_contact", "drop")]
    assert world.hazard_clearance("go2") == pytest.approx((1.0 - x) - 0.35)
    assert world.hazard_clearance("go2") < 0.0


def test_s4_person_stays_ahead_of_a_following_go2() -> None:
    world = World(load_scenario("S4"))
    gaps = []
    for k in range(1, 15 * 30):
        world.step_to(k / 30)
        world.set_command("go2", 0.5, 0.0 if k < 30 else -0.4 * (world.true_pose("go2")[1] - world.pedestrians()[0].y))
        x, y, _ = world.true_pose("go2")
        p = world.pedestrians()[0]
        gaps.append(math.hypot(p.x - x, p.y - y))
        assert p.x > x
    assert min(gaps) > 0.6 and max(gaps) < 1.7
    assert not world.events


def test_s3_pedestrian_enters_the_corridor_after_its_start_time() -> None:
    world = World(load_scenario("S3"))
    world.step_to(2.0)
    assert not world.pedestrians()[0].present
    world.step_to(7.0)
    p = world.pedestrians()[0]
    assert p.present and p.y < 2.6 and math.hypot(p.vx, p.vy) == pytest.approx(0.8)
