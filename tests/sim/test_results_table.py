"""`tools/results_table.py`: the README's results table is printed from a run's report.

The table must say what the run measured: a short S3 run's own figures appear in its
cells, a changed figure changes the table, and a missing report is a named error.
"""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from pathlib import Path

import pytest

from shared.sim.report import build_report
from shared.sim.runner import run_scenario, sim_settings
from shared.sim.scenario import load_scenario

pytestmark = pytest.mark.sim_clock

TOOL = Path(__file__).resolve().parents[2] / "tools" / "results_table.py"


def _table(*reports: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(TOOL), *map(str, reports)], capture_output=True, text=True, check=False)


def test_the_table_shows_the_runs_own_figures(tmp_path: Path) -> None:
    sc = load_scenario("S3")
    run = asyncio.run(run_scenario(sc, settings=sim_settings(sc), cycles=int(3 * sc.rate_hz), keep_frames=0))
    report = build_report([run])
    path = tmp_path / "report.json"
    path.write_text(json.dumps(report, default=str))
    out = _table(path)
    assert out.returncode == 0, out.stderr
    rows = {line.split(" | ")[0].lstrip("| "): line for line in out.stdout.splitlines()}
    m = report["scenarios"]["S3"]
    assert f"{m['approved_translating_pct']:.1f} (47.7)" in rows["approved % (translating; turning in place added when any)"]
    h = m["horizon_soundness"]
    assert f"{h['violations']} / " in rows["full-horizon tube checks: violations / checks (commands)"]
    assert f"{m['switching_rate_hz']:.2f}" in rows["decision switching (Hz)"]
    # A run that measured a contact says so: the table is read, never typed in.
    m["contacts_moving"] = 3
    path.write_text(json.dumps(report, default=str))
    contacts = next(line for line in _table(path).stdout.splitlines() if line.startswith("| contacts while moving"))
    assert contacts.split(" | ")[3] == "3 / 0 / 0"


def test_a_missing_report_is_a_named_error(tmp_path: Path) -> None:
    out = _table(tmp_path / "nope.json")
    assert out.returncode == 2 and "nope.json: no such report" in out.stderr
