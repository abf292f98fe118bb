"""Gate 3's decision without a bus (services/geometry/decide.py): what it publishes and
what it keeps between scenes."""

from __future__ import annotations

from contracts import GeometricScene
from services.geometry.decide import GeometryMemory, decide_scene, scene_admission
from shared.geometry.convert import GeometryRejection, GeometrySettings, new_world_model
from shared.geometry.tracking import TrackerState
from tests.geometry._scenes import CAL, NOW, ROBOTS, box_on_floor, interp_with, map_prior, poses


def _decide(memory: GeometryMemory, interp, *, now: float = NOW):
    return decide_scene(memory, interp, poses=poses(), calibration=CAL, robots=ROBOTS, map_prior=map_prior(),
                        settings=GeometrySettings(), now=now, cycle_id=3)


def _memory() -> GeometryMemory:
    return GeometryMemory(world=new_world_model(map_prior(), GeometrySettings()))


def test_an_accepted_scene_is_published_and_remembered() -> None:
    memory = _memory()
    out = _decide(memory, interp_with([box_on_floor(2.5, 0.3, label="cabinet")]))
    assert isinstance(out.result, GeometricScene)
    assert out.memory.world is not memory.world  # the new memory observed it
    assert out.memory.world.layers(NOW).observations == memory.world.layers(NOW).observations + 1


def test_a_refused_scene_is_not_remembered_and_ends_every_track() -> None:
    memory = GeometryMemory(world=_memory().world, tracks=TrackerState(t=NOW - 0.1, next_id=4))
    expired = interp_with([box_on_floor(2.5, 0.3, label="person")], stamp=NOW - 10.0)
    out = _decide(memory, expired)
    assert isinstance(out.result, GeometryRejection) and out.result.reason == "scene_expired"
    assert out.memory.world is memory.world  # a refused scene never enters the memory
    assert out.memory.tracks == TrackerState()  # an unobserved interval can hide a swap of people


def test_a_scene_from_the_future_is_refused_before_it_can_move_the_newest_frame_mark() -> None:
    # Red-team F2: a stamp 10^6 s ahead is refused, whatever the mark says; only a stamp
    # the conversion could accept is compared with the newest frame taken.
    def admit(stamp: float, newest: float) -> str | None:
        return scene_admission(stamp, newest_frame=newest, now=NOW, clock_tolerance_s=0.05)

    assert admit(NOW + 1e6, float("-inf")) == "scene_from_future"
    assert admit(NOW + 1e6, NOW + 2e6) == "scene_from_future"  # not a silent out-of-order drop
    assert admit(float("nan"), float("-inf")) == "scene_from_future"  # NaN refuses
    assert admit(NOW + 0.04, float("-inf")) is None  # within the clock tolerance
    assert admit(NOW - 0.2, NOW - 0.1) == "scene_out_of_order"
    assert admit(NOW - 0.1, NOW - 0.1) == "scene_out_of_order"
    assert admit(NOW - 0.1, NOW - 0.2) is None
