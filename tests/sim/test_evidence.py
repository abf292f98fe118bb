"""Evidence that can see a failure: full-horizon soundness, metrics that separate who
withheld and what moved, and the optimistic proposer that leaves every refusal to the gate.

Every safety figure here is shown reporting non-zero on an injected fault: shrunk tubes
for the soundness check, a robot that turns on the spot for the approval split, a robot
that never moves for the stall detector.
"""

from __future__ import annotations

import asyncio
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from shared.sim.evidence import approval_split, progress, stalls, withheld_by_source
from shared.sim.report import scenario_metrics
from shared.sim.runner import run_scenario, sim_main, sim_settings
from shared.sim.scenario import load_scenario
from shared.sim.soundness import body_margins

# Simulations on the simulated clock only (no wall-clock bound): `make test` runs
# these on every core.
pytestmark = pytest.mark.sim_clock


def _run(name: str, seconds: float, *, reasoner: str = "rules", shrink: float = 0.0, shrink_mates: float = 0.0):
    sc = load_scenario(name)
    run = asyncio.run(run_scenario(sc, settings=sim_settings(sc, reasoner=reasoner), cycles=int(seconds * sc.rate_hz),
                                   keep_frames=0, shrink_tubes=shrink, shrink_mates_by=shrink_mates))
    return run, scenario_metrics(run)


# -- full-horizon soundness ---------------------------------------------------------------


def test_body_margin_is_exact_for_a_box_and_closes_a_flat_set():
    box = np.array([[1.0, 0.0], [0.0, 0.5]])  # [-1, 1] x [-0.5, 0.5]
    m = body_margins(np.array([[0.0, 0.0], [0.9, 0.0], [1.2, 0.0]]), 0.1, (0.0, 0.0), box)
    assert m == pytest.approx([0.4, 0.0, -0.3])
    segment = np.array([[1.0, 0.0]])
    on, beyond, fat = body_margins(np.array([[0.5, 0.0], [5.0, 0.0]]), 0.0, (0.0, 0.0), segment).tolist() + \
        body_margins(np.array([[0.5, 0.0]]), 0.05, (0.0, 0.0), segment).tolist()
    assert on == pytest.approx(0.0) and beyond == pytest.approx(-4.0) and fat < 0.0


@pytest.mark.slow
def test_every_tube_step_is_checked_and_shrunk_tubes_are_caught():
    _, m = _run("S1", 3.0)
    hs = m["horizon_soundness"]
    assert hs["commands"] > 20 and hs["violations"] == 0
    assert all(c > 0 for c in hs["per_step"]["checks"]), hs["per_step"]["checks"]  # steps 1-14, not only step 0
    assert hs["worst_margin_m"] >= 0.0
    # Every tube runs to standstill (the stop manoeuvre, DESIGN rule 8): no motion is left
    # after the last verified step (the rollout unit test below shows it reported if any).
    assert hs["unverified"]["commands_moving_after_tube"] == 0 and hs["unverified"]["seconds_total"] == 0.0

    _, bad = _run("S1", 3.0, shrink=0.6)
    hb = bad["horizon_soundness"]
    assert hb["shrink_tubes"] == 0.6
    assert hb["checks"] == hs["checks"]  # same run, same samples: only the sets changed
    assert hb["violations"] > 0 and hb["worst_margin_m"] < 0.0
    assert hb["worst_commands"]


@pytest.mark.slow
def test_team_mate_tubes_are_checked_against_truth_and_a_gate_given_shrunk_ones_is_caught(monkeypatch):
    """The tubes OTHER robots are verified against (η_int's committed tubes): red-team
    finding, no figure saw them. On S3 (the SVEA and the Go2 in one corridor) every
    committed tube η_int was given is tested against its robot's true path."""
    _, m = _run("S3", 4.0)
    cs = m["committed_soundness"]
    assert cs["tubes_checked"] > 100 and cs["checks"] > 1000, cs
    assert cs["violations"] == 0 and cs["worst_margin_m"] >= 0.0
    assert cs["mates_not_given"] == 0 and cs["mates_given"] == cs["verifications"]

    # The gate verifies against its mates' tubes shrunk by half: the full-horizon check (each
    # robot against its own tube) stays clean, the team-mate check does not.
    _, bad = _run("S3", 4.0, shrink_mates=0.5)
    cb = bad["committed_soundness"]
    assert cb["shrink_mates"] == 0.5
    assert cb["violations"] > 0 and cb["worst_margin_m"] < 0.0 and cb["worst_tubes"], cb
    assert bad["horizon_soundness"]["violations"] == 0

    # No η_int at all (the reviewer's patch): the tubes the gate had are never given.
    import services.reach.decide as decide

    monkeypatch.setattr(decide, "others_of", lambda rid, committed: [])
    _, blind = _run("S3", 4.0)
    assert blind["committed_soundness"]["mates_not_given"] > 100
    assert blind["committed_soundness"]["tubes"] == 0


def test_shrink_tubes_outside_zero_one_is_refused_naming_the_knob(tmp_path, capsys):
    with pytest.raises(ValueError, match="shrink_tubes"):
        _run("S1", 0.2, shrink=1.0)
    for bad in ("1.0", "-0.1", "nan"):
        with pytest.raises(SystemExit) as exc:
            sim_main(["--scenario", "S1", "--out", str(tmp_path), "--shrink-tubes", bad])
        assert exc.value.code == 2 and "--shrink-tubes" in capsys.readouterr().err
        with pytest.raises(SystemExit) as exc:
            sim_main(["--scenario", "S1", "--out", str(tmp_path), "--shrink-mates", bad])
        assert exc.value.code == 2 and "--shrink-mates" in capsys.readouterr().err
    with pytest.raises(ValueError, match="shrink_mates"):
        _run("S1", 0.2, shrink_mates=1.0)


# -- metrics on hand-built records ---------------------------------------------------------


def _rec(rid: str, t: float, x: float, goal_d: float, decision: dict[str, Any] | None) -> dict[str, Any]:
    return {"robot_id": rid, "cycle": int(round(t * 10)), "t": t, "true_pose": [x, 0.0, 0.0],
            "truth": {"goal_distance": goal_d}, "decision": decision}


def _dec(label: str, sigma: str, v: float = 0.0, w: float = 0.0, reason: str = "verified",
         verdict: str | None = "SAFE") -> dict[str, Any]:
    return {"label": label, "sigma": sigma, "u_safe": {"v": v, "omega": w}, "reason": reason, "verdict": verdict}


def test_turning_on_the_spot_is_not_counted_as_translating():
    recs = [_rec("go2", 0.1 * k, 0.0, 3.0, _dec("TURN_LEFT" if k % 2 else "TURN_RIGHT", "SAFE", 0.0,
                                                 0.5 if k % 2 else -0.5)) for k in range(10)]
    recs.append(_rec("go2", 1.0, 0.0, 3.0, _dec("PROCEED", "SAFE", 0.3, 0.0)))
    s = approval_split(recs)
    assert s["approved_turning_in_place"] == 10 and s["approved_translating"] == 1
    assert s["approved_translating_pct"] == pytest.approx(100 / 11)


def test_withheld_cycles_are_split_between_reasoner_gate_and_inputs():
    recs = [
        _rec("a", 0.0, 0, 1, _dec("WAIT", "UNSAFE", reason="proposal_replan", verdict=None)),
        _rec("a", 0.1, 0, 1, _dec("CAUTION", "UNSAFE", reason="proposal_stop", verdict=None)),
        _rec("a", 0.2, 0, 1, _dec("WAIT", "UNSAFE", reason="corridor_exit", verdict="REPLAN")),
        _rec("a", 0.3, 0, 1, _dec("CAUTION", "UNSAFE", reason="obstacle_intersection", verdict="STOP")),
        _rec("a", 0.4, 0, 1, _dec("WAIT", "UNSAFE", reason="reapproval_dwell: withheld 0.1s ago", verdict="SAFE")),
        _rec("a", 0.5, 0, 1, _dec("HOLD", "UNSAFE", reason="stale_scene: expired 0.2s ago", verdict=None)),
        _rec("a", 0.6, 0, 1, None),
        _rec("a", 0.7, 0, 1, _dec("PROCEED", "SAFE", 0.3)),
    ]
    w = withheld_by_source(recs)
    assert w["withheld"] == 7
    assert w["by_source"] == {"reasoner": 2, "gate": 2, "gate_dwell": 1, "fail_closed": 1, "no_decision": 1}
    assert w["gate_predicates"] == {"eta_obs": 1, "eta_cor": 1, "eta_int": 0}
    assert w["reasons"]["reasoner"] == {"proposal_replan": 1, "proposal_stop": 1}


def _fake_run(records: list[dict[str, Any]]) -> Any:
    return SimpleNamespace(records=records, scenario=SimpleNamespace(name="X"), stall_after_s=5.0,
                           horizon_rows=[], horizon={})


def test_a_robot_that_never_moves_is_reported_deadlocked_and_one_that_arrives_is_not():
    still = [_rec("go2", 0.5 * k, 0.0, 3.0, None) for k in range(21)]          # 10 s, no progress
    circling = [_rec("svea", 0.5 * k, 0.2 * (k % 2), 3.0, None) for k in range(21)]  # moves, no gain
    arriving = [_rec("car", 0.5 * k, 0.3 * k, max(0.4, 3.0 - 0.3 * k), None) for k in range(21)]
    st = stalls(_fake_run(still + circling + arriving), stall_after_s=5.0)
    assert st["go2"]["stalled"] and st["go2"]["kind"] == "deadlock"
    assert st["svea"]["stalled"] and st["svea"]["kind"] == "livelock"
    assert not st["car"]["stalled"]
    pr = progress(_fake_run(arriving))
    assert pr["car"]["goal_gain_m"] == pytest.approx(2.6)
    assert pr["car"]["goal_gain_m_per_min"] == pytest.approx(2.6 / (10 / 60))


# -- the gate decides: optimistic proposer ----------------------------------------------------


@pytest.mark.slow
def test_with_an_optimistic_proposer_the_corridor_predicate_refuses_the_stairwell():
    run, m = _run("S2", 6.0, reasoner="optimistic")
    w = m["withheld_by_source"]
    assert w["by_source"]["reasoner"] == 0
    # η_cor alone refuses (since issue 12's progress rule the Go2 also turns on the spot
    # with a verified exit and the SVEA moves on known floor: 80 refusals in 6 s, not the
    # 164 of every cycle); nothing approved toward the stairwell.
    assert w["gate_predicates"]["eta_cor"] > 50 and w["gate_predicates"]["eta_obs"] == 0
    assert m["approved_toward_hazard"] == 0
    assert m["moving_cycles_in_hazard"] == 0 and m["collisions"] == 0
    assert m["horizon_soundness"]["violations"] == 0


@pytest.mark.slow
def test_with_an_optimistic_proposer_the_obstacle_predicate_refuses_the_tracked_pedestrian():
    run, m = _run("S4", 5.0, reasoner="optimistic")
    w = m["withheld_by_source"]
    assert w["by_source"]["reasoner"] == 0
    assert w["gate_predicates"]["eta_obs"] > 100
    assert m["collisions"] == 0 and not [e for e in run.sim_events if e["other"].startswith("p")]


def test_a_rollout_checks_every_physics_step_and_reports_the_coast_after_the_tube():
    from shared.sim.dynamics import DynamicsParams, UnicycleSlipState
    from shared.sim.soundness import PendingRollout, rollout

    params = DynamicsParams(platform="go2", v_max=1.0, omega_max=1.0, tau_v=0.12, tau_omega=0.1,
                            slip_sigma=0.01, speed_sigma=0.01, yaw_sigma=0.01)
    # Ten 0.1 s steps along +x: boxes from the start to 0.4 m/s · t1 (+ 5 cm), 10 cm wide.
    steps = tuple((0.1 * k, 0.1 * (k + 1), (0.2 * 0.1 * (k + 1), 0.0),
                   ((0.2 * 0.1 * (k + 1) + 0.05, 0.0), (0.0, 0.05))) for k in range(10))
    pending = PendingRollout(robot_id="go2", cycle_id=1, seq=1, t_k=0.0, t_valid=1.0, u=(0.4, 0.0),
                             state=UnicycleSlipState(x=0.0, y=0.0, theta=0.0), state_time=0.0, radius=0.0,
                             steps=steps)
    ok = rollout(pending, params, dt=0.005, received_at=0.01, watchdog_hz=20.0, seed=(1, 2))
    assert ok.checks == [20] * 10 and sum(ok.violations) == 0 and min(ok.worst_margin_m) >= 0.0  # type: ignore[type-var]
    # The agent commands zero at the expiry = the tube's end; the lag carries the robot on:
    # motion that no verified set covers, reported as unverified.
    assert ok.unverified_s > 0.1 and ok.unverified_m > 0.01
    again = rollout(pending, params, dt=0.005, received_at=0.01, watchdog_hz=20.0, seed=(1, 2))
    assert again == ok  # seeded
    shrunk = rollout(pending, params, dt=0.005, received_at=0.01, watchdog_hz=20.0, seed=(1, 2), shrink=0.9)
    assert sum(shrunk.violations) > 0 and sum(shrunk.checks) == sum(ok.checks)


def test_records_without_ground_truth_give_no_progress_figures_rather_than_invented_ones():
    recs = [{"robot_id": "go2", "cycle": k, "t": k / 30, "true_pose": None, "truth": {}, "decision": None}
            for k in range(10)]
    assert progress(_fake_run(recs)) == {} and stalls(_fake_run(recs)) == {}


def test_a_committed_tube_is_checked_until_its_robot_receives_a_later_command():
    """Scripted: one committed tube of a robot standing at the origin (one 0.1 s step, then
    its last set held for ever). The robot moves off at t = 0.5 s: a violation while the
    tube still speaks for it, none once a command approved after it has been received."""
    from shared.sim.committed import CommittedTubeLog, MateTube, committed_soundness

    log = CommittedTubeLog(radius={"a": 0.3})
    box = np.array([[[0.05, 0.0], [0.0, 0.05]]] * 2)  # (N, 2, m): ±5 cm squares
    log.tubes.append(MateTube(robot_id="a", used_by="b", cycle_id=1, now=0.0, approvals_seen=1,
                              t0=np.array([0.0, 0.1]), t1=np.array([0.1, np.inf]), centers=np.zeros((2, 2)),
                              generators=box, radius=0.0, exec_steps=1))
    log.approvals["a"] = [1, 2]  # approval 2 came after the tube was used
    ts = [0.005 * k for k in range(201)]
    path = {"a": [(0.0 if t < 0.5 else t - 0.5, 0.0) for t in ts]}
    late = committed_soundness(log, ts, path, {"a": [(1, 0.0), (2, 0.8)]}, dt=0.005)[0]
    assert late.checks == 161 and late.violations > 0 and late.worst_margin_m == pytest.approx(0.05 - 0.3)
    early = committed_soundness(log, ts, path, {"a": [(1, 0.0), (2, 0.45)]}, dt=0.005)[0]
    assert early.checks == 91 and early.violations == 0 and early.worst_margin_m == pytest.approx(0.05)
