"""The robot agent's paho transport never holds the event loop while messages wait: a
flood on the command topic cannot keep the watchdog from stopping the robot."""

from __future__ import annotations

import asyncio
import contextlib

from contracts import topics as T
from services.agent.transport import PahoBus
from shared.bus import Message


async def test_dispatch_gives_the_loop_back_between_queued_messages():
    bus = PahoBus(url="mqtt://127.0.0.1:9", client_id="agent-test")  # never connects
    # What `start` sets up, without paho's network thread: the queue paho's thread fills.
    bus._loop, bus._queue = asyncio.get_running_loop(), asyncio.Queue()
    handled: list[Message] = []

    async def refuse(msg: Message) -> None:  # returns without suspending, as a refusal does
        handled.append(msg)
    await bus.subscribe(T.command("svea"), refuse)
    for _ in range(100):
        bus._queue.put_nowait(Message(T.command("svea"), b"not a command", False))
    dispatch = asyncio.create_task(bus._dispatch())
    try:
        await asyncio.sleep(0)  # another task (the watchdog) wants the loop once
        assert 0 < len(handled) <= 2  # it got it after at most the message in hand
        for _ in range(200):
            await asyncio.sleep(0)
        assert len(handled) == 100  # and every message is still handled
    finally:
        dispatch.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await dispatch
