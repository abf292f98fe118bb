from __future__ import annotations

import numpy as np
import pytest

from services.agent.robot import RobotInterface
from shared.sim import World, load_scenario, make_robots


def test_simulated_robots_implement_the_robot_interface() -> None:
    robots = make_robots(World(load_scenario("S1")))
    assert all(isinstance(r, RobotInterface) for r in robots.values())
    assert robots["go2"].platform == "go2" and robots["svea"].platform == "svea"


def test_camera_less_robot_returns_no_frames_and_camera_robot_one_per_period() -> None:
    world = World(load_scenario("S1"))
    robots = make_robots(world)
    frames = 0
    for k in range(30):  # one second at the 30 Hz cycle rate
        world.step_to(k / 30)
        assert robots["svea"].capture_frame() is None
        img = robots["go2"].capture_frame()
        if img is not None:
            frames += 1
            assert img.jpeg[:2] == b"\xff\xd8" and (img.width, img.height) == (640, 480)
            assert robots["go2"].last_frame_true_pose == world.true_pose("go2")
    assert frames == 10


# 500 s of simulated time (no wall clock): `make test` runs it with the simulations.
@pytest.mark.sim_clock
def test_odometry_reports_its_configured_sigma_and_errors_match_it() -> None:
    sc = load_scenario("S1")
    world = World(sc)
    robot = make_robots(world)["svea"]
    errs = []
    for k in range(2000):
        world.step_to(k * 0.25)
        o = robot.read_odometry()
        x, y, _ = world.true_pose("svea")
        errs.append((o.x - x, o.y - y))
    assert o.sigma_xy == sc.noise.odom_sigma_xy and o.sigma_theta == sc.noise.odom_sigma_theta
    assert np.std(np.array(errs)) == pytest.approx(sc.noise.odom_sigma_xy, rel=0.2)


def test_apply_velocity_is_clipped_to_the_platform_limits() -> None:
    world = World(load_scenario("S1"))
    robot = make_robots(world)["go2"]
    robot.apply_velocity(5.0, -9.0)
    assert world.command("go2") == (0.6, -1.0)
    robot.apply_velocity(0.0, 0.0)
    world.step_to(1.0)
    assert world.true_twist("go2")[0] == pytest.approx(0.0, abs=1e-9)
