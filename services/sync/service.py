"""Gate 1 wiring: collect robot streams, publish synced packets at the cycle rate.

Two products (DESIGN.md data flow): a SyncedPacket of every robot's odom/imu/state each
cycle (to the reach and geometry gates), and, when the camera robot sends a frame, the
frame with the camera robot's streams aligned to its stamp (to the scene gate).

Per-robot admission: each robot is admitted on its own three streams (eq. 2 pairwise
within the robot, and `max_age`); one late stream holds only its robot. A held robot
stays in the packet with `held` set to the reason and its newest state (real stamps),
and gets an explicit HOLD FailureEvent (`robots=[...]`, one event per reason naming
every robot held for it) every cycle; the
reach gate holds it and grows its set in the others' tubes by its state's age. Skew
between robots refuses nothing (each state carries its own stamps; see
`services.sync.decide.admit_robots`). The whole team is refused (no packet, a HOLD
FailureEvent for every robot) only when some robot has never delivered all three
streams (its position is unknown: nobody may move near where it might be) or when no
robot is admitted.

Frames need only the camera robot: its pose at the frame stamp places the camera
(FrameRef.camera_pose), and the scene gate reads nothing else of the frame packet, so a
stale team mate does not block the scene (the frame packet carries the camera robot's
state only). The robots' poses the geometry gate builds corridors from come from the
state packets, where every robot is present, held ones at their newest pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from contracts import (
    CameraFrameHeader,
    FrameRef,
    Imu,
    Odometry,
    RobotState,
    decode_frame,
    encode_frame,
)
from contracts import topics as T
from services.sync.decide import (
    STATE_STREAMS,
    Arrival,
    Refusal,
    RobotAdmission,
    StreamBuffers,
    StreamKey,
    admit_robots,
    assemble,
    camera_pose_at,
    frame_to_publish,
    synced_packet,
)
from shared.bus import Message
from shared.runtime import Service, ServiceContext

if TYPE_CHECKING:
    from services.settings import Settings

#: Frames held back at most while the camera robot's streams catch up with their stamps.
MAX_PENDING_FRAMES = 8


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
        #: Per camera robot, frames waiting for its streams to reach their stamp, oldest
        #: first. More than one: a camera faster than the state stream would otherwise
        #: replace each frame before its state arrived, and none would reach the scene gate.
        self.pending: dict[str, list[_PendingFrame]] = {}
        #: Last refusal reason and its repeats, per robot held (None: the whole team).
        self._last_refusal: dict[str | None, tuple[str, int]] = {}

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
        if isinstance(value, RobotState):
            forgotten = self.buffers.forgotten
            if self.buffers.clock_epoch(key[0], value.clock_epoch):
                ctx.count("clock_epoch_changed")
                ctx.log.warning("clock_epoch_changed", robot_id=key[0], epoch=value.clock_epoch,
                                forgotten=self.buffers.forgotten - forgotten,
                                detail="samples stamped on the robot's clock before it changed are not combined "
                                       "with later ones")
        before = self.buffers.evicted
        refusal = self.buffers.ingest(key, seq, stamp, Arrival(value, ctx.clock.now()), self.robot_now(key[0]))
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
        waiting = self.pending.setdefault(header.robot_id, [])
        waiting.append(_PendingFrame(header, jpeg, self.ctx.clock.now()))
        if len(waiting) > MAX_PENDING_FRAMES:
            # Bounded: frames stamped ahead of a stalled state stream must not pile up.
            del waiting[0]
            self.ctx.count("dropped.superseded.camera")

    async def run(self, ctx: ServiceContext) -> None:
        # Scheduled on the monotonic clock (a server clock stepped back must not stall the
        # cycle for the size of the step, red-team note); every stamp comparison in the
        # tick is on the wall clock, as the stamps are.
        period = 1.0 / self.cfg.rate_hz
        next_tick = ctx.clock.monotonic()
        while True:
            await ctx.clock.sleep_until_monotonic(next_tick)
            next_tick += period
            mono = ctx.clock.monotonic()
            if next_tick < mono:  # fell behind: skip missed ticks rather than burst
                ctx.count("cycle_overrun")
                next_tick = mono + period
            self.cycle_id += 1
            await self.tick(ctx, ctx.clock.now())

    async def tick(self, ctx: ServiceContext, now: float) -> None:
        result = admit_robots(self.buffers, list(self.settings.robots), STATE_STREAMS, now)
        if isinstance(result, Refusal):
            # One HOLD for the team; per-robot reasons start afresh after it.
            self._last_refusal = {k: v for k, v in self._last_refusal.items() if k is None}
            await self._refuse(ctx, result)
        else:
            self._last_refusal.pop(None, None)
            packet = synced_packet(list(result.values()), cycle_id=self.cycle_id, now=now, sync_out=ctx.clock.now(),
                                   frame=None)
            await ctx.publish(T.SYNCED, packet)
            held: dict[str, dict[str, Refusal]] = {}
            for rid, adm in result.items():
                if adm.held is None:
                    self._last_refusal.pop(rid, None)
                else:
                    held.setdefault(adm.held.reason, {})[rid] = adm.held
            for refusals in held.values():
                await self._refuse_robots(ctx, refusals)
        for cam, waiting in self.pending.items():
            await self._try_frame(ctx, now, cam, waiting)

    async def _try_frame(self, ctx: ServiceContext, now: float, cam: str, waiting: list[_PendingFrame]) -> None:
        """Publish `cam`'s newest pending frame that is ready; drop the older ones.

        A frame is ready when the camera robot's streams have caught up with its stamp
        (its pose is the one at the stamp, not an extrapolation) or it has waited
        `frame_wait`. Latest frame only, so the scene gate never builds a backlog: the
        frames older than the one published are counted `dropped.superseded.camera`.
        """
        if not waiting:
            return
        # Only the camera robot's streams: they place the camera; the others are not read.
        needed = [(cam, s) for s in STATE_STREAMS]
        newest = [self.buffers.latest(k, now) for k in needed]
        stamps = [s.stamp for s in newest if s is not None]
        caught_up_to = min(stamps) if len(stamps) == len(needed) else float("-inf")
        pick = frame_to_publish([f.header.stamp for f in waiting], caught_up_to, now, self.cfg.frame_wait)
        if pick is None:
            return
        pending = waiting[pick]
        if pick:
            ctx.count("dropped.superseded.camera", pick)
        del waiting[:pick + 1]
        t_frame = pending.header.stamp
        cam_key = (cam, "camera")
        result = assemble(self.buffers, [*needed, cam_key], now, reference=t_frame)
        if isinstance(result, Refusal):
            await ctx.fail(result.reason, detail=f"frame {pending.header.seq}: {result.detail}",
                           cycle_id=self.cycle_id, frame_stamp=t_frame)
            return
        odom = result.samples[(cam, "odom")].value.msg
        frame = FrameRef(robot_id=cam, camera_id=pending.header.camera_id,
                         seq=pending.header.seq, stamp=t_frame, width=pending.header.width,
                         height=pending.header.height,
                         camera_pose=camera_pose_at(odom, t_frame, self.settings.robots[cam],
                                                    self.settings.reach.k_sigma))
        packet = synced_packet([RobotAdmission(cam, result.samples, None, result.skew)], cycle_id=self.cycle_id,
                               now=now, sync_out=ctx.clock.now(), frame=frame)
        await ctx.publish(T.SYNCED_FRAME, encode_frame(packet, pending.jpeg))

    def _repeat(self, key: str | None, reason: str) -> tuple[bool, int]:
        """(reason changed for `key`, repeats of the same reason so far), updated."""
        last = self._last_refusal.get(key)
        changed = last is None or reason != last[0]
        repeats = 0 if changed or last is None else last[1] + 1
        self._last_refusal[key] = (reason, repeats)
        return changed, repeats

    async def _refuse(self, ctx: ServiceContext, refusal: Refusal) -> None:
        """A HOLD for every robot with the refusal's reason.

        Every refused cycle is counted and produces a HOLD; the log line is written on a
        change of reason and then every 30th repeat, so a dead robot does not flood it.
        """
        changed, repeats = self._repeat(None, refusal.reason)
        detail = refusal.detail if changed else f"{refusal.detail} (repeat {repeats})"
        await ctx.fail(refusal.reason, detail=detail, cycle_id=self.cycle_id, log=changed or repeats % 30 == 0)

    async def _refuse_robots(self, ctx: ServiceContext, refusals: dict[str, Refusal]) -> None:
        """A HOLD for the robots held this cycle for one reason: one event naming them all
        (not one per robot: with many robots held the events would crowd the bus every
        cycle), the counter `rejected.<reason>` once per robot held, the log line on a
        change of reason of any of them and then every 30th repeat."""
        reason = next(iter(refusals.values())).reason
        marks = [self._repeat(rid, reason) for rid in refusals]
        changed = any(c for c, _ in marks)
        repeats = min(r for _, r in marks)
        detail = "; ".join(f"{rid}: {r.detail}" for rid, r in refusals.items())
        if not changed:
            detail = f"{detail} (repeat {repeats})"
        if len(refusals) > 1:
            ctx.count(f"rejected.{reason}", len(refusals) - 1)
        await ctx.fail(reason, detail=detail, cycle_id=self.cycle_id, robots=list(refusals),
                       log=changed or repeats % 30 == 0)
