"""`make test` without Mosquitto, as a user who cannot install it: one line, then a failure."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from tests.conftest import MISSING_MOSQUITTO

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "deploy" / "ensure-mosquitto.sh"


def _as_user(tmp_path: Path, mosquitto_paths: str) -> subprocess.CompletedProcess[str]:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    fake_id = bin_dir / "id"  # a non-root user, whoever runs the tests
    fake_id.write_text("#!/bin/sh\necho 1000\n")
    fake_id.chmod(0o755)
    env = {"PATH": f"{bin_dir}:/usr/bin:/bin", "MOSQUITTO_PATHS": mosquitto_paths}
    return subprocess.run(["sh", str(SCRIPT)], capture_output=True, text=True, env=env, timeout=30)


def test_missing_mosquitto_says_in_one_line_what_to_install_and_fails(tmp_path: Path) -> None:
    proc = _as_user(tmp_path, "")
    assert proc.returncode == 1
    assert proc.stdout == ""
    assert proc.stderr.splitlines() == [MISSING_MOSQUITTO]


def test_installed_mosquitto_passes_silently(tmp_path: Path) -> None:
    binary = tmp_path / "mosquitto"
    binary.write_text("#!/bin/sh\n")
    binary.chmod(0o755)
    proc = _as_user(tmp_path, str(binary))
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, "", "")


def test_the_suite_fails_rather_than_skips_broker_tests_without_mosquitto() -> None:
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT), "MOSQUITTO_PATHS": ""}
    proc = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-rA",
                           "tests/deploy/test_mosquitto.py::test_dev_config_accepts_anonymous_on_loopback"],
                          cwd=ROOT, capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 1, proc.stdout
    assert "mosquitto: MISSING" in proc.stdout  # said in the header, before any test runs
    assert "1 error" in proc.stdout and "skipped" not in proc.stdout
    assert MISSING_MOSQUITTO in proc.stdout
