"""Service runtime: what every gate shares so that each gate is only its decision.

A service subclasses `Service`, declares its subscriptions in `setup`, and may run a
loop in `run`. The runtime gives it a `ServiceContext` with:
- `subscribe(filter, handler, model=...)`: payloads are validated against the contract
  at the boundary; an invalid payload (`invalid_payload`) or a handler exception
  (`handler_error`) is logged, counted and published as a HOLD FailureEvent, and
  isolated (one bad message never kills a service);
- the main loop (`run`) is supervised: an exception in it is a HOLD (`run_error`) and
  the loop starts again;
- `publish(topic, contract)`: counted; a failed publish is logged and counted, and one
  refused as too large for the broker is a HOLD (`payload_too_large`);
- `fail(...)`: the fail-closed path: a FailureEvent with a conservative directive, a log
  line and a counter, every time;
- a heartbeat on `reachgate/health/<service>` with the counters (retained; the Last
  Will marks the service offline).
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

    async def subscribe(
        self,
        topic_filter: str,
        handler: Callable[[Any, Message], Awaitable[None]],
        *,
        model: type[Contract] | None = None,
        decode: Callable[[bytes], Any] | None = None,
    ) -> None:
        """Validate each payload with `model` (or `decode`), then call handler(value, msg)."""

        async def on_message(msg: Message) -> None:
            try:
                if model is not None:
                    value: Any = model.from_bytes(msg.payload)
                elif decode is not None:
                    value = decode(msg.payload)
                else:
                    value = msg.payload
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # any decoder failure is an invalid payload, not a crash
                await self._refuse_message("invalid_payload", msg, exc)
                return
            try:
                await handler(value, msg)
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                await self._refuse_message("handler_error", msg, exc, traceback=True)

        await self.bus.subscribe(topic_filter, on_message)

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
    return Will(topic=T.health(name), payload=h.to_bytes(), retain=True)


async def _heartbeat(ctx: ServiceContext, period: float) -> None:
    while True:
        await ctx.publish(T.health(ctx.name), ctx.health("ok"), retain=True)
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
        await ctx.bus.publish(T.health(ctx.name), ctx.health("stopping").to_bytes(), retain=True)
    await ctx.bus.close()
    ctx.log.info("service_stopped", counters=dict(ctx.counters))


async def serve_forever(services: Sequence[tuple[Service, Bus]], clock: Clock) -> None:
    """Run services until SIGTERM/SIGINT, then stop them cleanly (process entry points)."""
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)
    ctxs = [await start_service(s, bus=b, clock=clock) for s, b in services]
    try:
        await stop.wait()
    finally:
        for ctx in ctxs:
            await stop_service(ctx)


class LatestOnly(Generic[T_item]):
    """A one-item mailbox for model workers: a newer item replaces an older one.

    Model services consume the latest input only (DESIGN rule 2): an item replaced before
    the worker took it is counted as `dropped.<name>_superseded`, so no backlog builds up
    behind a slow model and no drop goes unrecorded.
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
            self._ctx.count(f"dropped.{self._name}_superseded")
        self._item = item
        self._full = True
        self._ready.set()

    async def take(self) -> T_item:
        await self._ready.wait()
        self._ready.clear()
        item, self._item, self._full = self._item, None, False
        return item  # type: ignore[return-value]
