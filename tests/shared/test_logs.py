"""Every log line of a reachgate process is one JSON object, whoever wrote it."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from shared.logs import configure_logging

ROOT = Path(__file__).resolve().parents[2]

# paho's network thread logs through stdlib logging while the service logs through
# structlog: both at once, plus a warning and uncaught exceptions in a thread and in main.
_PROCESS = textwrap.dedent("""
    import logging, threading, warnings
    from shared.logs import configure_logging, get_logger
    configure_logging("info")
    log = get_logger("reachgate.sync", service="sync", instance="0")
    paho = logging.getLogger("reachgate.agent.transport")

    def network_thread():
        for i in range(3000):
            paho.warning("disconnected (%s); paho reconnects", "x" * (i % 97))

    t = threading.Thread(target=network_thread, name="paho-loop")
    t.start()
    for i in range(3000):
        log.info("item_dropped", i=i, counters={"dropped.frame_superseded": i, "pad": "y" * (i % 89)})
    t.join()
    warnings.warn("a deprecation the user should see")

    def crash():
        raise RuntimeError("handler thread died")

    t = threading.Thread(target=crash, name="worker")
    t.start()
    t.join()
    raise ValueError("main died")
""")


def _json_lines(text: str) -> list[dict]:
    lines = text.splitlines()
    assert lines, "no log output"
    out = []
    for n, line in enumerate(lines, 1):
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            pytest.fail(f"line {n} is not one JSON object: {line[:200]!r}")
    return out


def test_stdlib_and_structlog_from_two_threads_give_only_json_lines() -> None:
    proc = subprocess.run([sys.executable, "-c", _PROCESS], cwd=ROOT, capture_output=True, text=True,
                          timeout=60, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 1  # the uncaught ValueError still ends the process
    assert proc.stdout == ""
    records = _json_lines(proc.stderr)
    events = [r["event"] for r in records]
    assert events.count("item_dropped") == 3000
    assert sum(e.startswith("disconnected (") for e in events) == 3000
    dropped = next(r for r in records if r["event"] == "item_dropped")
    assert dropped["service"] == "sync" and dropped["logger"] == "reachgate.sync"
    assert dropped["level"] == "info" and dropped["timestamp"].endswith("Z")
    paho = next(r for r in records if r["event"].startswith("disconnected"))
    assert paho["logger"] == "reachgate.agent.transport" and paho["level"] == "warning"
    assert any(r["logger"] == "py.warnings" and "deprecation the user should see" in r["event"] for r in records)
    thread_crash = next(r for r in records if r["event"] == "uncaught_exception_in_thread")
    assert thread_crash["thread_name"] == "worker" and "handler thread died" in thread_crash["exception"]
    main_crash = next(r for r in records if r["event"] == "uncaught_exception")
    assert main_crash["level"] == "critical" and "ValueError: main died" in main_crash["exception"]


def test_file_sink_holds_json_lines_and_the_console_stays_quiet(tmp_path: Path) -> None:
    code = textwrap.dedent(f"""
        import logging
        from pathlib import Path
        from shared.logs import configure_logging, get_logger
        configure_logging("info", file=Path({str(tmp_path / "logs" / "run.log")!r}))
        get_logger("reachgate.reach").warning("gate_failure", reason="stale_scene")
        logging.getLogger("aiomqtt").info("connected")
        get_logger("reachgate.reach").debug("below the level")
    """)
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=30,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "" and proc.stderr == ""
    records = _json_lines((tmp_path / "logs" / "run.log").read_text())
    assert [r["event"] for r in records] == ["gate_failure", "connected"]
    assert records[0]["reason"] == "stale_scene"


def test_unknown_level_names_the_setting() -> None:
    with pytest.raises(ValueError, match="log_level: expected one of debug/info/warning/error, got 'loud'"):
        configure_logging("loud", hooks=False)
