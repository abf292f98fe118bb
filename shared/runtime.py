"""Service runtime: what every gate shares so that each gate is only its decision.

A service subclasses `Service`, declares its subscriptions in `setup`, and may run a
loop in `run`. The runtime gives it a `ServiceContext` with:
- `subscribe(filter, handler, model=...)`: payloads are validated against the contract
  at the boundary; an invalid payload (`invalid_payload`) or a handler exception
  (`handler_error`) is logged, counted and published as a HOLD FailureEvent, and
  isolated (one bad message never kills a service); with `latest_only=True` the handler
  runs on the newest message only (older undelivered ones are replaced and counted as
  `dropped.superseded.<topic>`), so a slow handler never works through a backlog;
- `mailbox(filter, ...)`: the same latest-only delivery for a service whose own loop
  takes the newest message when it is ready for one (the scene workers);
- the main loop (`run`) is supervised: an exception in it is a HOLD (`run_error`) and
  the loop starts again;
- `publish(topic, contract)`: counted; a failed publish is logged and counted, and one
  refused as too large for the broker is a HOLD (`payload_too_large`);
- `fail(...)`: the fail-closed path: a FailureEvent with a conservative directive, a log
  line and a counter, every time;
- a heartbeat on `reachgate/health/<service>/<instance>` with the counters (retained;
  the Last Will marks that instance offline, and only that instance).
Shutdown: SIGTERM/SIGINT cancel the services, which publish a final `stopping` health.
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
from collections import Counter
from collections.abc import Awaitable, Callable, Sequence
from typing import Any, ClassVar, Generic, Literal, TypeVar

from contracts import Contract, FailureEvent, Health
from contracts import topics as T
from shared.bus import Bus, BusError, Message, PayloadTooLarge, Will
from shared.clock import Clock
from shared.logs import get_logger
from shared.tasks import cancel_and_wait

C = TypeVar("C", bound=Contract)
T_item = TypeVar("T_item")


class ServiceContext:
    def __init__(self, *, name: str, instance: str, bus: Bus, clock: Clock) -> None:
        self.name = name
        self.instance = instance
        self.bus = bus
        self.clock = clock
        self.counters: Counter[str] = Counter()
        self.log = get_logger(f"reachgate.{name}", service=name, instance=instance)
        self._tasks: list[asyncio.Task[Any]] = []
        #: Set by `start_service`: the service's `teardown`, run by `stop_service`.
        self.teardown: Callable[[], Awaitable[None]] | None = None

    def count(self, key: str, n: int = 1) -> None:
        self.counters[key] += n

    def refused(self, reason: str, **fields: Any) -> bool:
        """Count a refusal (`rejected.<reason>`) and log it; a repeated reason is logged
        for its first 10 occurrences and then every 100th (a hold at 30 Hz must not flood
        the log). True when this one was logged."""
        key = f"rejected.{reason}"
        n = self.counters[key]
        self.counters[key] += 1
        if n < 10 or n % 100 == 0:
            self.log.warning(reason, occurrence=n + 1, **fields)
            return True
        return False

    async def subscribe(
        self,
        topic_filter: str,
        handler: Callable[[Any, Message], Awaitable[None]],
        *,
        model: type[Contract] | None = None,
        decode: Callable[[bytes], Any] | None = None,
        latest_only: bool = False,
    ) -> None:
        """Validate each payload with `model` (or `decode`), then call handler(value, msg).

        `latest_only=True`, for inputs where only the newest message (per topic) matters:
        the bus's delivery only decodes the message and puts it in a `Mailbox` (so the bus
        never queues behind a slow handler, on either bus), and one worker task of this
        service takes the newest message and runs the handler, one message at a time and
        in arrival order. A message replaced before the worker took it is counted as
        `dropped.superseded.<topic>`; the newest is never dropped, and a message that
        arrives while the handler runs is handled right after it. Invalid payloads and
        handler errors are refused per message exactly as without the option.
        """
        decoder = _decoder(model, decode)
        if not latest_only:
            async def on_message(msg: Message) -> None:
                ok, value = await self._decode(decoder, msg)
                if ok:
                    await self._handle(handler, value, msg)

            await self.bus.subscribe(topic_filter, on_message)
            return
        box = await self.mailbox(topic_filter, model=model, decode=decode)

        async def work() -> None:
            while True:
                try:
                    value, msg = await box.take()
                    await self._handle(handler, value, msg)
                except asyncio.CancelledError:
                    raise
                except Exception as exc:  # the refusal itself failed: the worker must live on
                    self.count("rejected.mailbox_error")
                    self.log.exception("mailbox_error", topic=topic_filter, error=_short(exc))

        self.spawn(work(), f"latest[{box.name}]")

    async def mailbox(
        self,
        topic_filter: str,
        *,
        model: type[Contract] | None = None,
        decode: Callable[[bytes], Any] | None = None,
    ) -> Mailbox:
        """Subscribe with latest-only delivery into a `Mailbox` the service takes from."""
        box = Mailbox(self, topic_filter)
        decoder = _decoder(model, decode)

        async def offer(msg: Message) -> None:
            ok, value = await self._decode(decoder, msg)
            if ok:
                box.offer(value, msg)

        await self.bus.subscribe(topic_filter, offer)
        return box

    async def _decode(self, decoder: Callable[[bytes], Any], msg: Message) -> tuple[bool, Any]:
        try:
            return True, decoder(msg.payload)
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # any decoder failure is an invalid payload, not a crash
            await self._refuse_message("invalid_payload", msg, exc)
            return False, None

    async def _handle(self, handler: Callable[[Any, Message], Awaitable[None]], value: Any, msg: Message) -> None:
        try:
            await handler(value, msg)
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            await self._refuse_message("handler_error", msg, exc, traceback=True)

    async def _refuse_message(self, reason: str, msg: Message, exc: BaseException, *, traceback: bool = False) -> None:
        """A message this service could not use: counted, logged, and a published HOLD.

        The directive tells the command service (and through it every robot) that a gate
        is not working from its inputs; the service itself keeps running. Log lines for a
        repeated reason are rate-limited; the event and the counter never are.
        """
        n = self.counters[f"rejected.{reason}"]
        log = n < 10 or n % 100 == 0
        if log:
            (self.log.exception if traceback else self.log.warning)(reason, topic=msg.topic, error=_short(exc))
        await self.fail(reason, detail=f"{msg.topic}: {type(exc).__name__}: {_short(exc)}", log=False)

    async def publish(self, topic: str, message: Contract | bytes, *, retain: bool = False) -> bool:
        payload = message if isinstance(message, bytes) else message.to_bytes()
        try:
            await self.bus.publish(topic, payload, retain=retain)
        except PayloadTooLarge as exc:
            # The output could not leave: downstream works on an older input, so say so.
            self.count("publish_failed")
            if not T.kind_of(topic).startswith("events."):
                await self.fail("payload_too_large", detail=str(exc))
            return False
        except BusError as exc:
            self.count("publish_failed")
            self.log.warning("publish_failed", topic=topic, error=str(exc))
            return False
        self.count(f"published.{T.kind_of(topic)}")
        return True

    async def fail(
        self,
        reason: str,
        *,
        detail: str = "",
        directive: Literal["HOLD", "STOP"] = "HOLD",
        cycle_id: int | None = None,
        robots: Sequence[str] = (),
        frame_stamp: float | None = None,
        log: bool = True,
    ) -> FailureEvent:
        """Fail closed: publish the directive, count it, and log it.

        `log=False` is for a caller that rate-limits repeats of a reason it already logged;
        the event and the counter are never skipped.
        """
        event = FailureEvent(
            stage=self.name if self.name in _STAGES else "runtime",
            reason=reason,
            detail=detail[:500],
            directive=directive,
            stamp=self.clock.now(),
            cycle_id=cycle_id,
            robots=list(robots),
            frame_stamp=frame_stamp,
        )
        self.count(f"rejected.{reason}")
        if log:
            self.log.warning("gate_failure", reason=reason, directive=directive, detail=detail[:200],
                             cycle_id=cycle_id, robots=list(robots))
        await self.publish(T.events(event.stage), event)
        return event

    def spawn(self, coro: Awaitable[Any], name: str) -> asyncio.Task[Any]:
        task = asyncio.ensure_future(coro)
        task.set_name(f"{self.name}[{self.instance}].{name}")
        self._tasks.append(task)
        return task

    def health(self, status: Literal["starting", "ok", "degraded", "stopping", "offline"]) -> Health:
        return Health(service=self.name, instance=self.instance, stamp=self.clock.now(),
                      status=status, counters=dict(self.counters))

    async def cancel_tasks(self) -> None:
        await cancel_and_wait(self._tasks)
        self._tasks.clear()


_STAGES = {"sync", "scene", "geometry", "reasoner", "reach", "command", "agent"}


def _decoder(model: type[Contract] | None, decode: Callable[[bytes], Any] | None) -> Callable[[bytes], Any]:
    if model is not None:
        return model.from_bytes
    if decode is not None:
        return decode
    return lambda payload: payload


def mailbox_name(topic_filter: str) -> str:
    """Counter name of a subscription's mailbox: the filter as `topics.kind_of` writes a
    topic, without a shared-subscription prefix (`$share/g/reachgate/pipeline/frame` →
    `pipeline.frame`)."""
    parts = topic_filter.split("/")
    if parts[0] == "$share" and len(parts) > 2:
        topic_filter = "/".join(parts[2:])
    return T.kind_of(topic_filter)


def _short(exc: BaseException) -> str:
    text = str(exc).replace("\n", " | ")
    return text[:300]


class Service:
    """Base of every gate. Subclasses set `name` and implement `setup` (and maybe `run`)."""

    name: ClassVar[str] = "service"
    heartbeat_s: ClassVar[float] = 1.0
    #: Set by the runtime before `setup`; handlers use it for clock, bus, log, counters.
    ctx: ServiceContext

    async def setup(self, ctx: ServiceContext) -> None:
        """Subscribe to inputs. Called once after the bus is connected."""

    async def run(self, ctx: ServiceContext) -> None:
        """Main loop, if the service has one (periodic gates). Default: nothing."""
        await asyncio.Event().wait()

    async def teardown(self, ctx: ServiceContext) -> None:
        """Last words on a clean stop: called after the service's tasks are cancelled and
        before its bus closes (the robot agent commands its stop here). Default: nothing."""


def offline_will(name: str, instance: str) -> Will:
    h = Health(service=name, instance=instance, stamp=0.0, status="offline")
    return Will(topic=T.health(name, instance), payload=h.to_bytes(), retain=True)


async def _heartbeat(ctx: ServiceContext, period: float) -> None:
    while True:
        await ctx.publish(T.health(ctx.name, ctx.instance), ctx.health("ok"), retain=True)
        await ctx.clock.sleep(period)


#: Pause before a crashed main loop is started again (s).
RESTART_DELAY_S = 0.2


async def _supervised(service: Service, ctx: ServiceContext) -> None:
    """Run the service's main loop; an exception in it is a published HOLD, and the loop
    is started again (the service keeps running, DESIGN rule 1)."""
    while True:
        try:
            await service.run(ctx)
            return
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            ctx.log.exception("run_error", error=_short(exc))
            await ctx.fail("run_error", detail=f"{type(exc).__name__}: {_short(exc)}", log=False)
            await ctx.clock.sleep(RESTART_DELAY_S)


async def start_service(service: Service, *, bus: Bus, clock: Clock, instance: str = "0",
                        heartbeat: bool = True) -> ServiceContext:
    """Connect, set up and launch one service's tasks; returns its context."""
    ctx = ServiceContext(name=service.name, instance=instance, bus=bus, clock=clock)
    service.ctx = ctx
    ctx.teardown = lambda: service.teardown(ctx)
    await bus.start()
    await service.setup(ctx)
    if heartbeat:
        ctx.spawn(_heartbeat(ctx, service.heartbeat_s), "heartbeat")
    ctx.spawn(_supervised(service, ctx), "run")
    ctx.log.info("service_started")
    return ctx


async def stop_service(ctx: ServiceContext) -> None:
    await ctx.cancel_tasks()
    if ctx.teardown is not None:
        try:
            await ctx.teardown()
        except Exception as exc:  # a teardown bug must not keep the bus open
            ctx.count("teardown_failed")
            ctx.log.error("teardown_failed", error=_short(exc))
    with contextlib.suppress(BusError, Exception):
        await ctx.bus.publish(T.health(ctx.name, ctx.instance), ctx.health("stopping").to_bytes(), retain=True)
    await ctx.bus.close()
    ctx.log.info("service_stopped", counters=dict(ctx.counters))


async def serve_forever(services: Sequence[tuple[Service, Bus]], clock: Clock, *, instance: str = "0") -> None:
    """Run services until SIGTERM/SIGINT, then stop them cleanly (process entry points)."""
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)
    ctxs = [await start_service(s, bus=b, clock=clock, instance=instance) for s, b in services]
    try:
        await stop.wait()
    finally:
        for ctx in ctxs:
            await stop_service(ctx)


class LatestOnly(Generic[T_item]):
    """A one-item mailbox: a newer item replaces an older one.

    Model services consume the latest input only (DESIGN rule 2), and so does the reach
    gate with synced packets: an item replaced before the consumer took it is counted as
    `dropped.superseded.<name>`, so no backlog builds up behind a slow consumer and no
    drop goes unrecorded. One consumer takes items in the order they were offered.
    """

    def __init__(self, ctx: ServiceContext, name: str) -> None:
        self._ctx = ctx
        self._name = name
        self._item: T_item | None = None
        # Whether an item is waiting: the item itself may be None (geometry's map-only tick).
        self._full = False
        self._ready = asyncio.Event()

    def offer(self, item: T_item) -> None:
        if self._full:
            self._ctx.count(f"dropped.superseded.{self._name}")
        self._item = item
        self._full = True
        self._ready.set()

    async def take(self) -> T_item:
        await self._ready.wait()
        self._ready.clear()
        item, self._item, self._full = self._item, None, False
        return item  # type: ignore[return-value]


class Mailbox:
    """Latest-only delivery of one subscription (`ServiceContext.mailbox`): the bus's
    delivery decodes the message and puts it in the mailbox; `take` returns the newest
    one not taken yet, decoded, with its message.

    "Newest" is per topic: on a wildcard filter (`reachgate/robots/+/odom`) each robot's
    topic keeps its own newest message, so one busy publisher cannot starve another's.
    Topics waiting are taken in the order their newest message arrived, so the messages
    taken are in arrival order. A message replaced before it was taken is counted as
    `dropped.superseded.<name>`. Decoding happens on delivery, so every invalid payload
    is refused on its own (`invalid_payload`, a HOLD) exactly as on any subscription;
    only valid messages wait here.
    """

    def __init__(self, ctx: ServiceContext, topic_filter: str) -> None:
        self.name = mailbox_name(topic_filter)
        self._ctx = ctx
        self._pending: dict[str, tuple[Any, Message]] = {}
        self._ready = asyncio.Event()

    def offer(self, value: Any, msg: Message) -> None:
        if self._pending.pop(msg.topic, None) is not None:
            self._ctx.count(f"dropped.superseded.{self.name}")
        self._pending[msg.topic] = (value, msg)  # (re)inserted last: the order of arrival
        self._ready.set()

    async def take(self) -> tuple[Any, Message]:
        while not self._pending:
            self._ready.clear()
            await self._ready.wait()
        return self._pending.pop(next(iter(self._pending)))
