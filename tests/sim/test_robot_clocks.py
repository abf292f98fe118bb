"""Robots whose clocks are not the server's (DESIGN rule 9), in the simulated lab.

Each robot's agent runs on its own clock (scenario `clock_offset_s`, `clock_drift_ppm`):
it stamps telemetry and checks eq. 15 in its own time. Small offsets move, and every
true pose while a command or its stop manoeuvre runs lies in that command's verified
tube; large offsets never move a robot.
"""

from __future__ import annotations

import asyncio
import collections

import pytest

from shared.sim.runner import run_scenario, sim_settings
from shared.sim.scenario import load_scenario

# Simulations on the simulated clock only (no wall-clock bound): `make test` runs
# these on every core.
pytestmark = pytest.mark.sim_clock


def _run(offsets: dict[str, float], drift_ppm: dict[str, float], cycles: int):
    sc = load_scenario("S1")
    robots = [r.model_copy(update={"clock_offset_s": offsets.get(r.id, 0.0),
                                   "clock_drift_ppm": drift_ppm.get(r.id, 0.0)}) for r in sc.robots]
    sc = sc.model_copy(update={"robots": robots})
    return asyncio.run(run_scenario(sc, settings=sim_settings(sc), cycles=cycles, keep_frames=0))


def test_small_offsets_and_drift_move_and_stay_inside_the_verified_tubes() -> None:
    # 10 s: both robots reach their goals and stop there (since issue 12 nothing holds them
    # on the way, so the stop manoeuvre is the one at the goal).
    run = _run({"go2": 0.02, "svea": -0.02}, {"go2": 50.0, "svea": -50.0}, cycles=300)
    checked = [r for r in run.records if r["soundness"]["checked"]]
    assert checked, "no command was executed"
    assert all(r["soundness"]["inside"] for r in checked), [r["soundness"] for r in checked
                                                            if not r["soundness"]["inside"]][:3]
    # Samples while the robot stops (HOLD, STOP or expiry: the agent applies zero) are
    # checked against the tube of the command it was following.
    assert any(r["applied"] == [0.0, 0.0] for r in checked), "no stop manoeuvre was checked"
    moved = {r["robot_id"] for r in run.records if r["applied"] != [0.0, 0.0]}
    assert moved == {"go2", "svea"}


@pytest.mark.parametrize("offset", [0.3, -0.3, 2.0, -2.0])
def test_large_offsets_never_move_a_robot(offset: float) -> None:
    run = _run({"svea": offset}, {}, cycles=90)
    assert all(r["applied"] == [0.0, 0.0] for r in run.records)
    reasons = collections.Counter(d["reason"].split(":")[0] for r in run.records
                                  if (d := r["decision"]) is not None)
    # Held: by the reach gate's clock_offset (offset beyond its bound) or, first, by the
    # sync gate's stamp windows, which compare the robots' stamps directly.
    assert not reasons.get("verified")
