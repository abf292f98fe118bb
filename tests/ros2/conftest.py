"""DDS on loopback only: a domain id per test, Cyclone restricted to `lo`, no multicast."""

from __future__ import annotations

import os
import random
from collections.abc import Iterator

import pytest

#: Unicast discovery among participants on this machine only (docs/integrators.md).
LOOPBACK_ONLY = (
    "<CycloneDDS><Domain id='any'><General><Interfaces><NetworkInterface name='lo'/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<MaxAutoParticipantIndex>60</MaxAutoParticipantIndex><Peers><Peer address='127.0.0.1'/></Peers>"
    "</Discovery></Domain></CycloneDDS>"
)


@pytest.fixture
def dds_domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """A DDS domain id no other test run is likely to use, with loopback-only transport
    for this process and its children (Cyclone reads CYCLONEDDS_URI per new domain)."""
    pytest.importorskip("cyclonedds", reason="cyclonedds is not installed: pip install -e '.[ros2]'")
    monkeypatch.setenv("CYCLONEDDS_URI", LOOPBACK_ONLY)
    yield random.Random(os.getpid() ^ id(monkeypatch)).randrange(100, 230)
