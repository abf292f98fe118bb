"""Task shutdown that survives Python 3.11's cancellation race."""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
from typing import Any


async def cancel_and_wait(tasks: Sequence[asyncio.Future[Any]], *, rounds: int = 20, period: float = 0.1) -> None:
    """Cancel tasks and wait until they are done, cancelling again if needed.

    Python 3.11's asyncio.wait_for can swallow a cancellation that races with its inner
    future completing (CPython gh-86296); a task inside a library call (aiomqtt's publish
    uses wait_for) may then carry on. Re-cancelling until done makes shutdown reliable.
    """
    pending = {t for t in tasks if not t.done()}
    for _ in range(rounds):
        if not pending:
            break
        for t in pending:
            t.cancel()
        _, pending = await asyncio.wait(pending, timeout=period)
    for t in tasks:
        if t.done() and not t.cancelled():
            t.exception()  # retrieved: a crash was already logged by the task itself
