"""Gate 5 passes every HOLD on (DESIGN rule 1), attacked: the command service on the
in-memory bus, a robot's guard fed every packet it publishes.

Found by a red-team pass and kept here:
- the directive rate limit remembered only the last directive, so a failure 10 ms after
  an earlier one was dropped although a SAFE packet had gone out in between: the robot
  drove on until that packet expired;
- the limit ran on the wall clock: stepped back 30 s, every directive was dropped for 30 s;
- the service ignored its own refusals ("our own events"), so a decision it could not
  read (a HOLD truncated on the wire) held nobody.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Iterator

from contracts import CommandPacket, Decision, DecisionLabel, FailureEvent, Sigma, Verdict
from contracts import topics as T
from services.agent.decide import CommandGuard, PlatformLimits
from services.command.service import CommandService
from services.settings import Settings
from shared.bus.memory import MemoryBroker
from shared.clock import SimClock
from shared.runtime import start_service, stop_service


class SteppedClock(SimClock):
    """A server clock whose wall reading can be stepped (chrony makestep); its monotonic
    reading runs on."""

    def __init__(self, start: float) -> None:
        super().__init__(start)
        self.wall_offset = 0.0

    def now(self) -> float:
        return super().now() + self.wall_offset


def _safe(now: float, cycle: int) -> Decision:
    return Decision(cycle_id=cycle, robot_id="go2", stamp=now, sensor_stamp=now - 0.05, label=DecisionLabel.PROCEED,
                    sigma=Sigma.SAFE, verdict=Verdict.SAFE, reason="verified", u_safe={"v": 0.4, "omega": 0.0},
                    verified_until=now + 0.4, t_state=now - 0.05, valid_until_robot=now + 0.4)


def _event(stage: str, reason: str, stamp: float) -> FailureEvent:
    return FailureEvent(stage=stage, reason=reason, stamp=stamp, directive="HOLD", robots=["go2"])


Step = tuple[float, str, bytes]


def _run(steps: Callable[[SteppedClock], Iterator[Step]]) -> list[tuple[float, float]]:
    """(time, the robot's velocity after it) for each step: (time, topic, payload), taken
    one at a time (a step may change the clock for the ones after it)."""
    async def main() -> list[tuple[float, float]]:
        clock = SteppedClock(100.0)
        broker = MemoryBroker()
        ctx = await start_service(CommandService(Settings()), bus=broker.client("command"), clock=clock,
                                  heartbeat=False)
        probe = broker.client("probe")
        await probe.start()
        guard = CommandGuard("go2", PlatformLimits(1.0, 1.0, 2.0))

        async def on_packet(msg) -> None:  # type: ignore[no-untyped-def]
            guard.on_packet(CommandPacket.from_bytes(msg.payload), now=clock.now(), mono=clock.monotonic())

        await probe.subscribe(T.command("go2"), on_packet)
        out = []
        try:
            for t, topic, payload in steps(clock):
                clock.advance_to(t)
                await probe.publish(topic, payload)
                await broker.settle()
                out.append((t, guard.on_tick(clock.now(), clock.monotonic()).v))
        finally:
            await stop_service(ctx)
            await probe.close()
        return out

    return asyncio.run(main())


def test_a_failure_right_after_a_safe_packet_stops_the_robot_at_once() -> None:
    def steps(clock: SteppedClock) -> Iterator[Step]:
        yield 100.000, T.events("sync"), _event("sync", "stale_input", 100.0).to_bytes()
        yield 100.010, T.decision("go2"), _safe(100.010, 1).to_bytes()
        yield 100.020, T.events("reasoner"), _event("reasoner", "timeout", 100.02).to_bytes()

    assert [v for _, v in _run(steps)] == [0.0, 0.4, 0.0]


def test_the_rate_limit_survives_a_server_clock_stepped_back() -> None:
    def steps(clock: SteppedClock) -> Iterator[Step]:
        yield 100.000, T.events("sync"), _event("sync", "stale_input", 100.0).to_bytes()
        yield 100.010, T.decision("go2"), _safe(100.010, 1).to_bytes()
        clock.wall_offset = -30.0  # from here on the wall clock reads 30 s less
        yield 100.100, T.decision("go2"), _safe(70.100, 2).to_bytes()
        for t in (100.2, 105.0):
            yield t, T.events("scene"), _event("scene", "schema_invalid", t - 30.0).to_bytes()
        yield 105.1, T.decision("go2"), _safe(75.1, 3).to_bytes()
        yield 105.2, T.events("scene"), _event("scene", "schema_invalid", 75.2).to_bytes()

    assert [v for _, v in _run(steps)] == [0.0, 0.4, 0.4, 0.0, 0.0, 0.4, 0.0]


def test_a_decision_the_command_service_cannot_read_holds_the_robot() -> None:
    hold = Decision(cycle_id=2, robot_id="go2", stamp=100.033, sensor_stamp=100.0, label=DecisionLabel.HOLD,
                    sigma=Sigma.UNSAFE, verdict=None, reason="obstacle_intersection").to_bytes()

    def steps(clock: SteppedClock) -> Iterator[Step]:
        yield 100.000, T.decision("go2"), _safe(100.0, 1).to_bytes()
        yield 100.033, T.decision("go2"), hold[: len(hold) // 2]  # truncated on the wire

    assert [v for _, v in _run(steps)] == [0.4, 0.0]
