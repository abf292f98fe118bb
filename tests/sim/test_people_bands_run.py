"""The people band-set check on a short simulated run (shared/sim/people_bands.py).

On S4 (a person crossing in front of the Go2's camera, tracked for part of it) every
verification's band sets of every detection are tested against the true person: none is
left outside. A gate whose band sets forget that people move (each band the set at the
frame's own time, monkeypatched into services.reach.stepwise) is caught by this check,
while people_prediction, which tests the prediction the scene published, stays clean.

The band-end defect itself (the fix of tests/reach/test_people_bands.py) is too small
for S4's people to show in a 6 s run: there the band sets hold the person with a metre to
spare (tracked too: δ is large after a few sightings), and the defect moves a set by
v̂·0.3 s. It is caught in the scripted test (tests/sim/test_people_bands_truth.py).
"""

from __future__ import annotations

import asyncio

import pytest

import services.reach.stepwise as stepwise
from shared.geometry.tracking import predicted
from shared.sim.report import scenario_metrics
from shared.sim.runner import run_scenario, sim_settings
from shared.sim.scenario import load_scenario

# Simulations on the simulated clock only (no wall-clock bound).
pytestmark = pytest.mark.sim_clock


def frozen(footprint, base_m, age_lo_s, age_hi_s, **kw):  # type: ignore[no-untyped-def]
    """FAULT INJECTION: every band's set is the prediction at the frame's own time."""
    return predicted(footprint, base_m, 0.0, **kw)


def _metrics(name: str, seconds: float):  # type: ignore[no-untyped-def]
    sc = load_scenario(name)
    run = asyncio.run(run_scenario(sc, settings=sim_settings(sc), cycles=int(seconds * sc.rate_hz), keep_frames=0))
    return scenario_metrics(run)


@pytest.mark.slow
def test_people_stay_in_the_band_sets_the_gate_used_and_sets_that_forget_motion_are_caught(
        monkeypatch: pytest.MonkeyPatch) -> None:
    m = _metrics("S4", 6.0)
    pb = m["people_bands"]
    assert pb["verifications_with_bands"] > 100 and pb["band_sets"] > 300 and pb["unmatched"] == 0, pb
    assert pb["checks"] > 10_000 and pb["tracked"]["checks"] > 1000, pb
    assert pb["violations"] == 0 and pb["worst_margin_m"] >= 0.0

    monkeypatch.setattr(stepwise, "predicted_over", frozen)
    bad = _metrics("S4", 6.0)
    assert bad["people_bands"]["violations"] > 100 and bad["people_bands"]["worst_margin_m"] < -0.1, bad["people_bands"]
    # The check of the published predictions cannot see what the gate did with them.
    assert bad["people_prediction"]["untracked"]["violations"] == 0
