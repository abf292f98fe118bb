"""Reading the JSON-lines files that other processes are still writing.

A reader can catch the writer mid-line: a regular file gives no atomicity between one
process's write() and another's read(), so the last line may be cut short (seen in CI:
`{"t": ..., "sent": null, "` from the fake ROS 2 robot). Only lines that end in a newline
are complete; the cut one is read on the next poll, once it is whole.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def complete_lines(path: Path) -> list[str]:
    """The lines of `path` that were written whole (a trailing unterminated line is left)."""
    if not path.exists():
        return []
    text = path.read_text()
    whole = text[: text.rfind("\n") + 1]
    return whole.splitlines()


def json_objects(path: Path, *, only_objects: bool = False) -> list[dict[str, Any]]:
    """Every complete line of `path` as JSON; with `only_objects`, lines not starting "{" skipped."""
    return [json.loads(ln) for ln in complete_lines(path)
            if ln.strip() and (not only_objects or ln.startswith("{"))]
