"""Small hand-built scenes for the render and interpreter tests."""

from __future__ import annotations

from typing import Any

from shared.sim import Scenario, parse_scenario

CAMERA = {"fx": 380.0, "fy": 380.0, "mount_xyz": [0.28, 0.0, 0.36], "mount_ypr": [0.0, 0.10, 0.0]}


def scene(objects: list[dict[str, Any]] | None = None, pedestrians: list[dict[str, Any]] | None = None,
          walls: list[dict[str, Any]] | None = None, doors: list[dict[str, Any]] | None = None,
          start: tuple[float, float, float] = (0.0, 0.0, 0.0), **over: Any) -> Scenario:
    data: dict[str, Any] = {
        "name": "T", "cycles": 30, "seed": 3,
        "floor": [{"polygon": [[-4, -4], [6, -4], [6, 4], [-4, 4]]}],
        "walls": walls if walls is not None else [
            {"segment": [[6.0, -4.0], [6.0, -0.5]]}, {"segment": [[6.0, 0.5], [6.0, 4.0]]},
        ],
        "doors": doors if doors is not None else [
            {"name": "exit", "segment": [[6.0, -0.5], [6.0, 0.5]], "open": True, "goal": True},
        ],
        "objects": objects or [],
        "pedestrians": pedestrians or [],
        "robots": [{"id": "go2", "platform": "go2", "camera": True, "calibration": CAMERA,
                    "start": {"x": start[0], "y": start[1], "theta": start[2]}, "goal": [6.5, 0.0]}],
        **over,
    }
    return parse_scenario(data)


def clear_view() -> Scenario:
    """A person, a chair and a cabinet in clear view, with an open door behind them."""
    return scene(
        objects=[
            {"name": "chair_1", "kind": "chair", "center": [2.4, -0.8], "size": [0.5, 0.5], "height": 0.9, "yaw": 0.3},
            {"name": "cabinet_1", "kind": "cabinet", "center": [4.8, 2.2], "size": [1.0, 0.5], "height": 1.3},
        ],
        pedestrians=[{"name": "p1", "waypoints": [[3.5, 0.6]], "speed": 0.0}],
    )
