"""Logging for every reachgate process: one JSON object per line, whoever logs.

structlog (the services' own records) and the standard library's `logging` (paho's
network thread, aiomqtt, asyncio, `warnings`) end in the same `logging` handlers, each
record rendered by structlog's `ProcessorFormatter`. A handler writes a whole line under
its own lock, so a record from another thread can never land inside a line (the old
setup wrote structlog's lines with `print` and stdlib's through a second handler on the
same stream: a paho line could split a JSON line). Uncaught exceptions, in the main
thread or any other, and "exception ignored" reports are logged the same way instead
of being written raw to stderr.

Sinks: `file` gets JSON lines; `console` (stderr) gets JSON lines unless it is a
terminal (readable lines there) or `json` says otherwise. Never log secrets: settings
keep passwords as `SecretStr`.
"""

from __future__ import annotations

import logging
import sys
import threading
from pathlib import Path
from types import TracebackType
from typing import Any, TextIO

import structlog

#: Applied to structlog's records and to foreign (stdlib) records alike.
_PRE_CHAIN: list[Any] = [
    structlog.contextvars.merge_contextvars,
    structlog.stdlib.add_log_level,
    structlog.stdlib.add_logger_name,
    structlog.processors.TimeStamper(fmt="iso", utc=True),
]

#: Handlers this module installed (replaced on every call, never anyone else's).
_OURS: list[logging.Handler] = []


def log_level(level: str) -> int:
    lvl = logging.getLevelName(level.upper()) if isinstance(level, str) else None
    if not isinstance(lvl, int):
        raise ValueError(f"log_level: expected one of debug/info/warning/error, got {level!r}")
    return lvl


#: Foreign records also carry their `extra={...}` fields.
_FOREIGN_CHAIN: list[Any] = [*_PRE_CHAIN, structlog.stdlib.ExtraAdder()]


def json_formatter() -> logging.Formatter:
    return structlog.stdlib.ProcessorFormatter(
        foreign_pre_chain=_FOREIGN_CHAIN,
        processors=[structlog.stdlib.ProcessorFormatter.remove_processors_meta,
                    structlog.processors.format_exc_info,
                    structlog.processors.JSONRenderer(sort_keys=False)],
    )


def console_formatter() -> logging.Formatter:
    return structlog.stdlib.ProcessorFormatter(
        foreign_pre_chain=_FOREIGN_CHAIN,
        processors=[structlog.stdlib.ProcessorFormatter.remove_processors_meta,
                    structlog.dev.ConsoleRenderer(colors=False, exception_formatter=structlog.dev.plain_traceback)],
    )


def configure_logging(
    level: str = "info",
    *,
    json: bool | None = None,
    file: Path | None = None,
    console: bool | None = None,
    stream: TextIO | None = None,
    hooks: bool = True,
) -> None:
    """Route structlog and stdlib logging to `file` and/or the console.

    `console` defaults to "only when no file is given"; `stream` is the console stream
    (stderr). `json` forces the console format (default: JSON unless a terminal). With
    `hooks`, uncaught exceptions and Python warnings are logged too.
    """
    lvl = log_level(level)
    root = logging.getLogger()
    for h in _OURS:
        root.removeHandler(h)
        h.close()
    _OURS.clear()
    for h in list(root.handlers):  # basicConfig's or an earlier call's plain handlers
        if type(h) is logging.StreamHandler:
            root.removeHandler(h)
    if file is not None:
        file = Path(file)
        file.parent.mkdir(parents=True, exist_ok=True)
        fh = logging.FileHandler(file, mode="a", encoding="utf-8")
        fh.setFormatter(json_formatter())
        _OURS.append(fh)
    if console if console is not None else file is None:
        out = stream if stream is not None else sys.stderr
        as_json = json if json is not None else not _isatty(out)
        sh = logging.StreamHandler(out)
        sh.setFormatter(json_formatter() if as_json else console_formatter())
        _OURS.append(sh)
    for h in _OURS:
        root.addHandler(h)
    if not _OURS:
        root.addHandler(_null)
        _OURS.append(_null)
    root.setLevel(lvl)
    # Libraries' chatter below warning stays out unless asked for.
    for name in ("paho", "aiomqtt", "asyncio", "httpx", "httpcore"):
        logging.getLogger(name).setLevel(max(lvl, logging.INFO))
    structlog.configure(
        processors=[*_PRE_CHAIN, structlog.processors.StackInfoRenderer(),
                    structlog.stdlib.ProcessorFormatter.wrap_for_formatter],
        wrapper_class=structlog.make_filtering_bound_logger(lvl),
        logger_factory=structlog.stdlib.LoggerFactory(),
        cache_logger_on_first_use=False,
    )
    if hooks:
        _install_hooks()


_null = logging.NullHandler()


def _isatty(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def _install_hooks() -> None:
    logging.captureWarnings(True)
    crash = structlog.get_logger("reachgate.crash")

    def on_uncaught(kind: type[BaseException], exc: BaseException, tb: TracebackType | None) -> None:
        if issubclass(kind, KeyboardInterrupt):
            sys.__excepthook__(kind, exc, tb)
            return
        crash.critical("uncaught_exception", exc_info=(kind, exc, tb))

    def on_thread(args: threading.ExceptHookArgs) -> None:
        if args.exc_type is SystemExit or args.exc_value is None:
            return
        crash.critical("uncaught_exception_in_thread", thread_name=getattr(args.thread, "name", None),
                       exc_info=(args.exc_type, args.exc_value, args.exc_traceback))

    def on_unraisable(u: Any) -> None:
        info = (u.exc_type, u.exc_value, u.exc_traceback) if u.exc_value is not None else None
        crash.error("exception_ignored", where=repr(u.object), detail=u.err_msg, exc_info=info)

    sys.excepthook = on_uncaught
    threading.excepthook = on_thread
    sys.unraisablehook = on_unraisable


def get_logger(name: str, **bound: Any) -> Any:
    return structlog.get_logger(name).bind(**bound)
