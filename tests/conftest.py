"""Shared fixtures: a real Mosquitto on a free loopback port, the fake Ollama server."""

from __future__ import annotations

import contextlib
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from shared.process import free_port, start_mosquitto, stop_processes
from tests.fakes.ollama_server import fake_ollama  # noqa: F401  (registers the fixture)


class Broker:
    """A Mosquitto process the test may stop and start again on the same port."""

    def __init__(self, workdir: Path) -> None:
        self.workdir = workdir
        self.port = free_port()
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"mqtt://127.0.0.1:{self.port}"

    def start(self) -> None:
        self.proc = start_mosquitto(self.port, self.workdir)

    def stop(self) -> None:
        if self.proc is not None:
            stop_processes([self.proc], timeout=3.0)
            self.proc = None


@pytest.fixture
def broker(tmp_path: Path) -> Iterator[Broker]:
    if shutil.which("mosquitto") is None and not Path("/usr/sbin/mosquitto").exists():
        pytest.fail("mosquitto is not installed: run `make test` (it installs it) or apt-get install mosquitto")
    b = Broker(tmp_path)
    b.start()
    try:
        yield b
    finally:
        with contextlib.suppress(Exception):
            b.stop()


def pytest_configure(config: pytest.Config) -> None:
    from shared.logs import configure_logging

    # Plain console lines in captured test output (JSON in files and containers); pytest
    # keeps its own hooks for warnings and uncaught exceptions.
    configure_logging("info", json=False, hooks=False)
