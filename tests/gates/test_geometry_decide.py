"""Gate 3's decision without a bus (services/geometry/decide.py): what it publishes and
what it keeps between scenes."""

from __future__ import annotations

from contracts import GeometricScene
from services.geometry.decide import GeometryMemory, decide_scene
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
