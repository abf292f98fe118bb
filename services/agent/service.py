"""Thin robot agent: publish telemetry, guard commands, stop on its own.

Runs on the robot (or next to a simulated one). Publishes odometry, IMU, state and, for
the camera robot, JPEG frames at the configured rates; applies a command only through
`CommandGuard` (eq. 15); and a watchdog re-applies the guarded velocity at `watchdog_hz`,
which is zero as soon as no fresh SAFE command is in force: a lost broker, a dead server
or stale packets all end in zero velocity within T_valid.

Messages are stamped and checked on the clock's wall reading (`now`); the watchdog's
deadline and every loop's schedule are on its monotonic reading, so a wall clock stepped
back (chrony `makestep`, an RTC fix at boot) neither extends a command nor stalls the
watchdog and telemetry for the size of the step.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from contracts import (
    AgentStatus,
    CameraFrameHeader,
    CommandPacket,
    Imu,
    Odometry,
    RobotState,
    encode_frame,
)
from contracts import topics as T
from services.agent.decide import CommandGuard, Outcome, PlatformLimits, wall_clock_step
from services.agent.robot import RobotInterface
from services.agent.settings import AgentSettings
from services.settings import RobotConfig
from shared.bus import Message, Will
from shared.runtime import Service, ServiceContext
from shared.signing import load_verify_keys, signature_refusal


def agent_will(robot_id: str) -> Will:
    status = AgentStatus(robot_id=robot_id, stamp=0.0, online=False, reason="connection_lost")
    return Will(topic=T.agent_status(robot_id), payload=status.to_bytes(), retain=True)


@dataclass
class AppliedLog:
    """What the agent applied, for tests and the simulated lab's soundness check."""

    t: float
    v: float
    omega: float
    reason: str
    seq: int


class RobotAgent(Service):
    name = "agent"

    def __init__(self, robot_id: str, robot: RobotInterface, config: RobotConfig, *,
                 settings: AgentSettings | None = None, watchdog_hz: float | None = None,
                 keep_log: bool = False) -> None:
        self.robot_id = robot_id
        self.robot = robot
        self.config = config
        self.settings = settings or AgentSettings()
        limits = PlatformLimits(v_max=config.v_max, omega_max=config.omega_max,
                                t_valid_max=self.settings.t_valid_max)
        self.guard = CommandGuard(robot_id, limits)
        self.watchdog_hz = watchdog_hz or self.settings.watchdog_hz
        self.seq: Counter[str] = Counter()
        self.applied = (0.0, 0.0)
        #: Reported in every RobotState (`clock_epoch`): the milliseconds of this run's
        #: start, plus one for every wall-clock step seen since.
        self.clock_epoch = 0
        self.reason = "no_command"
        self.log: list[AppliedLog] | None = [] if keep_log else None
        self._keys = load_verify_keys(config.command_public_keys,
                                      field=f"robots.{robot_id}.command_public_keys")

    async def setup(self, ctx: ServiceContext) -> None:
        self.clock_epoch = max(0, int(ctx.clock.now() * 1000.0))
        if not self._keys:
            ctx.log.warning("commands_unauthenticated", robot_id=self.robot_id,
                            hint="set command_public_keys for this robot to refuse unsigned commands")
        await ctx.subscribe(T.command(self.robot_id), self.on_command, model=CommandPacket)

    async def on_command(self, pkt: CommandPacket, raw: Message) -> None:
        now, mono = self.ctx.clock.now(), self.ctx.clock.monotonic()
        refusal = signature_refusal(pkt, self._keys) if self._keys else None
        if refusal is not None:
            # Checked before anything else: an unauthenticated packet changes nothing,
            # not even the sequence number (the watchdog still stops at expiry).
            self.ctx.count(f"rejected.{refusal}")
            self.ctx.log.warning("command_refused", reason=refusal, seq=pkt.seq, robot_id=self.robot_id)
            held = self.guard.on_tick(now, mono)
            self._apply(Outcome(held.v, held.omega, refusal, False), pkt.seq)
            return
        outcome = self.guard.on_packet(pkt, now, mono)
        if not outcome.accepted:
            self.ctx.count(f"rejected.{outcome.reason}")
            self.ctx.log.info("command_refused", reason=outcome.reason, seq=pkt.seq, robot_id=self.robot_id)
        self._apply(outcome, pkt.seq)

    def _apply(self, outcome: Outcome, seq: int = -1) -> None:
        if (outcome.v, outcome.omega) != self.applied or outcome.reason != self.reason:
            if not outcome.moving and self.applied != (0.0, 0.0):
                self.ctx.count(f"stops.{outcome.reason.split(':')[0]}")
                self.ctx.log.info("zero_velocity", reason=outcome.reason, robot_id=self.robot_id)
            if self.log is not None:
                self.log.append(AppliedLog(self.ctx.clock.now(), outcome.v, outcome.omega, outcome.reason, seq))
        self.applied = (outcome.v, outcome.omega)
        self.reason = outcome.reason
        self.robot.apply_velocity(outcome.v, outcome.omega)

    async def run(self, ctx: ServiceContext) -> None:
        self._apply(self.guard.on_tick(ctx.clock.now(), ctx.clock.monotonic()))
        rates = self.config.rates
        ctx.spawn(self._every(1.0 / rates.odom, self._publish_odom), "odom")
        ctx.spawn(self._every(1.0 / rates.imu, self._publish_imu), "imu")
        ctx.spawn(self._every(1.0 / rates.state, self._publish_state), "state")
        if self.config.camera:
            ctx.spawn(self._every(1.0 / rates.camera, self._publish_frame), "camera")
        ctx.spawn(self._every(1.0, self._publish_status), "status")
        await self._watchdog_loop()

    async def _every(self, period: float, step) -> None:
        # Scheduled on the monotonic clock: a wall clock stepped back must not silence
        # the robot's telemetry for the size of the step.
        clock = self.ctx.clock
        t = clock.monotonic()
        while True:
            await step()
            t += period
            if t < clock.monotonic():
                t = clock.monotonic()
            await clock.sleep_until_monotonic(t)

    async def _watchdog_loop(self) -> None:
        """Re-apply the guarded velocity every period, and wake when the command in force
        stops (`CommandGuard.stop_due`): the stop manoeuvre the gate verified starts at the
        expiry, not up to one watchdog period later. Both on the monotonic clock, so a
        wall-clock step back does not put the wake-up off; one forward is seen at the next
        tick, which stops the command early."""
        clock = self.ctx.clock
        period = 1.0 / self.watchdog_hz
        next_tick = clock.monotonic()
        last = (clock.now(), next_tick)
        while True:
            now, mono = clock.now(), clock.monotonic()
            self._note_clock_step(last, (now, mono))
            last = (now, mono)
            self._apply(self.guard.on_tick(now, mono))
            if mono >= next_tick:
                next_tick = max(next_tick + period, mono)
            wake = next_tick
            due = self.guard.stop_due(now, mono)
            if due is not None and mono < due < wake:
                wake = due
            await clock.sleep_until_monotonic(wake)

    def _note_clock_step(self, before: tuple[float, float], after: tuple[float, float]) -> None:
        step = wall_clock_step(before, after)
        if step is None:
            return
        # The watchdog is unaffected; the robot's stamps jumped with its wall clock: a new
        # clock epoch tells the reach gate to estimate this clock's offset afresh (a step
        # smaller than the estimate's width would otherwise go unnoticed there).
        self.clock_epoch += 1
        # The last echo's receipt time is on the clock before the step: not reported again.
        self.guard.last_t_k = self.guard.last_received = None
        self.ctx.count("clock.wall_step")
        self.ctx.log.warning("wall_clock_step", step_s=round(step, 6), robot_id=self.robot_id,
                             moving=self.applied != (0.0, 0.0))

    def _next(self, stream: str) -> int:
        n = self.seq[stream]
        self.seq[stream] += 1
        return n

    async def _publish_odom(self) -> None:
        r = self.robot.read_odometry()
        if r is None:  # nothing new from the robot: never republish an old pose as fresh
            return
        await self.ctx.publish(T.odom(self.robot_id), Odometry(
            robot_id=self.robot_id, seq=self._next("odom"), stamp=_stamp(r.stamp, self.ctx.clock.now()), x=r.x, y=r.y,
            theta=r.theta, v=r.v, omega=r.omega, sigma_xy=r.sigma_xy, sigma_theta=r.sigma_theta))

    async def _publish_imu(self) -> None:
        r = self.robot.read_imu()
        if r is None:
            return
        await self.ctx.publish(T.imu(self.robot_id), Imu(
            robot_id=self.robot_id, seq=self._next("imu"), stamp=_stamp(r.stamp, self.ctx.clock.now()),
            yaw_rate=r.yaw_rate, accel_x=r.accel_x, accel_y=r.accel_y))

    async def _publish_state(self) -> None:
        await self.ctx.publish(T.state(self.robot_id), RobotState(
            robot_id=self.robot_id, seq=self._next("state"), stamp=self.ctx.clock.now(),
            platform=self.config.platform, mode="active" if self.applied != (0.0, 0.0) else "stopped",
            last_cmd_seq=self.guard.last_seq, applied_v=self.applied[0], applied_omega=self.applied[1],
            last_cmd_t_k=self.guard.last_t_k, last_cmd_received=self.guard.last_received,
            last_applied_cycle=self.guard.following.cycle_id if self.guard.following is not None else None,
            clock_epoch=self.clock_epoch))

    async def _publish_frame(self) -> None:
        stamp = self.ctx.clock.now()
        image = self.robot.capture_frame()
        if image is None:
            return
        header = CameraFrameHeader(robot_id=self.robot_id, camera_id=image.camera_id, seq=self._next("camera"),
                                   stamp=_stamp(image.stamp, stamp), width=image.width, height=image.height)
        await self.ctx.publish(T.camera(self.robot_id), encode_frame(header, image.jpeg))

    async def teardown(self, ctx: ServiceContext) -> None:
        """A clean stop (SIGTERM, Ctrl-C, `reachgate up` stopping) never leaves the robot
        moving: command the stop first, then say retained that this agent is offline (the
        Last Will covers only a lost connection, not a clean disconnect)."""
        was = self.applied
        self._apply(Outcome(0.0, 0.0, "agent_stopping", True))
        ctx.log.info("stopped_on_exit", robot_id=self.robot_id, was_v=was[0], was_omega=was[1])
        await ctx.publish(T.agent_status(self.robot_id), AgentStatus(
            robot_id=self.robot_id, stamp=ctx.clock.now(), online=False, reason="agent_stopped",
            last_cmd_seq=self.guard.last_seq), retain=True)

    async def _publish_status(self) -> None:
        await self.ctx.publish(T.agent_status(self.robot_id), AgentStatus(
            robot_id=self.robot_id, stamp=self.ctx.clock.now(), online=True,
            applying="command" if self.applied != (0.0, 0.0) else "zero_velocity",
            reason=self.reason, last_cmd_seq=self.guard.last_seq), retain=True)


def _stamp(measured: float | None, now: float) -> float:
    """The measurement's own stamp (agent clock) when the robot gives one, else now."""
    return now if measured is None else measured
