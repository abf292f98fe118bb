"""The people-prediction check of the simulated lab (issue 12) and the physical people it
relies on: bodies accelerate within their scenario bound; the check passes on a true
claim and fails on a false one (fault injection), tracked and untracked alike."""

from __future__ import annotations

import math

from shared.sim import World, load_scenario
from shared.sim.people_check import people_prediction
from shared.sim.run import Run
from shared.sim.runner import sim_settings


def test_pedestrians_accelerate_within_their_bound() -> None:
    sc = load_scenario("P1")
    world = World(sc)
    accel = sc.pedestrians[0].accel
    assert accel is not None
    prev = None
    worst = 0.0
    for k in range(1, 8 * 200):
        world.step_to(k / 200.0)
        p = world.pedestrians()[0]
        if prev is not None:
            worst = max(worst, math.hypot(p.vx - prev[0], p.vy - prev[1]) * 200.0)
        prev = (p.vx, p.vy)
    assert 0.5 * accel < worst <= accel + 1e-9  # it does turn round at the ends, within the bound


def _run_with(velocity, error):
    sc = load_scenario("S4")
    run = Run(scenario=sc, settings=sim_settings(sc))
    # A person walking east at 0.5 m/s from (3, 2.5); one scene at t = 1 s sees them there.
    run.people = [(k / 30.0, [("p1", 3.0 + 0.5 * k / 30.0, 2.5, True)]) for k in range(0, 120)]
    c = (3.5, 2.5)
    sq = [[c[0] - 0.2, c[1] - 0.2], [c[0] + 0.2, c[1] - 0.2], [c[0] + 0.2, c[1] + 0.2], [c[0] - 0.2, c[1] + 0.2]]
    terms = {"r_robot": 0.38, "r_loc": 0.05, "r_perc": 0.05, "r_delay": 0.0, "r_margin": 0.05, "r_motion": 0.0}
    run.scenes = [{"cycle_id": 1, "observed_at": 1.0, "expires_at": 3.0,
                   "obstacles": [{"obstacle_id": "go2/1/0", "dynamic": True, "source": "perception",
                                  "footprint": {"exterior": sq}, "observed_at": 1.0,
                                  "velocity": velocity, "velocity_error_mps": error}],
                   "robots": {"go2": {"terms": {"go2/1/0": terms}}}}]
    return people_prediction(run)


def test_a_true_claim_passes_and_a_false_velocity_fails() -> None:
    good = _run_with([0.5, 0.0], 0.1)
    assert good["untracked"]["violations"] == 0 and good["untracked"]["checks"] > 0
    assert good["tracked"]["violations"] == 0 and good["tracked"]["checks"] > 0
    # Fault injection: a claimed velocity of the wrong sign with a small error bound.
    bad = _run_with([-0.5, 0.0], 0.1)
    assert bad["tracked"]["violations"] > 0 and bad["tracked"]["worst_margin_m"] < 0
    assert bad["untracked"]["violations"] == 0  # the speed bound alone still holds
