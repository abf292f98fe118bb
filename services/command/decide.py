"""Gate 5 decisions, pure: turn a verified decision or a failure into a command packet.

A packet carries motion only when the decision is SAFE, fresh and within the platform's
limits:

- limits: finite u, |v| ≤ v_max, |ω| ≤ ω_max of the robot's configuration, a finite
  t_state (`outside_limits:<field>` → HOLD): a forged or buggy Decision on the bus is
  never turned into motion;
- freshness: T_total (server clock, from the oldest input the decision used, the robot's
  state or the scene's observation, each mapped with the robot's clock-offset bound) must
  not exceed T_valid (paper Alg. 1; `stale_command`);
- validity: the packet's T_valid runs from the robot's own stamp t_state and ends no later
  than `valid_until_robot`, the end of the verified execution phase on the robot's clock
  (`horizon_exhausted` when nothing is left). The robot checks it on its own clock.
"""

from __future__ import annotations

from dataclasses import dataclass

from contracts import ZERO_VELOCITY, CommandPacket, Decision, DecisionLabel, FailureEvent, Sigma
from services.command.settings import CommandSettings
from shared.limits import at_least, at_most, finite


@dataclass(frozen=True)
class CommandLimits:
    """The robot's platform limits, from its configuration."""

    v_max: float
    omega_max: float


def t_valid_for(decision: Decision, cfg: CommandSettings) -> float:
    return cfg.t_valid_dynamic if decision.dynamic_scene else cfg.t_valid_static


def limits_violation(decision: Decision, limits: CommandLimits | None) -> str | None:
    """The first field of a SAFE decision outside the platform's limits, or None."""
    u = decision.u_safe
    if not finite(u.v, u.omega):
        return "u_safe"
    if limits is not None:
        if not at_most(abs(u.v), limits.v_max):
            return "v"
        if not at_most(abs(u.omega), limits.omega_max):
            return "omega"
    if not finite(decision.t_state):
        return "t_state"
    if not finite(decision.valid_until_robot):
        return "valid_until_robot"
    if not finite(decision.sensor_stamp):
        return "sensor_stamp"
    return None


def compose(decision: Decision, *, now: float, seq: int, cfg: CommandSettings,
            limits: CommandLimits | None = None, epoch: int = 0) -> CommandPacket:
    t_valid = t_valid_for(decision, cfg)
    trace = decision.trace.mark("command_out", now)
    hold = dict(robot_id=decision.robot_id, seq=seq, epoch=epoch, cycle_id=decision.cycle_id, t_k=now,
                T_valid=t_valid, u_safe=ZERO_VELOCITY, sigma=Sigma.UNSAFE, trace=trace)
    if decision.sigma is not Sigma.SAFE:
        return CommandPacket(**hold, d=decision.label, reason=decision.reason)
    bad = limits_violation(decision, limits)
    if bad is not None:
        return CommandPacket(**hold, d=DecisionLabel.HOLD,
                             reason=f"outside_limits: {bad} of the decision is outside the platform's limits")
    t_total = now - decision.sensor_stamp
    if not at_most(t_total, t_valid):
        return CommandPacket(**hold, d=DecisionLabel.HOLD,
                             reason=f"stale_command: T_total {t_total:.3f}s > T_valid {t_valid:.3f}s")
    assert decision.t_state is not None and decision.valid_until_robot is not None
    remaining = min(t_valid, decision.valid_until_robot - decision.t_state)
    if not at_least(remaining, 1e-6):
        return CommandPacket(**hold, d=DecisionLabel.HOLD,
                             reason="horizon_exhausted: the verified execution phase ends before now")
    return CommandPacket(robot_id=decision.robot_id, seq=seq, epoch=epoch, cycle_id=decision.cycle_id, t_k=now,
                         t_state=decision.t_state, T_valid=remaining, u_safe=decision.u_safe, d=decision.label,
                         sigma=Sigma.SAFE, reason=decision.reason, trace=trace)


def directive(event: FailureEvent, robot_id: str, *, now: float, seq: int, cfg: CommandSettings,
              epoch: int = 0) -> CommandPacket:
    return CommandPacket(robot_id=robot_id, seq=seq, epoch=epoch, cycle_id=event.cycle_id or 0, t_k=now,
                         T_valid=cfg.t_valid_static, u_safe=ZERO_VELOCITY,
                         d=DecisionLabel(event.directive), sigma=Sigma.UNSAFE,
                         reason=f"{event.stage}:{event.reason}")
