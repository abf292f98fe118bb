"""structlog configuration: JSON lines for files and containers, readable on a terminal."""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Any

import structlog


def configure_logging(level: str = "info", *, json: bool | None = None, file: Path | None = None) -> None:
    """Route structlog and stdlib logging to stderr (or `file`) as JSON or console lines."""
    lvl = getattr(logging, level.upper(), None)
    if not isinstance(lvl, int):
        raise ValueError(f"log_level: expected one of debug/info/warning/error, got {level!r}")
    stream: Any = open(file, "a", buffering=1) if file is not None else sys.stderr  # noqa: SIM115
    if json is None:
        json = file is not None or not stream.isatty()
    renderer: Any = (structlog.processors.JSONRenderer() if json else
                      structlog.dev.ConsoleRenderer(colors=False, exception_formatter=structlog.dev.plain_traceback))
    structlog.configure(
        processors=[
            structlog.contextvars.merge_contextvars,
            structlog.processors.add_log_level,
            structlog.processors.TimeStamper(fmt="iso", utc=True),
            structlog.processors.format_exc_info,
            renderer,
        ],
        wrapper_class=structlog.make_filtering_bound_logger(lvl),
        logger_factory=structlog.PrintLoggerFactory(stream),
        cache_logger_on_first_use=False,
    )
    logging.basicConfig(level=max(lvl, logging.INFO), stream=stream, force=True,
                        format="%(asctime)s %(levelname)s %(name)s %(message)s")


def get_logger(name: str, **bound: Any) -> Any:
    return structlog.get_logger(name).bind(**bound)
