"""A 1.2 s VLM (the paper's upper end) in the simulated lab: scenes stay usable (issues 13, 12).

The lab configures what the latency budget (services.settings) asks for (two calls in flight at 1.2 s: a scene
may carry tubes until 3.0 s after its frame, the longest tube is 1.0 s); with it, a
scene is replaced while it can still carry a tube, and the gate does not hold with
`stale_scene` after start-up.
"""

from __future__ import annotations

import asyncio

import pytest

from shared.sim.runner import run_scenario, sim_settings
from shared.sim.scenario import load_scenario

# Simulations on the simulated clock only (no wall-clock bound): `make test` runs
# these on every core.
pytestmark = pytest.mark.sim_clock


def _stale_share(name: str, seconds: float, *, force_in_flight: int | None = None) -> tuple[float, int]:
    sc = load_scenario(name)
    settings = sim_settings(sc, vlm_latency=1.2)
    if force_in_flight is not None:
        # model_copy skips validation: the configuration Settings would refuse, on purpose.
        settings = settings.model_copy(update={"scene": settings.scene.model_copy(
            update={"max_in_flight": force_in_flight})})
    run = asyncio.run(run_scenario(sc, settings=settings, cycles=int(seconds * sc.rate_hz), keep_frames=0))
    decisions = [r["decision"] for r in run.records if r["decision"] is not None and r["t"] > 2.0]
    stale = [d for d in decisions if (d["reason"] or "").startswith("stale_scene")]
    return len(stale) / max(1, len(decisions)), settings.scene.max_in_flight


@pytest.mark.parametrize("name", ["S1", "S3"])
def test_a_1200ms_model_leaves_no_stale_scene_holds(name: str) -> None:
    share, in_flight = _stale_share(name, 8.0)
    assert in_flight == 2
    assert share < 0.05, share


def test_one_call_in_flight_at_1200ms_does_hold_on_stale_scenes() -> None:
    # The fault the budget check refuses, injected: the metric above must see it.
    share, in_flight = _stale_share("S1", 8.0, force_in_flight=1)
    assert in_flight == 1
    assert share > 0.05, share
