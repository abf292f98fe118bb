"""Shared fixtures: a real Mosquitto on a free loopback port, the fake Ollama server."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from shared.process import free_port, start_mosquitto
from shared.supervisor import stop_processes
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


#: One line, the same as deploy/ensure-mosquitto.sh prints: what to install.
MISSING_MOSQUITTO = ("mosquitto is not installed (the broker tests and 'reachgate up' run it): install it with "
                     "'sudo apt-get install -y mosquitto' (macOS: 'brew install mosquitto') and rerun.")


def mosquitto_installed() -> bool:
    # Where deploy/ensure-mosquitto.sh looks, with the same override (MOSQUITTO_PATHS).
    extra = os.environ.get("MOSQUITTO_PATHS", "/usr/sbin/mosquitto /usr/local/sbin/mosquitto").split()
    return shutil.which("mosquitto") is not None or any(os.access(p, os.X_OK) for p in extra)


def require_mosquitto() -> None:
    """Fail (never skip) a test that needs the broker when it is not installed."""
    if not mosquitto_installed():
        pytest.fail(MISSING_MOSQUITTO, pytrace=False)


@pytest.fixture
def broker(tmp_path: Path) -> Iterator[Broker]:
    require_mosquitto()
    b = Broker(tmp_path)
    b.start()
    try:
        yield b
    finally:
        with contextlib.suppress(Exception):
            b.stop()


def pytest_report_header(config: pytest.Config) -> str:
    return f"mosquitto: {shutil.which('mosquitto') or '/usr/sbin/mosquitto'}" if mosquitto_installed() \
        else f"mosquitto: MISSING - every test marked mqtt will fail. {MISSING_MOSQUITTO}"


def pytest_runtest_setup(item: pytest.Item) -> None:
    # Tests marked mqtt start Mosquitto themselves (fixture or `reachgate up`).
    if item.get_closest_marker("mqtt") is not None:
        require_mosquitto()


def pytest_configure(config: pytest.Config) -> None:
    from shared.logs import configure_logging

    # Plain console lines in captured test output (JSON in files and containers); pytest
    # keeps its own hooks for warnings and uncaught exceptions.
    configure_logging("info", json=False, hooks=False)
