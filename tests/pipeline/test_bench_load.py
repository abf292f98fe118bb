"""`reachgate bench load` runs the services as processes and prints the numbers it promises."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.mqtt, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]


def test_bench_load_prints_the_promised_keys_from_a_real_stack(tmp_path: Path):
    out = subprocess.run([sys.executable, "-m", "shared.cli", "bench", "load", "--robots", "3", "--seconds", "4",
                          "--json", "--workdir", str(tmp_path)], cwd=ROOT, capture_output=True,
                         text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout.strip().splitlines()[-1])
    for key in ("robots", "decision_rate_hz", "gate_p50_ms", "e2e_p50_ms", "e2e_p99_ms", "rss_growth_pct",
                "lost_commands", "in_time_pct"):
        assert key in res, key
    assert res["robots"] == 3
    assert res["decision_rate_hz"] > 0 and res["e2e_p50_ms"] > 0  # decisions flowed to every robot
    assert res["decision_rate_min_hz"] > 0
    # The team drives: the load is the gate's work for moving robots, not for a team that
    # waits (before the hall was the bench's site map, every SVEA waited on
    # `unobserved_space` and this was 0).
    assert res["translating_pct"] > 20.0, res["withheld"]
    assert "unobserved_space" not in res["withheld"], res["withheld"]
    # Where decisions would be lost: the sync gate's packets were seen and reach decided
    # most of them (3 robots: the machine is not the limit); drops are named counters.
    assert res["synced_hz"] > 10.0 and res["synced_decided_pct"] > 50.0, res
    assert all("/dropped." in k for k in res["dropped"]), res["dropped"]
    # The robots' agents and every service ran as separate processes with their own logs.
    for name in ("sync", "scene", "geometry", "reasoner", "reach", "command", "robots"):
        assert (tmp_path / f"{name}.log").exists(), name


def test_bench_load_refuses_a_bad_team_size():
    out = subprocess.run([sys.executable, "-m", "shared.cli", "bench", "load", "--robots", "0"], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--robots: expected at least 1" in out.stderr
