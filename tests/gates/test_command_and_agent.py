"""Gate 5 and the robot-side guard (paper eq. 15), without I/O."""

from __future__ import annotations

from contracts import CommandPacket, Decision, DecisionLabel, FailureEvent, Sigma, Verdict
from services.agent.decide import CommandGuard
from services.command.decide import compose, directive
from services.command.settings import CommandSettings

CFG = CommandSettings()


def _decision(**kw) -> Decision:
    base = dict(cycle_id=7, robot_id="svea", stamp=10.0, sensor_stamp=9.95, label=DecisionLabel.PROCEED,
                sigma=Sigma.SAFE, verdict=Verdict.SAFE, reason="verified", u_safe={"v": 0.4, "omega": 0.1},
                verified_until=11.45, t_state=9.95, valid_until_robot=11.2)
    base.update(kw)
    return Decision(**base)


def test_a_fresh_safe_decision_becomes_a_safe_command_capped_by_the_verified_tube():
    pkt = compose(_decision(), now=10.01, seq=3, cfg=CFG)
    assert pkt.sigma is Sigma.SAFE and pkt.u_safe.v == 0.4 and pkt.seq == 3 and pkt.robot_id == "svea"
    # T_valid runs from the robot's own state stamp to the verified expiry on its clock
    # (not the configured 1.5 s).
    assert pkt.t_state == 9.95 and abs(pkt.T_valid - (11.2 - 9.95)) < 1e-9


def test_t_total_over_t_valid_discards_the_command_and_holds():
    pkt = compose(_decision(sensor_stamp=8.0, verified_until=20.0, valid_until_robot=20.0), now=10.0, seq=1, cfg=CFG)
    assert pkt.sigma is Sigma.UNSAFE and pkt.d is DecisionLabel.HOLD and pkt.u_safe.v == 0.0
    assert pkt.reason.startswith("stale_command")


def test_dynamic_scenes_use_the_longer_t_valid():
    d = _decision(sensor_stamp=8.2, verified_until=20.0, valid_until_robot=20.0, dynamic_scene=True)
    assert compose(d, now=10.0, seq=1, cfg=CFG).sigma is Sigma.SAFE  # 1.8 s < 2.0 s
    assert compose(d.model_copy(update={"dynamic_scene": False}), now=10.0, seq=1, cfg=CFG).sigma is Sigma.UNSAFE


def test_failure_events_become_hold_packets_with_the_stage_and_reason():
    ev = FailureEvent(stage="scene", reason="schema_invalid", stamp=1.0, directive="HOLD")
    pkt = directive(ev, "go2", now=1.0, seq=5, cfg=CFG)
    assert (pkt.d, pkt.sigma, pkt.reason, pkt.u_safe.v) == (DecisionLabel.HOLD, Sigma.UNSAFE,
                                                             "scene:schema_invalid", 0.0)


def _packet(seq: int, t_k: float, *, sigma: Sigma = Sigma.SAFE, v: float = 0.3, robot: str = "svea",
            epoch: int = 0) -> CommandPacket:
    return CommandPacket(robot_id=robot, seq=seq, epoch=epoch, cycle_id=seq, t_k=t_k, T_valid=1.5,
                         t_state=t_k if sigma is Sigma.SAFE else None,
                         u_safe={"v": v if sigma is Sigma.SAFE else 0.0, "omega": 0.0},
                         d=DecisionLabel.PROCEED if sigma is Sigma.SAFE else DecisionLabel.HOLD,
                         sigma=sigma, reason="r")


def test_guard_applies_only_fresh_safe_newer_commands_for_this_robot():
    g = CommandGuard("svea")
    assert g.on_packet(_packet(1, 10.0), now=10.1, mono=10.1).v == 0.3
    assert g.on_packet(_packet(1, 10.1), now=10.2, mono=10.2).reason == "old_seq"
    assert g.on_packet(_packet(2, 8.0), now=10.2, mono=10.2).reason == "stale_command"
    assert g.on_packet(_packet(3, 10.5), now=10.2, mono=10.2).reason == "future_command"
    assert g.on_packet(_packet(4, 10.2, robot="go2"), now=10.2, mono=10.2).reason == "wrong_robot"
    # Refusals keep the still-valid command in force.
    assert g.on_tick(10.3, 10.3).v == 0.3


def test_a_hold_stops_at_once_and_the_watchdog_stops_an_expired_command():
    g = CommandGuard("svea")
    g.on_packet(_packet(1, 10.0), now=10.0, mono=10.0)
    assert g.on_packet(_packet(2, 10.0, sigma=Sigma.UNSAFE), now=10.01, mono=10.01).v == 0.0
    g.on_packet(_packet(3, 10.1), now=10.1, mono=10.1)
    assert g.on_tick(11.5, 11.5).v == 0.3
    out = g.on_tick(11.61, 11.61)
    assert (out.v, out.reason) == (0.0, "command_expired")


def test_a_restarted_command_service_is_recognised_by_its_epoch_not_by_waiting():
    # Changed: the old guard followed a lower seq once the last command had expired
    # (a replay after expiry was applied); now only a newer epoch resets the order.
    g = CommandGuard("svea")
    g.on_packet(_packet(50, 10.0), now=10.0, mono=10.0)
    assert g.on_packet(_packet(1, 10.5), now=10.5, mono=10.5).reason == "old_seq"
    assert g.on_packet(_packet(2, 11.6), now=11.6, mono=11.6).reason == "old_seq"
    assert g.on_packet(_packet(1, 10.6, epoch=7), now=10.6, mono=10.6).v == 0.3
    assert g.on_packet(_packet(51, 10.7), now=10.7, mono=10.7).reason == "old_epoch"


def test_reapproval_dwell_only_withholds_and_keeps_the_withheld_label():
    from services.reach.decide import apply_reapproval_dwell
    from services.reach.settings import ReachSettings

    cfg = ReachSettings(reapproval_dwell_s=0.3)
    safe = _decision(stamp=10.0)
    held = apply_reapproval_dwell(safe, (9.9, DecisionLabel.CAUTION), cfg)
    assert held.sigma is Sigma.UNSAFE and held.u_safe.v == 0.0 and held.label is DecisionLabel.CAUTION
    assert held.reason.startswith("reapproval_dwell")
    assert apply_reapproval_dwell(safe, (9.6, DecisionLabel.CAUTION), cfg) == safe
    withheld = _decision(label=DecisionLabel.WAIT, sigma=Sigma.UNSAFE, verdict=Verdict.REPLAN,
                         u_safe={"v": 0.0, "omega": 0.0}, reason="corridor_exit")
    assert apply_reapproval_dwell(withheld, (9.99, DecisionLabel.CAUTION), cfg) == withheld


def test_the_reapproval_dwell_never_exceeds_what_remains_of_the_scene():
    # Issue 12: a scene that arrives old (a slow model) can carry tubes for less than the
    # dwell; the dwell is cut to that, else the scene would expire unused every time.
    from services.reach.decide import apply_reapproval_dwell
    from services.reach.settings import ReachSettings

    cfg = ReachSettings(reapproval_dwell_s=0.3)
    safe = _decision(stamp=10.0).model_copy(update={"standstill_at": 10.9,
                                                    "certificate": {"scene_valid_until": 11.0}})
    assert apply_reapproval_dwell(safe, (9.85, DecisionLabel.CAUTION), cfg) == safe  # 0.15 s ≥ 0.1 s left
    held = apply_reapproval_dwell(safe, (9.95, DecisionLabel.CAUTION), cfg)  # 0.05 s < 0.1 s
    assert held.sigma is Sigma.UNSAFE and held.reason.startswith("reapproval_dwell")
    # With the whole dwell left in the scene, the full dwell applies.
    roomy = safe.model_copy(update={"certificate": {"scene_valid_until": 12.0}})
    assert apply_reapproval_dwell(roomy, (9.85, DecisionLabel.CAUTION), cfg).sigma is Sigma.UNSAFE
