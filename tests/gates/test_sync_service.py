"""Gate 1's service (services/sync/service.py) admits each robot on its own streams.

Driven cycle by cycle on simulated time and the in-memory bus: what reaches the reach
gate (state packets), the scene gate (frames) and the command gate (HOLD events) when one
robot's odometry stops. The old gate needed all N×3 streams fresh in one snapshot: one
late stream refused every packet and held the whole team.
"""

from __future__ import annotations

import asyncio
from typing import Any

from contracts import (
    CameraFrameHeader,
    FailureEvent,
    Imu,
    Odometry,
    RobotState,
    SyncedPacket,
    decode_frame,
)
from contracts import topics as T
from services.settings import RobotConfig
from services.sync.service import SyncService
from shared.bus import Message
from shared.bus.memory import MemoryBroker
from shared.clock import SimClock
from shared.runtime import ServiceContext
from tests.fakes.robots import grey_jpeg
from tests.pipeline.harness import lab_settings

RATE = 30.0


async def _sync_on_memory_bus(settings: Any = None) -> tuple[MemoryBroker, SimClock, SyncService, ServiceContext]:
    """A sync service on an in-memory bus at simulated time 100 s (not yet running)."""
    broker = MemoryBroker()
    clock = SimClock(100.0)
    service = SyncService(settings or lab_settings())
    bus = broker.client("sync")
    await bus.start()
    service.ctx = ctx = ServiceContext(name="sync", instance="t", bus=bus, clock=clock)
    return broker, clock, service, ctx


async def _run(cycles: int, *, odom_until: dict[str, int], first: dict[str, int] | None = None,
               settings: Any = None) -> dict[str, Any]:
    """`cycles` sync cycles; robot r publishes odometry up to cycle odom_until[r] (imu and
    state throughout) from cycle first[r] on; go2 sends a camera frame every 3rd cycle."""
    broker, clock, service, ctx = await _sync_on_memory_bus(settings)
    got: dict[str, list[Any]] = {"packets": [], "events": [], "frames": []}
    probe = broker.client("probe")
    await probe.start()

    async def on_packet(msg: Message) -> None:
        got["packets"].append((service.cycle_id, SyncedPacket.from_bytes(msg.payload)))

    async def on_event(msg: Message) -> None:
        got["events"].append((service.cycle_id, FailureEvent.from_bytes(msg.payload)))

    async def on_frame(msg: Message) -> None:
        got["frames"].append((service.cycle_id, decode_frame(msg.payload, SyncedPacket)[0]))

    await probe.subscribe(T.SYNCED, on_packet)
    await probe.subscribe(T.ALL_EVENTS, on_event)
    await probe.subscribe(T.SYNCED_FRAME, on_frame)
    jpeg = grey_jpeg(variant=1)
    for k in range(cycles):
        t = 100.0 + k / RATE
        clock.advance_to(t)
        for rid in service.settings.robots:
            if k < (first or {}).get(rid, 0):
                continue
            if k <= odom_until.get(rid, cycles):
                service._ingest((rid, "odom"), k, t, Odometry(robot_id=rid, seq=k, stamp=t, x=0.0, y=0.0, theta=0.0,
                                                              v=0.0, omega=0.0), T.odom(rid))
            service._ingest((rid, "imu"), k, t, Imu(robot_id=rid, seq=k, stamp=t, yaw_rate=0.0), T.imu(rid))
            service._ingest((rid, "state"), k, t, RobotState(robot_id=rid, seq=k, stamp=t), T.state(rid))
        if k % 3 == 0:
            header = CameraFrameHeader(robot_id="go2", seq=k, stamp=t, width=640, height=480)
            await service._on_frame((header, jpeg), Message(T.camera("go2"), b""))
        service.cycle_id += 1
        await service.tick(ctx, t)
        await broker.settle()
    got["counters"] = dict(ctx.counters)
    return got


def test_a_robot_whose_odometry_stops_is_held_alone_and_the_other_keeps_getting_packets():
    got = asyncio.run(_run(40, odom_until={"svea": 5}))
    # One packet every cycle, the stale robot in it with its newest (old) state.
    assert [c for c, _ in got["packets"]] == list(range(1, 41))
    late = [p for c, p in got["packets"] if c > 20]
    assert all(p.robots["go2"].held is None for p in late)
    assert all((p.robots["svea"].held or "").startswith("stale_input: newest svea/odom is") for p in late)
    assert all(next(s.stamp for s in p.robots["svea"].streams if s.stream == "odom") == 100.0 + 5 / RATE
               for p in late)
    # The HOLD goes to svea alone, every held cycle (the log line is rate-limited, not this).
    held_events = [e for c, e in got["events"] if c > 20]
    assert held_events and all(e.reason == "stale_input" and e.robots == ["svea"] for e in held_events)
    assert len(held_events) == 20
    assert not any(e.robots == [] for _, e in got["events"])
    # The stale team mate does not block the camera robot's frames (the scene's view).
    assert any(c > 20 for c, _ in got["frames"])
    assert all(set(f.robots) == {"go2"} and f.frame is not None for _, f in got["frames"])


def test_a_robot_never_heard_from_holds_the_team_until_its_streams_arrive():
    got = asyncio.run(_run(20, odom_until={}, first={"svea": 10}))
    assert min(c for c, _ in got["packets"]) == 11  # svea's first streams arrive in cycle 11
    early = [e for c, e in got["events"] if c <= 10]
    assert len(early) == 10 and all(e.reason == "missing_stream" and e.robots == [] for e in early)


def test_robots_held_for_one_reason_share_one_event_and_each_is_counted():
    base = lab_settings()
    robots = {**base.robots, "cart": RobotConfig(platform="svea", footprint_radius=0.3, v_cruise=0.4)}
    got = asyncio.run(_run(40, odom_until={"svea": 5, "cart": 5}, settings=lab_settings(robots=robots)))
    late = [p for c, p in got["packets"] if c > 20]
    assert late and all(p.robots["go2"].held is None and p.robots["svea"].held and p.robots["cart"].held
                        for p in late)
    held_events = [e for c, e in got["events"] if c > 20]
    assert len(held_events) == 20 and all(sorted(e.robots) == ["cart", "svea"] for e in held_events)
    assert all("svea: " in e.detail and "cart: " in e.detail for e in held_events)
    stale_cycles = sum(1 for _, e in got["events"] if e.reason == "stale_input")
    assert got["counters"]["rejected.stale_input"] == 2 * stale_cycles


def test_frames_faster_than_the_state_stream_still_reach_the_scene_gate():
    """The lab's rates: camera 20 Hz, state 10 Hz, sync 30 Hz. A frame waits for the
    camera robot's state to reach its stamp; with one pending slot every new frame
    replaced the waiting one before its state came, and the scene gate got almost none
    (a three-robot stack then waited 35 s for its first scene)."""

    async def run() -> tuple[list[Any], dict[str, int]]:
        broker, clock, service, ctx = await _sync_on_memory_bus()
        frames: list[Any] = []
        probe = broker.client("probe")
        await probe.start()

        async def on_frame(msg: Message) -> None:
            frames.append(decode_frame(msg.payload, SyncedPacket)[0])

        await probe.subscribe(T.SYNCED_FRAME, on_frame)
        jpeg = grey_jpeg(variant=1)
        dt = 0.01
        for k in range(300):  # 3 s at 100 Hz of simulated time
            t = 100.0 + k * dt
            clock.advance_to(t)
            for rid in service.settings.robots:
                if k % 2 == 0:  # odom and imu at 50 Hz
                    service._ingest((rid, "odom"), k, t, Odometry(robot_id=rid, seq=k, stamp=t, x=0.0, y=0.0,
                                                                  theta=0.0, v=0.0, omega=0.0), T.odom(rid))
                    service._ingest((rid, "imu"), k, t, Imu(robot_id=rid, seq=k, stamp=t, yaw_rate=0.0), T.imu(rid))
                if k % 10 == 3:  # state at 10 Hz, after the frame of the same instant
                    service._ingest((rid, "state"), k, t, RobotState(robot_id=rid, seq=k, stamp=t), T.state(rid))
            if k % 5 == 0:  # camera at 20 Hz
                header = CameraFrameHeader(robot_id="go2", seq=k, stamp=t, width=640, height=480)
                await service._on_frame((header, jpeg), Message(T.camera("go2"), b""))
            if k % 3 == 0:  # sync ticks at ~33 Hz
                service.cycle_id += 1
                await service.tick(ctx, t)
            await broker.settle()
        return frames, dict(ctx.counters)

    frames, counters = asyncio.run(run())
    # 60 frames in 3 s: each tick releases the newest frame the state covers.
    assert len(frames) >= 40, (len(frames), counters)  # one pending slot: 20
    stamps = [f.frame.stamp for f in frames]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    assert counters.get("dropped.superseded.camera", 0) + len(frames) <= 60


def test_the_sync_cycle_keeps_its_rate_when_the_server_clock_steps_back() -> None:
    # The loop slept until a wall-clock time: stepped back 30 s, the cycle stalled for 30 s
    # (robots held by staleness meanwhile; red-team note). It now keeps time on the
    # monotonic clock.
    class SteppedClock(SimClock):
        def __init__(self, start: float) -> None:
            super().__init__(start)
            self.wall_offset = 0.0

        def now(self) -> float:
            return super().now() + self.wall_offset

        async def sleep_until(self, t: float) -> None:  # until the WALL clock reads t
            await super().sleep_until(t - self.wall_offset)

        async def sleep_until_monotonic(self, t: float) -> None:  # simulated time: never steps
            await SimClock.sleep_until(self, t)

    async def main() -> list[int]:
        clock = SteppedClock(100.0)
        service = SyncService(lab_settings())
        bus = MemoryBroker().client("sync")
        await bus.start()
        service.ctx = ctx = ServiceContext(name="sync", instance="t", bus=bus, clock=clock)
        task = asyncio.ensure_future(service.run(ctx))
        counts = []
        try:
            for k in range(1, 31):
                if k == 10:
                    clock.wall_offset = -30.0
                clock.advance_to(100.0 + k / RATE)
                for _ in range(5):
                    await asyncio.sleep(0)
                counts.append(service.cycle_id)
        finally:
            task.cancel()
            await bus.close()
        return counts

    counts = asyncio.run(main())
    assert 19 <= counts[-1] - counts[9] <= 21  # one cycle per period after the step too


def test_after_a_clock_step_back_no_packet_carries_a_sample_from_before_the_step() -> None:
    """svea's wall clock steps back 0.15 s after cycle 10; its agent reports clock epoch 1
    from cycle 12 on, and the reach gate then places svea's stamps with the new clock's
    offset (~ -0.15 s). Samples stamped after the step look older than the last one before
    it, so the old gate refused them (out of order) and for 0.15 s went on publishing the
    pre-step sample: the reach gate took it for 0.15 s younger than it was (red-team
    finding: its age bound 0.00-0.02 s against a true 0.14-0.16 s). A new epoch now
    forgets the robot's samples: none from the old clock meets the new clock's bounds."""
    step, at, told = 0.15, 10, 12

    async def run() -> tuple[list[tuple[int, SyncedPacket]], dict[str, int]]:
        broker, clock, service, ctx = await _sync_on_memory_bus()
        packets: list[tuple[int, SyncedPacket]] = []
        probe = broker.client("probe")
        await probe.start()

        async def on_packet(msg: Message) -> None:
            packets.append((service.cycle_id, SyncedPacket.from_bytes(msg.payload)))

        await probe.subscribe(T.SYNCED, on_packet)
        for k in range(30):
            t = 100.0 + k / RATE
            clock.advance_to(t)
            for rid in service.settings.robots:
                stamp = t - step if rid == "svea" and k > at else t
                epoch = 1 if rid == "svea" and k >= told else 0
                service._ingest((rid, "odom"), k, stamp, Odometry(robot_id=rid, seq=k, stamp=stamp, x=0.0, y=0.0,
                                                                  theta=0.0, v=0.0, omega=0.0), T.odom(rid))
                service._ingest((rid, "imu"), k, stamp, Imu(robot_id=rid, seq=k, stamp=stamp, yaw_rate=0.0),
                                T.imu(rid))
                service._ingest((rid, "state"), k, stamp, RobotState(robot_id=rid, seq=k, stamp=stamp,
                                                                     clock_epoch=epoch), T.state(rid))
            service.cycle_id += 1
            await service.tick(ctx, t)
            await broker.settle()
        return packets, dict(ctx.counters)

    packets, counters = asyncio.run(run())
    before_step = 100.0 + at / RATE
    after = [(c, p) for c, p in packets if c > told and "svea" in p.robots]
    assert after
    for c, p in after:
        odom = next(s.stamp for s in p.robots["svea"].streams if s.stream == "odom")
        assert odom != before_step, f"cycle {c}: svea's state from before the step"
    assert counters["clock_epoch_changed"] == 1
    # go2 is unaffected; svea is back once its new samples arrive.
    assert any(p.robots["svea"].held is None for _, p in after)
