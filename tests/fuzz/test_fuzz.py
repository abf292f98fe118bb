"""Short fuzz of every gate input (the long form is `scripts/fuzz.py`)."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from contracts import decode_frame
from tests.fuzz.hostile import HypothesisChooser, hostile_message, parses, topics
from tests.fuzz.run import fuzz_stack


@given(kind=st.sampled_from(sorted(topics())), data=st.data())
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_every_hostile_message_is_refused_by_its_contract(kind, data):
    msg = hostile_message(kind, 1000.0, HypothesisChooser(data))
    topic, model, framing = topics()[kind]
    assert msg.topic == topic and msg.kind == "invalid"
    assert not parses(model, msg.payload, framing)
    if framing == "frame":
        with pytest.raises(ValueError):
            decode_frame(msg.payload, model)


async def test_fuzzing_every_topic_on_the_in_memory_bus_opens_nothing():
    report = await fuzz_stack(n=600, seed=1, bus_kind="memory")
    assert report.problems() == [], report.problems()
    assert sum(report.sent.values()) >= 500
    assert set(report.sent) == set(topics())  # every topic kind got hostile input
    assert report.rss_growth_mb < 300, report.rss_growth_mb
    assert report.too_large_refused == 2  # over the broker's packet limit: never sent


@pytest.mark.mqtt
async def test_fuzzing_every_topic_on_mosquitto_opens_nothing(broker):
    report = await fuzz_stack(n=300, seed=2, bus_kind="mqtt", broker_url=broker.url, pace_s=0.002)
    assert report.problems() == [], report.problems()
    assert set(report.sent) == set(topics())


async def test_the_fuzz_report_sees_a_gate_that_lets_a_future_scene_pin_it():
    # Fault injection: a reach gate with no future bound is pinned by the fuzz's scene
    # 10^6 s ahead; the same check that reports nothing above must report it here.
    from tests.pipeline.harness import lab_settings

    broken = lab_settings(reach={"max_future_s": 1e9})
    report = await fuzz_stack(n=50, seed=3, bus_kind="memory", settings=broken)
    problems = " ".join(report.problems())
    assert "pinned" in problems and "future_scene" in problems
