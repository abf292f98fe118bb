"""The corridor before the world model (issue 8), rebuilt only to show that the world
model's scenario tests fail without it: the map workspace is every floor and hazard
polygon minus the walls (what `map_prior` configured before), and the geometry service
keeps no memory, so the corridor is that workspace minus what the current frame shows.
Never used outside tests."""

from __future__ import annotations

from shapely.geometry import Polygon as ShapelyPolygon
from shapely.ops import unary_union

from services.settings import Settings
from shared.geometry.convert import MapPrior
from shared.geometry.polygons import polygon_contract
from shared.geometry.world_model import WorldModelSettings
from shared.sim.runner import map_prior, sim_settings
from shared.sim.scenario import Scenario
from shared.sim.world import wall_footprint


def legacy_map_prior(scenario: Scenario) -> MapPrior:
    floors = [ShapelyPolygon(f.polygon) for f in scenario.floor] + [ShapelyPolygon(h.polygon) for h in scenario.hazards]
    walls = [wall_footprint(w) for w in scenario.walls]
    area = unary_union(floors).difference(unary_union(walls)) if walls else unary_union(floors)
    parts = [area] if area.geom_type == "Polygon" else sorted(area.geoms, key=lambda g: -g.area)
    return MapPrior(workspace=polygon_contract(parts[0].buffer(0)), goal=map_prior(scenario).goal)


def legacy_settings(scenario: Scenario) -> Settings:
    s = sim_settings(scenario)
    conv = s.geometry.conversion.model_copy(update={"world_model": WorldModelSettings(enabled=False)})
    geo = s.geometry.model_copy(update={"map": legacy_map_prior(scenario), "conversion": conv})
    return s.model_copy(update={"geometry": geo})
