"""Shared fixtures and helpers for the reach engine tests."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from services.reach.bench import _settings, bench_scene

sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="module")
def lab() -> dict[str, Any]:
    """Gate 4's view of a two-robot scene produced by the geometry gate itself (the
    reach benchmark's scene), and an instant at which it is fresh."""
    scene, poses, t_scene = bench_scene(2, dynamic=False)
    return {"scene": scene, "poses": poses, "now": t_scene + 0.05, "settings": _settings(scene)}
