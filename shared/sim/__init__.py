"""The simulated lab: scenario files, true world dynamics, simulated robots, cameras.

It replaces the lab, not the server: the real services run unchanged against it (the
runner drives them over the in-memory bus in simulated time). Nothing in this package
reads the system clock; time advances only through `World.step_to`. Nothing in the
server may import it — ground truth (true poses, collisions, clearances) is for the
runner's report only. The pixel interpreter (services/scene/backends/pixels.py) reads
JPEG bytes only.

API for a runner::

    from shared.sim import (World, SimulatedRobot, make_robots, load_scenario, Link)

    scenario = load_scenario("S1")            # "S1".."S4" or a YAML path; ScenarioError(.field)
    world = World(scenario)                   # ground truth at t = 0
    robots = make_robots(world)               # {robot_id: SimulatedRobot} (RobotInterface)
    link = Link(scenario.network, scenario.seed, name="go2/up")

    dt = 1.0 / scenario.rate_hz
    for k in range(scenario.cycles):
        t = k * dt
        world.step_to(t)                      # integrates whole physics steps (200 Hz)
        odo = robots["go2"].read_odometry()   # OdometryReading: noisy, with sigma_xy/theta
        imu = robots["go2"].read_imu()        # ImuReading
        img = robots["go2"].capture_frame()   # CameraImage (JPEG) once per camera period, else None
        robots["svea"].capture_frame()        # None: camera-less
        robots["go2"].apply_velocity(v, w)    # the actuators track it from now on
        arrival = link.deliver_at(t)          # float seconds, or None when dropped

    # ground truth for the report (never for the server)
    world.now                                 # float, simulated seconds
    world.true_pose(rid) -> (x, y, theta)     # world.true_twist(rid) -> (v, omega)
    world.command(rid) -> (v, omega)          # the command being tracked (after clipping)
    world.clearance(rid) -> Clearance(min_m, nearest, static_m, people_m, robots_m)
    world.pedestrians() -> [PedestrianState(name, x, y, vx, vy, radius, height, present)]
    world.events -> [SimEvent(t, robot_id, kind="collision"|"hazard_contact"|"fell", other, x, y)]
    world.in_hazard(rid) -> hazard name | None (centre);  world.hazard_overlap(rid) (body)
    world.hazard_clearance(rid) -> body-edge distance to hazards;  world.on_floor(rid) -> bool
    world.goal_distance(rid) -> float;  world.is_frozen(rid) -> bool
    robots["go2"].last_frame_stamp, .last_frame_true_pose   # of the last captured frame

Scenario values the runner needs: `scenario.cycles`, `rate_hz`, `rates` (odom 50, imu
100, state 10, camera 10 Hz), `network`, `robots[i].{id, platform, goal, camera,
camera_calibration, footprint_radius, v_max, omega_max}`, `goal_door`, `duration_s`.

Rendering without a robot: `FrameRenderer(scenario, robot_id).render(world)` (BGR) /
`.render_jpeg(world)`; `save_preview_frames("S3", "out/", [0.0, 5.0])` writes PNGs.

Modules: scenario (file format, loader), dynamics (true SVEA bicycle / Go2 slip
models), world (stepping, contacts, clearances, pedestrians), robots (SimulatedRobot),
render (camera images), network (link delay/jitter/loss).
"""

from shared.sim.network import Link
from shared.sim.render import FrameRenderer, encode_jpeg, save_preview_frames
from shared.sim.robots import SimulatedRobot, make_robots
from shared.sim.scenario import (
    PAPER_CYCLES,
    Scenario,
    ScenarioError,
    load_scenario,
    parse_scenario,
)
from shared.sim.world import Clearance, PedestrianState, SimEvent, World

__all__ = [
    "PAPER_CYCLES",
    "Clearance",
    "FrameRenderer",
    "Link",
    "PedestrianState",
    "Scenario",
    "ScenarioError",
    "SimEvent",
    "SimulatedRobot",
    "World",
    "encode_jpeg",
    "load_scenario",
    "make_robots",
    "parse_scenario",
    "save_preview_frames",
]
