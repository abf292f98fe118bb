"""The status view's state: what it shows for each message, and what it refuses to claim."""

from __future__ import annotations

import io

from rich.console import Console

from contracts import (
    AgentStatus,
    CommandPacket,
    Decision,
    DecisionLabel,
    FailureEvent,
    Health,
    Sigma,
    Verdict,
)
from contracts import topics as T
from contracts.pipeline import VelocityCommand
from shared.bus import Message
from shared.status import StackStatus, render


def _decision(robot: str, cycle: int, label: DecisionLabel = DecisionLabel.PROCEED) -> Message:
    safe = label.moves
    d = Decision(cycle_id=cycle, robot_id=robot, stamp=float(cycle), label=label,
                 sigma=Sigma.SAFE if safe else Sigma.UNSAFE, verdict=Verdict.SAFE if safe else Verdict.STOP,
                 reason="verified" if safe else "robot_intersection",
                 u_safe=VelocityCommand(v=0.3 if safe else 0.0), sensor_stamp=float(cycle))
    return Message(T.decision(robot), d.to_bytes())


def _command(robot: str, seq: int, *, safe: bool = True, t_valid: float = 1.5) -> Message:
    c = CommandPacket(robot_id=robot, seq=seq, cycle_id=seq, t_k=0.0, t_state=0.0, T_valid=t_valid,
                      u_safe=VelocityCommand(v=0.3 if safe else 0.0, omega=0.1 if safe else 0.0),
                      d=DecisionLabel.PROCEED if safe else DecisionLabel.WAIT,
                      sigma=Sigma.SAFE if safe else Sigma.UNSAFE, reason="verified" if safe else "robot_intersection")
    return Message(T.command(robot), c.to_bytes())


def test_decisions_per_second_last_decision_and_its_reason() -> None:
    s = StackStatus(broker_url="mqtt://x:1", rate_window_s=5.0)
    for k in range(150):  # 30 Hz for 5 s
        s.on_message(_decision("go2", k), now=k / 30.0)
    s.on_message(_decision("go2", 150, DecisionLabel.WAIT), now=5.0)
    r = s.snapshot(now=5.0)["robots"]["go2"]
    assert 29.0 <= r["decisions_per_s"] <= 31.0
    assert r["decision"]["label"] == "WAIT" and r["decision"]["reason"] == "robot_intersection"
    # Decisions stop: the rate falls to zero and the age grows.
    r = s.snapshot(now=12.0)["robots"]["go2"]
    assert r["decisions_per_s"] == 0.0 and r["decision"]["age_s"] == 7.0


def test_a_command_is_in_force_only_while_fresh_and_safe() -> None:
    s = StackStatus(broker_url="mqtt://x:1")
    s.on_message(_command("svea", 1, t_valid=1.5), now=10.0)
    assert s.snapshot(now=11.0)["robots"]["svea"]["command"]["in_force"] is True
    assert s.snapshot(now=11.6)["robots"]["svea"]["command"]["in_force"] is False  # expired
    s.on_message(_command("svea", 2, safe=False), now=12.0)
    assert s.snapshot(now=12.1)["robots"]["svea"]["command"]["in_force"] is False  # UNSAFE: zero velocity


def test_a_silent_service_reads_stale_never_ok() -> None:
    s = StackStatus(broker_url="mqtt://x:1", stale_after_s=3.0)
    h = Health(service="reach", instance="0", stamp=1.0, status="ok", counters={"published.pipeline.decision": 9})
    s.on_message(Message(T.health("reach"), h.to_bytes(), retain=True), now=100.0)
    assert s.snapshot(now=101.0)["services"]["reach"]["status"] == "ok"
    assert s.snapshot(now=104.0)["services"]["reach"]["status"] == "stale"
    assert s.snapshot(now=float("nan"))["services"]["reach"]["status"] == "stale"  # NaN age refuses "ok"
    offline = Health(service="reach", instance="0", stamp=0.0, status="offline")  # its Last Will
    s.on_message(Message(T.health("reach"), offline.to_bytes(), retain=True), now=105.0)
    assert s.snapshot(now=105.0)["services"]["reach"]["status"] == "offline"


def test_invalid_payloads_are_counted_not_shown_and_failures_tallied() -> None:
    s = StackStatus(broker_url="mqtt://x:1")
    s.on_message(Message(T.decision("go2"), b'{"robot_id": "go2", "label": "PROCEED"}'), now=1.0)
    s.on_message(Message(T.health("sync"), b"not json"), now=1.0)
    ev = FailureEvent(stage="sync", reason="stale_input", stamp=1.0)
    s.on_message(Message(T.events("sync"), ev.to_bytes()), now=1.0)
    s.on_message(Message(T.events("sync"), ev.to_bytes()), now=1.1)
    snap = s.snapshot(now=2.0)
    assert snap["robots"] == {} and snap["services"] == {}
    assert snap["invalid_messages"] == {"pipeline.decision": 1, "health.sync": 1}
    assert snap["failures"] == {"sync:stale_input": 2}


def test_the_rendered_view_names_robots_services_and_the_broker() -> None:
    s = StackStatus(broker_url="mqtt://lab:1883")
    s.on_connection(True, now=0.0)
    s.on_message(_decision("go2", 1), now=0.5)
    s.on_message(_command("go2", 1), now=0.6)
    s.on_message(Message(T.agent_status("go2"), AgentStatus(robot_id="go2", stamp=0.6, online=True,
                                                            applying="command", reason="command").to_bytes()), 0.6)
    s.on_message(Message("$SYS/broker/version", b"mosquitto version 2.0.11"), now=0.1)
    console = Console(width=200, record=True, file=io.StringIO())
    console.print(render(s.snapshot(now=1.0), [("reach", 42, "running")]))
    text = console.export_text()
    assert "broker mqtt://lab:1883: connected for 1.0 s (version mosquitto version 2.0.11)" in text
    assert "│ go2   │ PROCEED (0.5 s ago) │ verified │" in text
    assert "PROCEED v=0.30 ω=0.10" in text and "command (command)" in text
    assert "│ reach   │ 42  │ running │" in text


def test_expected_robots_and_services_that_stay_silent_show_as_unseen() -> None:
    s = StackStatus(broker_url="mqtt://x:1", robots=("go2", "svea"), services=("sync", "reach"))
    h = Health(service="sync", instance="0", stamp=1.0, status="ok")
    s.on_message(Message(T.health("sync"), h.to_bytes()), now=1.0)
    snap = s.snapshot(now=1.5)
    assert snap["services"]["reach"] == {"status": "unseen", "heartbeat_age_s": None, "counters": {}}
    assert snap["services"]["sync"]["status"] == "ok"
    assert snap["robots"]["svea"] == {"decisions_per_s": 0.0}
    console = Console(width=200, record=True, file=io.StringIO())
    console.print(render(snap))
    text = console.export_text()
    assert "│ svea  │ none seen │" in text and "│ reach   │ unseen │ never" in text
