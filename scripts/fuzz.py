"""Long fuzz of every gate input: `python scripts/fuzz.py [--n 20000] [--seeds 5] [--mqtt]`.

Runs `tests/fuzz/run.py:fuzz_stack` once per seed (in-memory bus, or a Mosquitto started
here on a free loopback port with `--mqtt`) and prints one JSON line per run plus a
summary; exits 1 when any run reports a problem (a dead service, an uncounted rejection,
a SAFE command, a pinned gate or a locked-out stream). Needs the test extras (hypothesis
is not used here, only the same hostile generators). Run from the repository root.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=20_000, help="hostile messages per run")
    p.add_argument("--seeds", type=int, default=3, help="runs, seeds 0..N-1")
    p.add_argument("--mqtt", action="store_true", help="on a Mosquitto started here, not the in-memory bus")
    p.add_argument("--pace", type=float, default=0.0005, help="seconds between publishes on Mosquitto")
    args = p.parse_args(argv)
    if args.n <= 0 or args.seeds <= 0:
        p.error("--n and --seeds: expected positive integers")
    logging.disable(logging.WARNING)
    from shared.process import free_port, start_mosquitto
    from shared.supervisor import stop_processes
    from tests.fuzz.run import fuzz_stack

    broker = None
    url = None
    if args.mqtt:
        port = free_port()
        broker = start_mosquitto(port, Path(tempfile.mkdtemp(prefix="reachgate-fuzz-")))
        url = f"mqtt://127.0.0.1:{port}"
    failed = 0
    total = 0
    try:
        for seed in range(args.seeds):
            t0 = time.monotonic()
            report = asyncio.run(fuzz_stack(n=args.n, seed=seed, bus_kind="mqtt" if args.mqtt else "memory",
                                            broker_url=url, pace_s=args.pace if args.mqtt else 0.0))
            problems = report.problems(delivery=0.99 if args.mqtt else 1.0)
            failed += bool(problems)
            total += sum(report.sent.values())
            print(json.dumps({"seed": seed, "sent": sum(report.sent.values()), "by_topic": dict(report.sent),
                              "refused_valid": len(report.refused_valid), "safe_commands": report.safe_commands,
                              "safe_decisions": report.safe_decisions, "rss_growth_mb": round(report.rss_growth_mb, 1),
                              "wall_s": round(time.monotonic() - t0, 1), "problems": problems}), flush=True)
    finally:
        if broker is not None:
            stop_processes([broker])
    print(f"fuzz: {args.seeds} run(s), {total} hostile messages, {failed} run(s) with problems")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
