"""Assemble the five gates (and the reasoner) from settings: one place that knows them.

Used by `reachgate serve NAME` (one process per service, MQTT), `reachgate up`, and the
single-process runs over the in-memory bus (`reachgate run`, `reachgate sim`), so every
deployment shape runs the same service code.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from services.command.service import CommandService
from services.geometry.service import GeometryService
from services.reach.service import ReachService
from services.reasoner.service import ReasonerService
from services.scene.service import SceneService
from services.settings import Settings
from services.sync.service import SyncService
from shared.runtime import Service

#: Service names in data-flow order (DESIGN.md).
SERVICES: tuple[str, ...] = ("sync", "scene", "geometry", "reasoner", "reach", "command")


#: Overrides for a run whose robot agents start in it, with its services (the simulated
#: lab, a replay): every command there is one this reach gate approved, so it needs no
#: start-up hold for an earlier instance's commands (`ReachService`, `earlier_commands_s`).
AGENTS_START_WITH_SERVICES: dict[str, dict[str, Any]] = {"reach": {"earlier_commands_s": 0.0}}


def _factories() -> dict[str, Callable[..., Service]]:

    return {"sync": SyncService, "scene": SceneService, "geometry": GeometryService,
            "reasoner": ReasonerService, "reach": ReachService, "command": CommandService}


def build_service(name: str, settings: Settings, **kwargs: Any) -> Service:
    factories = _factories()
    if name not in factories:
        raise ValueError(f"service: expected one of {', '.join(SERVICES)}, got {name!r}")
    return factories[name](settings, **kwargs)


def build_services(settings: Settings, overrides: dict[str, dict[str, Any]] | None = None) -> list[Service]:
    overrides = overrides or {}
    return [build_service(n, settings, **overrides.get(n, {})) for n in SERVICES]
