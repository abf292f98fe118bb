"""DESIGN rules 6 and 8 across a step of the robot's wall clock: with no fresh SAFE command
the robot is at zero velocity within T_valid of the command's receipt, however the wall
clock was stepped meanwhile (chrony `makestep`, `date -s`, an RTC fix at boot), and the
stop starts at the expiry. Back: the monotonic deadline holds; forward: the wall-clock
expiry comes first and the robot stops early (fail closed)."""

from __future__ import annotations

import math

import pytest

from contracts import CommandPacket, DecisionLabel, RobotState, Sigma
from contracts import topics as T
from services.agent.decide import CommandGuard, PlatformLimits, wall_clock_step
from services.agent.service import RobotAgent
from services.settings import RobotConfig
from shared.bus import Message
from shared.bus.memory import MemoryBroker
from shared.clock import SimClock
from shared.runtime import start_service, stop_service
from tests.fakes.robots import KinematicRobot

LIMITS = PlatformLimits(v_max=0.6, omega_max=1.0, t_valid_max=2.0)
T_VALID = 0.45


def _command(seq: int, t_state: float, v: float = 0.5) -> CommandPacket:
    return CommandPacket(robot_id="svea", seq=seq, cycle_id=seq, t_k=t_state, t_state=t_state, T_valid=T_VALID,
                         u_safe={"v": v, "omega": 0.0}, d=DecisionLabel.PROCEED, sigma=Sigma.SAFE,
                         reason="verified")


# -- the pure guard --------------------------------------------------------------------

def test_a_wall_clock_stepped_back_does_not_extend_the_command_in_force():
    g = CommandGuard("svea", LIMITS)
    # Wall and monotonic clocks have unrelated origins; received 0.02 s after t_state.
    assert g.on_packet(_command(1, 1000.0), now=1000.02, mono=50.02).v == 0.5
    assert g.active_until_mono == pytest.approx(50.45)  # 0.43 s left of T_valid
    # The wall clock steps back 30 s; the monotonic clock runs on.
    assert g.on_tick(970.44, 50.44).v == 0.5
    due = g.stop_due(970.44, 50.44)  # the watchdog wakes then
    assert due == pytest.approx(50.45)
    out = g.on_tick(970.44 + (due - 50.44), due)
    assert (out.v, out.reason) == (0.0, "command_expired")


def test_a_wall_clock_stepped_forward_stops_the_command_early():
    g = CommandGuard("svea", LIMITS)
    g.on_packet(_command(1, 1000.0), now=1000.02, mono=50.02)
    # Before the step the monotonic deadline is the one due; after it, the wall expiry is.
    assert g.stop_due(1000.1, 50.1) == pytest.approx(50.45)
    assert g.stop_due(1000.3, 50.1) == pytest.approx(50.25)
    out = g.on_tick(1030.1, 50.1)
    assert (out.v, out.reason) == (0.0, "command_expired")


def test_the_monotonic_deadline_is_the_validity_left_at_receipt_and_nan_refuses():
    g = CommandGuard("svea", LIMITS)
    g.on_packet(_command(1, 1000.0), now=1000.3, mono=7.0)  # 0.15 s left
    assert g.active_until_mono == pytest.approx(7.15)
    assert g.on_tick(1000.44, 7.16).v == 0.0  # past its monotonic deadline: stopped
    g = CommandGuard("svea", LIMITS)
    assert g.on_packet(_command(1, 1000.0), now=1000.1, mono=math.nan).reason == "clock_unreadable"
    g.on_packet(_command(2, 1000.0), now=1000.1, mono=3.0)
    assert g.stop_due(math.nan, 3.1) == pytest.approx(3.35)  # the monotonic deadline still stands
    assert g.on_tick(1000.2, math.nan).v == 0.0


def test_a_wall_clock_step_is_told_from_a_slew():
    assert wall_clock_step((1000.0, 5.0), (1000.05, 5.05)) is None
    assert wall_clock_step((1000.0, 5.0), (1000.054, 5.05)) is None  # chrony slewing at 83 ms/s
    assert wall_clock_step((1000.0, 5.0), (970.05, 5.05)) == pytest.approx(-30.0)
    assert wall_clock_step((1000.0, 5.0), (1001.05, 5.05)) == pytest.approx(1.0)


# -- the real agent ----------------------------------------------------------------------

class SteppedWallClock:
    """A robot's clock over true (simulated) time, as `SystemClock` behaves: `now()` is the
    wall clock, which `step` moves as chrony's `makestep` does; `monotonic()` never steps;
    `sleep_until` waits for a wall time, as `SystemClock.sleep_until` does."""

    def __init__(self, base: SimClock) -> None:
        self.base = base
        self.offset = 0.0

    def step(self, seconds: float) -> None:
        self.offset += seconds

    def now(self) -> float:
        return self.base.now() + self.offset

    def monotonic(self) -> float:
        return self.base.now()

    async def sleep(self, seconds: float) -> None:
        await self.base.sleep(seconds)

    async def sleep_until(self, t: float) -> None:
        await self.base.sleep(t - self.now())

    async def sleep_until_monotonic(self, t: float) -> None:
        await self.base.sleep_until(t)


async def _advance(base: SimClock, broker: MemoryBroker, until: float) -> None:
    """Run every timer due by `until`, in order, then stop there."""
    while True:
        await broker.settle()
        due = base.next_deadline()
        if due is None or due > until:
            base.advance_to(until)
            await broker.settle()
            return
        base.advance_to(due)


@pytest.mark.parametrize("step", [0.0, -30.0, -0.3, 30.0])
async def test_the_agent_stops_within_t_valid_of_receipt_whatever_the_wall_clock_does(step: float):
    base = SimClock(start=1000.0)
    clock = SteppedWallClock(base)
    broker = MemoryBroker()
    robot = KinematicRobot(base, (0.0, 0.0, 0.0), platform="svea")  # history in true time
    agent = RobotAgent("svea", robot, RobotConfig(platform="svea", footprint_radius=0.32))
    ctx = await start_service(agent, bus=broker.client("agent"), clock=clock, heartbeat=False)
    probe = broker.client("probe")
    await probe.start()
    states: list[float] = []  # true time of each state message
    reports: list[RobotState] = []

    async def on_state(msg: Message) -> None:
        reports.append(RobotState.from_bytes(msg.payload))
        states.append(base.now())
    await probe.subscribe(T.state("svea"), on_state)
    try:
        await _advance(base, broker, 1000.02)
        received = base.now()
        await probe.publish(T.command("svea"), _command(1, clock.now()).to_bytes())
        await broker.settle()
        assert agent.applied == (0.5, 0.0)
        # The broker is lost: nothing more arrives. 0.1 s later the wall clock steps.
        await _advance(base, broker, received + 0.1)
        clock.step(step)
        await _advance(base, broker, received + 2.0)

        stops = [t for t, v, _ in robot.history if v == 0.0 and t > received]
        assert stops, robot.history
        period = 1.0 / agent.watchdog_hz
        if step < 0:
            # Back: the stop starts at the command's expiry on the monotonic clock.
            assert stops[0] == pytest.approx(received + T_VALID, abs=1e-6)
        elif step > 0:
            # Forward: the wall expiry has passed, and the next watchdog tick stops it.
            assert stops[0] <= received + 0.1 + period + 1e-9
        else:
            assert stops[0] == pytest.approx(received + T_VALID, abs=1e-6)
        assert stops[0] <= received + T_VALID + period
        assert agent.applied == (0.0, 0.0) and agent.reason == "command_expired"
        assert ctx.counters["clock.wall_step"] == (1 if step else 0)
        # The state stream tells the server's offset estimate: a new clock epoch after a
        # step, and no echo of a command received on the clock before it.
        before = [r for r, t in zip(reports, states, strict=True) if t < received + 0.1]
        after = [r for r, t in zip(reports, states, strict=True) if t > received + 0.2]
        assert before and after and before[-1].last_cmd_received is not None
        if step:
            assert {r.clock_epoch for r in after} == {before[-1].clock_epoch + 1}
            assert all(r.last_cmd_received is None for r in after)
        else:
            assert {r.clock_epoch for r in after} == {before[-1].clock_epoch}
        # Telemetry keeps its rate through the step (no loop sleeps for the step's size).
        assert [t for t in states if received + 0.2 < t < received + 0.5]
    finally:
        await stop_service(ctx)
        await probe.close()
