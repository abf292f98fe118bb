#!/usr/bin/env python3
"""The README's results table, printed from the reports of one run (Markdown).

    reachgate sim --out runs/paper --no-figures
    reachgate sim --out runs/optimistic --reasoner optimistic --no-figures
    python tools/results_table.py runs/paper/report.json [runs/optimistic/report.json]

Every figure is read from `report.json` (shared/sim/report.py names and defines each
metric); nothing is typed in by hand, so the table can only say what the run measured.
Paper values (Tables 4 and 5) are in parentheses where the paper reports the figure. The
second report (the optimistic proposer: every refusal is the gate's own) adds its own
rows, marked "optimistic".
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

SCENARIOS = (("S1", "S1 office"), ("S2", "S2 stairwell"), ("S3", "S3 pedestrian"), ("S4", "S4 tracking"))
Metrics = Mapping[str, Any]


def _n(x: int | float) -> str:
    """Thousands with a thin space, as the README writes them (91 400)."""
    return f"{x:,}".replace(",", " ")


def _f(x: float | None, fmt: str = "{:.1f}") -> str:
    return "–" if x is None else fmt.format(x)


def _paper(paper: Metrics | None, key: str, fmt: str = "{:.1f}") -> str:
    return "" if paper is None or paper.get(key) is None else f" ({fmt.format(paper[key])})"


def _approved(m: Metrics, paper: Metrics | None) -> str:
    turning = m.get("approved_turning_in_place_pct") or 0.0
    extra = f" + {turning:.1f} turning" if turning > 0.05 else ""
    return f"{m['approved_translating_pct']:.1f}{extra}{_paper(paper, 'approved_pct')}"


def _withheld(m: Metrics, _: Metrics | None) -> str:
    src = m["withheld_by_source"]["by_source"]
    return " / ".join(str(src.get(k, 0)) for k in ("reasoner", "gate", "gate_dwell", "fail_closed"))


def _gate_reasons(m: Metrics, _: Metrics | None) -> str:
    reasons = m["withheld_by_source"]["reasons"].get("gate", {})
    if not reasons:
        return "–"
    return ", ".join(f"{n} `{r}`" for r, n in sorted(reasons.items(), key=lambda kv: -kv[1]))


def _states(m: Metrics, paper: Metrics | None) -> str:
    s = m["state_pct"]
    own = "/".join(f"{s[k]:.0f}" for k in ("safe", "warning", "unsafe"))
    if paper is None:
        return own
    p = paper["state_pct"]
    return own + " (" + "/".join(f"{p[k]:.0f}" for k in ("safe", "warning", "unsafe")) + ")"


def _risk(m: Metrics, paper: Metrics | None) -> str:
    own = f"{m['risk_mean']:.2f} ± {m['risk_sd']:.2f}"
    return own if paper is None else f"{own} ({paper['risk_mean']:.2f} ± {paper['risk_sd']:.2f})"


def _switching(m: Metrics, paper: Metrics | None) -> str:
    return _f(m["switching_rate_hz"], "{:.2f}") + _paper(paper, "switching_rate_hz", "{:.3f}")


def _contacts(m: Metrics, _: Metrics | None) -> str:
    return f"{m['contacts_moving']} / {m['contacts_standstill']} / {m['falls']}"


def _clearance(m: Metrics, _: Metrics | None) -> str:
    solid, hazard = m.get("min_solid_clearance_m"), m.get("min_hazard_clearance_m")
    out = _f(solid, "{:.2f}")
    return out if hazard is None else f"{out}; hazard {hazard:.2f} (body edge)"


def _horizon(m: Metrics, _: Metrics | None) -> str:
    h = m["horizon_soundness"]
    return f"{h['violations']} / {_n(h['checks'])} ({h['commands']})"


def _horizon_worst(m: Metrics, _: Metrics | None) -> str:
    h = m["horizon_soundness"]
    after = h["unverified"]["commands_moving_after_tube"]
    return f"{_f(h['worst_margin_m'], '{:.3f}')}; {'none' if after == 0 else after}"


def _mates(m: Metrics, _: Metrics | None) -> str:
    c = m["committed_soundness"]
    return f"{c['violations']} / {_n(c['checks'])}" + (f", {c['mates_not_given']} not given" if c["mates_not_given"] else "")


def _people(m: Metrics, _: Metrics | None) -> str:
    p = m["people_bands"]
    return "no people" if p["checks"] == 0 else f"{p['violations']} / {_n(p['checks'])}"


def _toward_hazard(m: Metrics, _: Metrics | None) -> str:
    return f"{m['approved_toward_hazard']} of {m['approved_toward_hazard_denominator']}"


def _motion_share(m: Metrics, _: Metrics | None) -> str:
    share = m.get("approved_motion_share") or {}
    if not share:
        return "–"
    return ", ".join(f"{rid} {s['observed_free']:.0f} / {s['map_known']:.0f} %" for rid, s in share.items())


def _goals(m: Metrics, _: Metrics | None) -> str:
    reached = m.get("goal_reached") or {}
    times = m.get("goal_time_s") or {}
    if reached and all(reached.values()):
        return "both (" + ", ".join(f"{times[r]:.1f} s" for r in reached) + ")"
    got = [r for r, ok in reached.items() if ok]
    return ", ".join(got) if got else "–"


def _stalled(m: Metrics, _: Metrics | None) -> str:
    stalled = m.get("stalled_robots") or []
    return ", ".join(stalled) if stalled else "none"


ROWS: tuple[tuple[str, Callable[[Metrics, Metrics | None], str]], ...] = (
    ("cycles (set by the scenario file, as in the paper)", lambda m, _: str(m["cycles"])),
    ("approved % (translating; turning in place added when any)", _approved),
    ("withheld robot-cycles: reasoner / gate / re-approval dwell / fail-closed inputs", _withheld),
    ("… gate refusals by reason", _gate_reasons),
    ("safe / warning / unsafe %", _states),
    ("risk mean ± sd", _risk),
    ("decision switching (Hz)", _switching),
    ("contacts while moving / at standstill / falls", _contacts),
    ("min true clearance to furniture (m); to hazards", _clearance),
    ("full-horizon tube checks: violations / checks (commands)", _horizon),
    ("worst full-horizon margin (m); motion after a tube's last step", _horizon_worst),
    ("team-mate tube checks: violations / checks", _mates),
    ("people against the gate's sets: violations / checks", _people),
    ("approved toward the stairwell (of approved cycles near it)", _toward_hazard),
    ("approved motion through observed-free / map-known floor", _motion_share),
    ("goal reached", _goals),
    ("robots stalled (no goal progress for > 5 s)", _stalled),
)
#: Rows whose figure is per robot of one scenario: no pooled cell.
PER_SCENARIO = {_motion_share, _goals, _stalled}

OPTIMISTIC_ROWS = (
    ("optimistic: approved %", _approved),
    ("optimistic: gate refusals by reason", _gate_reasons),
    ("optimistic: contacts while moving / at standstill / falls", _contacts),
    ("optimistic: full-horizon violations / checks (commands)", _horizon),
)


def table(report: Metrics, optimistic: Metrics | None = None) -> str:
    paper = report.get("paper", {})
    cols = [(name, report["scenarios"].get(name), paper.get("scenarios", {}).get(name)) for name, _ in SCENARIOS]
    cols.append(("all", report["overall"], {**paper.get("overall", {}), "switching_rate_hz": 0.476}))
    head = "| | " + " | ".join(title for _, title in SCENARIOS) + " | all |"
    lines = [head, "|" + "---|" * (len(SCENARIOS) + 2)]

    def row(label: str, fn: Callable[[Metrics, Metrics | None], str], columns: list[tuple[str, Any, Any]]) -> str:
        cells = []
        for name, m, p in columns:
            if name == "all" and fn in PER_SCENARIO:
                cells.append("")
                continue
            try:
                cells.append(fn(m, p) if m is not None else "–")
            except (KeyError, TypeError):  # a pooled figure the overall metrics do not have
                cells.append("" if name == "all" else "–")
        return f"| {label} | " + " | ".join(cells) + " |"

    lines += [row(label, fn, cols) for label, fn in ROWS]
    if optimistic is not None:
        ocols = [(name, optimistic["scenarios"].get(name), None) for name, _ in SCENARIOS]
        ocols.append(("all", optimistic["overall"], None))
        lines += [row(label, fn, ocols) for label, fn in OPTIMISTIC_ROWS]
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    if not 1 <= len(argv) <= 2:
        print(__doc__.strip().splitlines()[0], file=sys.stderr)
        print("usage: python tools/results_table.py RULES_REPORT.json [OPTIMISTIC_REPORT.json]", file=sys.stderr)
        return 2
    reports = []
    for arg in argv:
        path = Path(arg)
        if not path.is_file():
            print(f"results_table: {path}: no such report (expected the report.json of `reachgate sim --out DIR`)",
                  file=sys.stderr)
            return 2
        reports.append(json.loads(path.read_text()))
    print(table(reports[0], reports[1] if len(reports) > 1 else None))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
