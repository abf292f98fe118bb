"""Gate 1 wiring: collect robot streams, publish synced packets at the cycle rate.

Two products (DESIGN.md data flow): a SyncedPacket of every robot's odom/imu/state each
cycle (to the reach gate), and, when the camera robot sends a frame, the frame with the
streams aligned to its stamp (to the scene gate). Never publishes a packet that violates
eq. 2: a refused cycle produces a HOLD FailureEvent for every robot instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from contracts import (
    CameraFrameHeader,
    FrameRef,
    Imu,
    LatencyTrace,
    Odometry,
    Pose,
    RobotState,
    StreamStamp,
    SyncedPacket,
    SyncedRobotState,
    decode_frame,
    encode_frame,
)
from contracts import topics as T
from services.sync.decide import Alignment, Refusal, StreamBuffers, StreamKey, assemble
from shared.bus import Message
from shared.runtime import Service, ServiceContext

if TYPE_CHECKING:
    from shared.settings import Settings

STATE_STREAMS = ("odom", "imu", "state")


@dataclass(frozen=True)
class _Arrival:
    msg: Any
    received: float


@dataclass(frozen=True)
class _PendingFrame:
    header: CameraFrameHeader
    jpeg: bytes
    received: float


class SyncService(Service):
    name = "sync"

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.cfg = settings.sync
        self.buffers = StreamBuffers(self.cfg)
        self.cycle_id = 0
        self.pending: _PendingFrame | None = None
        self._last_refusal: str | None = None
        self._repeats = 0
        self.required: list[StreamKey] = [(r, s) for r in settings.robots for s in STATE_STREAMS]

    async def setup(self, ctx: ServiceContext) -> None:
        await ctx.subscribe(T.ALL_ODOM, self._on_stream("odom"), model=Odometry)
        await ctx.subscribe(T.ALL_IMU, self._on_stream("imu"), model=Imu)
        await ctx.subscribe(T.ALL_STATE, self._on_stream("state"), model=RobotState)
        await ctx.subscribe(T.ALL_CAMERA, self._on_frame, decode=decode_frame)

    def _on_stream(self, stream: str):
        async def handle(msg: Odometry | Imu | RobotState, raw: Message) -> None:
            self._ingest((msg.robot_id, stream), msg.seq, msg.stamp, msg, raw.topic)
        return handle

    def _ingest(self, key: StreamKey, seq: int, stamp: float, value: Any, topic: str) -> bool:
        ctx = self.ctx
        if key[0] not in self.settings.robots:
            ctx.count("rejected.unknown_robot")
            ctx.log.warning("unknown_robot", topic=topic, robot_id=key[0])
            return False
        if T.robot_of(topic) != key[0]:
            ctx.count("rejected.robot_id_mismatch")
            ctx.log.warning("robot_id_mismatch", topic=topic, robot_id=key[0])
            return False
        before = self.buffers.evicted
        refusal = self.buffers.ingest(key, seq, stamp, _Arrival(value, ctx.clock.now()), self.robot_now(key[0]))
        if self.buffers.evicted > before:
            n = self.buffers.evicted - before
            ctx.count("rejected.ahead_of_clock_evicted", n)
            ctx.log.warning("ahead_of_clock_evicted", robot_id=key[0], stream=key[1], evicted=n,
                            detail="an older stamp followed samples stamped ahead of the gate's clock")
        if refusal is not None:
            ctx.count(f"rejected.{refusal.reason}")
            ctx.log.info(refusal.reason, robot_id=key[0], stream=key[1], detail=refusal.detail)
            return False
        return True

    def robot_now(self, robot_id: str) -> float:
        """The gate's clock in `robot_id`'s time base: where a per-robot clock-offset
        estimate plugs in (DESIGN rule 9); without one the clocks are taken as equal."""
        return self.ctx.clock.now()

    async def _on_frame(self, decoded: tuple[CameraFrameHeader, bytes], raw: Message) -> None:
        header, jpeg = decoded
        cfg = self.settings.robots.get(header.robot_id)
        if cfg is not None and not cfg.camera:
            # Geometry would use the frame as the camera robot's view of the world.
            self.ctx.count("rejected.not_a_camera_robot")
            self.ctx.log.warning("not_a_camera_robot", topic=raw.topic, robot_id=header.robot_id)
            return
        if not self._ingest((header.robot_id, "camera"), header.seq, header.stamp, header, raw.topic):
            return
        if self.pending is not None:
            # Latest frame only: the scene gate must never build a backlog.
            self.ctx.count("dropped.frame_superseded")
        self.pending = _PendingFrame(header, jpeg, self.ctx.clock.now())

    async def run(self, ctx: ServiceContext) -> None:
        period = 1.0 / self.cfg.rate_hz
        next_tick = ctx.clock.now()
        while True:
            await ctx.clock.sleep_until(next_tick)
            next_tick += period
            now = ctx.clock.now()
            if next_tick < now:  # fell behind: skip missed ticks rather than burst
                ctx.count("cycle_overrun")
                next_tick = now + period
            self.cycle_id += 1
            await self.tick(ctx, now)

    async def tick(self, ctx: ServiceContext, now: float) -> None:
        result = assemble(self.buffers, self.required, now)
        if isinstance(result, Refusal):
            await self._refuse(ctx, result)
        else:
            self._last_refusal = None
            packet = self._packet(result, now, frame=None)
            await ctx.publish(T.SYNCED, packet)
        await self._try_frame(ctx, now)

    async def _try_frame(self, ctx: ServiceContext, now: float) -> None:
        pending = self.pending
        if pending is None:
            return
        t_frame = pending.header.stamp
        caught_up = all(
            (s := self.buffers.latest(k, now)) is not None and s.stamp >= t_frame for k in self.required
        )
        if not caught_up and now - t_frame < self.cfg.frame_wait:
            return
        self.pending = None
        cam_key = (pending.header.robot_id, "camera")
        result = assemble(self.buffers, [*self.required, cam_key], now, reference=t_frame)
        if isinstance(result, Refusal):
            await ctx.fail(result.reason, detail=f"frame {pending.header.seq}: {result.detail}",
                           cycle_id=self.cycle_id, frame_stamp=t_frame)
            return
        odom = result.samples[(pending.header.robot_id, "odom")].value.msg
        frame = FrameRef(robot_id=pending.header.robot_id, camera_id=pending.header.camera_id,
                         seq=pending.header.seq, stamp=t_frame, width=pending.header.width,
                         height=pending.header.height,
                         camera_pose=Pose(x=odom.x, y=odom.y, theta=odom.theta,
                                          sigma_xy=odom.sigma_xy, sigma_theta=odom.sigma_theta))
        packet = self._packet(result, now, frame=frame)
        await ctx.publish(T.SYNCED_FRAME, encode_frame(packet, pending.jpeg))

    async def _refuse(self, ctx: ServiceContext, refusal: Refusal) -> None:
        # Every refused cycle is counted and produces a HOLD; the log line is written on
        # a change of reason and then every 30th repeat, so a dead robot does not flood it.
        changed = refusal.reason != self._last_refusal
        self._repeats = 0 if changed else self._repeats + 1
        self._last_refusal = refusal.reason
        detail = refusal.detail if changed else f"{refusal.detail} (repeat {self._repeats})"
        await ctx.fail(refusal.reason, detail=detail, cycle_id=self.cycle_id,
                       log=changed or self._repeats % 30 == 0)

    def _packet(self, al: Alignment, now: float, frame: FrameRef | None) -> SyncedPacket:
        robots = {}
        sync_in = 0.0
        for rid in self.settings.robots:
            od_a = al.samples[(rid, "odom")].value
            im_a = al.samples[(rid, "imu")].value
            st_a = al.samples[(rid, "state")].value
            sync_in = max(sync_in, od_a.received, im_a.received, st_a.received)
            od: Odometry = od_a.msg
            robots[rid] = SyncedRobotState(
                robot_id=rid,
                pose=Pose(x=od.x, y=od.y, theta=od.theta, sigma_xy=od.sigma_xy, sigma_theta=od.sigma_theta),
                v=od.v, omega=od.omega, yaw_rate=im_a.msg.yaw_rate, mode=st_a.msg.mode,
                streams=[StreamStamp(stream=k[1], seq=s.seq, stamp=s.stamp)
                         for k, s in al.samples.items() if k[0] == rid],
            )
        trace = LatencyTrace(marks={"sensor": al.oldest, "sync_in": sync_in, "sync_out": self.ctx.clock.now()})
        return SyncedPacket(cycle_id=self.cycle_id, stamp=now, robots=robots, frame=frame,
                            skew=al.skew, trace=trace)

