"""Scripted scene backend: replays a list of raw outputs (tests, recorded sessions).

Entries are returned in order and cycled; an entry may be a dict (a parsed model
output), a string (raw text, possibly malformed on purpose), or {"error": REASON} to
simulate a backend failure.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml

from contracts import FrameRef
from services.scene.backends.base import BackendError


class ScriptedSceneBackend:
    name = "scripted"

    def __init__(self, outputs: Iterable[Any]) -> None:
        items = list(outputs)
        if not items:
            raise ValueError("scene.script: expected at least one scripted output")
        self._cycle = itertools.cycle(items)
        self.calls = 0

    @classmethod
    def from_file(cls, path: Path) -> ScriptedSceneBackend:
        data = yaml.safe_load(Path(path).read_text())
        if not isinstance(data, list):
            raise ValueError(f"scene.script: {path} must contain a list of outputs")
        return cls(data)

    async def interpret(self, jpeg: bytes, frame: FrameRef) -> str | dict[str, Any]:
        self.calls += 1
        item = next(self._cycle)
        if isinstance(item, dict) and set(item) == {"error"}:
            raise BackendError(str(item["error"]), "scripted failure")
        return item
