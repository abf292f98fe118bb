"""`reachgate bench geometry`: latency of one full gate-3 conversion.

Builds one synthetic scene (camera robot + one camera-less robot, a map workspace,
traversable-floor and hazard regions, N detections of objects standing on the floor,
projected through the camera model so the boxes are geometrically consistent) and
times `convert` on it: first without memory (the old corridor, `no_memory_*`), then with
the world model after `--memory-s` (30) seconds of scenes of a camera sweeping its view
at 10 Hz, timing each further scene's update and corridor extraction (`p50_ms`, ...).
Prints JSON: {"detections", "p50_ms", "p99_ms", "no_memory_p50_ms", ...}; `cpu_p50_ms` and
`no_memory_cpu_p50_ms` are the same calls' CPU time (thread time), which a loaded machine
inflates less than the wall time.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from contracts.pipeline import (
    FrameRef,
    GoalCue,
    ImageRegion,
    Polygon,
    Pose,
    SceneInterpretation,
    SceneObject,
    VlmScene,
)
from shared.geometry.camera import CameraCalibration, CameraModel
from shared.geometry.convert import (
    GeometrySettings,
    MapPrior,
    camera_model,
    convert,
    convert_with_report,
    new_world_model,
)
from shared.geometry.world_model import WorldModelSettings
from shared.team import RobotConfig

#: (x, y, class, width) of the benchmark's objects in the camera robot's body frame.
_LAYOUT: tuple[tuple[float, float, str, float], ...] = (
    (2.2, 0.9, "chair", 0.5),
    (2.6, -0.1, "box", 0.4),
    (3.2, 1.5, "cabinet", 0.8),
    (4.6, 1.0, "table", 1.2),
    (5.8, 0.2, "chair", 0.5),
    (6.0, 2.8, "cabinet", 0.8),
    (7.0, -0.3, "box", 0.4),
    (5.0, 2.4, "table", 1.2),
    (6.5, 3.4, "person", 0.5),
    (7.2, 1.5, "box", 0.4),
    (6.8, 2.0, "chair", 0.5),
    (4.4, 2.6, "box", 0.4),
)


def panel_box(model: CameraModel, pose: Pose, centre_body: tuple[float, float], width: float, height: float) -> tuple[float, float, float, float]:
    """Image box of a vertical panel standing on the floor, facing the camera (body frame)."""
    x, y = centre_body
    yaw = math.atan2(y - model.t_body_cam[1], x - model.t_body_cam[0])
    ex, ey = -math.sin(yaw) * width / 2, math.cos(yaw) * width / 2
    corners = np.array([[x + sx * ex, y + sx * ey, z] for sx in (-1, 1) for z in (0.0, height)])
    uv, _ = model.body_to_pixels(corners)
    return (float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()), float(uv[:, 1].max()))


def synthetic_scene(n_detections: int, *, seed: int = 7, now: float = 100.0, age: float = 0.3):
    """(interp, calibration, robots, poses, map_prior, settings, now) for one cycle."""
    rng = np.random.default_rng(seed)
    cal = CameraCalibration()
    model = camera_model(cal)
    cam_pose = Pose(x=0.0, y=0.0, theta=0.0, sigma_xy=0.03, sigma_theta=0.01)
    objects: list[SceneObject] = []
    for k in range(n_detections):
        if k < len(_LAYOUT):
            x, y, label, width = _LAYOUT[k]
        else:  # more than the fixed layout: random extras in view
            label = "box"
            width = 0.4
            while True:
                x = float(rng.uniform(2.0, 7.0))
                y = float(rng.uniform(-0.5, 0.5) * x)
                if panel_box(model, cam_pose, (x, y), width, 1.0)[2] < cal.width:
                    break
        box = panel_box(model, cam_pose, (x, y), width, 1.0)
        conf = None if k % 7 == 3 else float(rng.uniform(0.55, 0.95))
        objects.append(SceneObject(label=label, box=box, confidence=conf))
    hv = model.horizon_v()
    floor = [
        ImageRegion(label="floor", polygon=[(0.0, 479.0), (639.0, 479.0), (639.0, hv + 25.0), (0.0, hv + 25.0)], confidence=0.9),
    ]
    stair = np.array([[6.6, -3.4, 0.0], [7.6, -3.4, 0.0], [7.6, -2.6, 0.0], [6.6, -2.6, 0.0]])
    stair_px, _ = model.body_to_pixels(stair)
    hazards = [ImageRegion(label="stairwell", polygon=[(float(u), float(v)) for u, v in stair_px], confidence=0.7)]
    frame = FrameRef(robot_id="go2", camera_id=cal.camera_id, seq=42, stamp=now - age, width=cal.width, height=cal.height, camera_pose=cam_pose)
    goal = GoalCue(kind="open_door", box=panel_box(model, cam_pose, (6.0, -1.6), 0.9, 2.0), confidence=0.8)
    interp = SceneInterpretation(
        cycle_id=1, frame=frame, scene=VlmScene(objects=objects, floor=floor, hazards=hazards, goal=goal), backend="synthetic",
    )
    robots = {
        "go2": RobotConfig(platform="go2", camera=True, footprint_radius=0.35, v_max=0.8),
        "svea": RobotConfig(platform="svea", footprint_radius=0.30, v_max=1.0),
    }
    poses = {
        "go2": Pose(x=0.05, y=0.0, theta=0.0, sigma_xy=0.03, sigma_theta=0.01),
        "svea": Pose(x=0.0, y=-2.0, theta=0.0, sigma_xy=0.05, sigma_theta=0.02),
    }
    ws = Polygon(exterior=[(-1.5, -3.5), (9.0, -3.5), (9.0, 3.5), (-1.5, 3.5)])
    map_prior = MapPrior(
        workspace=ws,
        obstacles=[("pillar", Polygon(exterior=[(3.0, -3.0), (3.4, -3.0), (3.4, -2.6), (3.0, -2.6)]))],
        goal=(7.5, 0.0),
    )
    # The site rule the paper's scenarios declare (nobody steps unseen onto the mapped
    # floor): under the default sound rule one camera leaves neither robot a path here,
    # and the benchmark would time a gate with nothing to plan.
    settings = GeometrySettings(world_model=WorldModelSettings(known_free_clears_people=True))
    return interp, cal, robots, poses, map_prior, settings, now


def _moved(interp: SceneInterpretation, k: int, now: float, period: float) -> tuple[SceneInterpretation, float]:
    """Frame k at 10 Hz of a camera robot that first looks 0.9 rad to its left for 3 s
    (what it saw there is remembered once out of view), then ahead."""
    theta = 0.9 if k * period < 3.0 else 0.0
    frame = interp.frame.model_copy(update={
        "seq": k, "stamp": now - 0.3,
        "camera_pose": interp.frame.camera_pose.model_copy(update={"theta": theta}),
    })
    return interp.model_copy(update={"frame": frame, "cycle_id": k}), theta


def bench_main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="reachgate bench geometry", description=__doc__.splitlines()[0])
    parser.add_argument("--detections", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--warmup", type=int, default=10)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--memory-s", type=float, default=30.0,
                        help="seconds of scenes (10 Hz, sweeping view) fed to the world model before timing")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.detections < 0 or args.repeats < 1:
        parser.error("--detections must be >= 0 and --repeats >= 1")
    if not args.memory_s >= 0:
        parser.error("--memory-s must be >= 0")
    interp, cal, robots, poses, map_prior, settings, now = synthetic_scene(args.detections, seed=args.seed)
    kw = dict(calibration=cal, robots=robots, poses=poses, map_prior=map_prior, settings=settings, cycle_id=1)

    # The conversion without memory (the old corridor) is the baseline of the same run,
    # timed interleaved with the world-model path so both see the same machine load.
    for _ in range(args.warmup):
        convert(interp, now=now, **kw)
    base = []

    # With the world model: fill `memory_s` of scenes first, then time each further
    # scene (update + corridor extraction), the memory kept at that depth.
    period = 0.1
    world = new_world_model(map_prior, settings)
    k = 0
    t = now
    for _ in range(int(round(args.memory_s / period))):
        frame, theta = _moved(interp, k, t, period)
        pose_k = {**poses, "go2": poses["go2"].model_copy(update={"theta": theta})}
        world = convert_with_report(frame, now=t, world=world, **{**kw, "poses": pose_k}).world or world
        k += 1
        t += period
    times = []
    # CPU time of this thread as well: on a shared machine the wall time also holds the
    # time the process waited for a core.
    cpu: list[float] = []
    base_cpu: list[float] = []
    scene = None
    for _ in range(args.repeats):
        frame, theta = _moved(interp, k, t, period)
        pose_k = {**poses, "go2": poses["go2"].model_copy(update={"theta": theta})}
        t0, c0 = time.perf_counter(), time.thread_time()
        res = convert_with_report(frame, now=t, world=world, **{**kw, "poses": pose_k})
        times.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.thread_time() - c0) * 1e3)
        t0, c0 = time.perf_counter(), time.thread_time()
        convert(interp, now=now, **kw)
        base.append((time.perf_counter() - t0) * 1e3)
        base_cpu.append((time.thread_time() - c0) * 1e3)
        world = res.world or world
        scene = res.scene
        k += 1
        t += period
    arr = np.array(times)
    old = np.array(base)
    layers = world.layers(t)
    out = {
        "detections": args.detections,
        "p50_ms": round(float(np.percentile(arr, 50)), 3),
        "p99_ms": round(float(np.percentile(arr, 99)), 3),
        "repeats": args.repeats,
        "memory_s": args.memory_s,
        "scenes_observed": layers.observations,
        "remembered_obstacles": len(layers.obstacles),
        "remembered_hazards": len(layers.hazards),
        "no_memory_p50_ms": round(float(np.percentile(old, 50)), 3),
        "no_memory_p99_ms": round(float(np.percentile(old, 99)), 3),
        "ratio_p50_vs_no_memory": round(float(np.percentile(arr, 50) / np.percentile(old, 50)), 3),
        "ratio_median_paired": round(float(np.median(arr / old)), 3),
        "cpu_p50_ms": round(float(np.percentile(cpu, 50)), 3),
        "no_memory_cpu_p50_ms": round(float(np.percentile(base_cpu, 50)), 3),
        "obstacles": len(scene.obstacles) if scene else 0,
        "paths": {rid: len(rc.candidate_path) for rid, rc in scene.robots.items()} if scene else {},
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f"geometry: {out['detections']} detections, {out['memory_s']:g} s of memory  p50 {out['p50_ms']} ms  "
              f"p99 {out['p99_ms']} ms ({args.repeats} runs); without memory p50 {out['no_memory_p50_ms']} ms")
    return 0
