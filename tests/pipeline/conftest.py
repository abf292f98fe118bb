from __future__ import annotations

from collections.abc import AsyncIterator, Callable
from typing import Any

import pytest

from shared.stack import SERVICES
from tests.pipeline.harness import Stack


@pytest.fixture(params=["memory", pytest.param("mqtt", marks=pytest.mark.mqtt)])
def bus_kind(request: pytest.FixtureRequest) -> str:
    return str(request.param)


@pytest.fixture
async def make_stack(bus_kind: str, request: pytest.FixtureRequest) -> AsyncIterator[Callable[..., Any]]:
    stacks: list[Stack] = []
    url = None
    if bus_kind == "mqtt":
        url = request.getfixturevalue("broker").url

    async def make(settings: Any, *, services: tuple[str, ...] = SERVICES, **kwargs: Any) -> Stack:
        stack = Stack(settings, bus_kind=bus_kind, broker_url=url, **kwargs)
        stacks.append(stack)
        await stack.start(services=services)
        return stack

    yield make
    for s in stacks:
        await s.stop()
