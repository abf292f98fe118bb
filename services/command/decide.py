"""Gate 5 decisions, pure: turn a verified decision or a failure into a command packet.

A packet carries motion only when the decision is SAFE *and* fresh: T_total (from the
oldest robot stamp the decision used to now) must not exceed T_valid (paper Alg. 1).
The packet's T_valid is also capped by the end of the verified tube, so a robot never
executes a command past the time the reachability gate verified it for.
"""

from __future__ import annotations

from contracts import ZERO_VELOCITY, CommandPacket, Decision, DecisionLabel, FailureEvent, Sigma
from services.command.settings import CommandSettings


def t_valid_for(decision: Decision, cfg: CommandSettings) -> float:
    return cfg.t_valid_dynamic if decision.dynamic_scene else cfg.t_valid_static


def compose(decision: Decision, *, now: float, seq: int, cfg: CommandSettings) -> CommandPacket:
    t_valid = t_valid_for(decision, cfg)
    trace = decision.trace.mark("command_out", now)
    hold = dict(robot_id=decision.robot_id, seq=seq, cycle_id=decision.cycle_id, t_k=now,
                T_valid=t_valid, u_safe=ZERO_VELOCITY, sigma=Sigma.UNSAFE, trace=trace)
    if decision.sigma is not Sigma.SAFE:
        return CommandPacket(**hold, d=decision.label, reason=decision.reason)
    t_total = now - decision.sensor_stamp
    if t_total > t_valid:
        return CommandPacket(**hold, d=DecisionLabel.HOLD,
                             reason=f"stale_command: T_total {t_total:.3f}s > T_valid {t_valid:.3f}s")
    remaining = t_valid if decision.verified_until is None else min(t_valid, decision.verified_until - now)
    if remaining <= 0.0:
        return CommandPacket(**hold, d=DecisionLabel.HOLD,
                             reason="horizon_exhausted: the verified tube ends before now")
    return CommandPacket(robot_id=decision.robot_id, seq=seq, cycle_id=decision.cycle_id, t_k=now,
                         T_valid=remaining, u_safe=decision.u_safe, d=decision.label,
                         sigma=Sigma.SAFE, reason=decision.reason, trace=trace)


def directive(event: FailureEvent, robot_id: str, *, now: float, seq: int, cfg: CommandSettings) -> CommandPacket:
    return CommandPacket(robot_id=robot_id, seq=seq, cycle_id=event.cycle_id or 0, t_k=now,
                         T_valid=cfg.t_valid_static, u_safe=ZERO_VELOCITY,
                         d=DecisionLabel(event.directive), sigma=Sigma.UNSAFE,
                         reason=f"{event.stage}:{event.reason}")
