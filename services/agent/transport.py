"""paho-mqtt transport for robot agents: the only robot-side module importing paho.

paho runs its network loop in its own thread and reconnects by itself
(`reconnect_delay_set`); this adapter exposes it as the project's `Bus`, handing
messages to the agent's asyncio loop in arrival order and re-subscribing on every
(re)connect. The Last Will marks the robot offline when its link dies.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import Any

import paho.mqtt.client as mqtt
from paho.mqtt.packettypes import PacketTypes
from paho.mqtt.properties import Properties

from contracts.topics import matches
from shared.bus import Handler, Message, NotConnected, Will, check_size
from shared.bus.mqtt import BrokerAddress, BrokerTls, tls_context_for

log = logging.getLogger("reachgate.agent.transport")


class PahoBus:
    def __init__(self, *, url: str, client_id: str, will: Will | None = None, username: str | None = None,
                 password: str | None = None, tls: BrokerTls | None = None, max_payload: int = 2 * 1024 * 1024,
                 keepalive: int = 5) -> None:
        self.address = BrokerAddress.parse(url)
        tls_context = tls_context_for(self.address, tls)
        self.client_id = client_id
        self.max_payload = max_payload
        self._keepalive = keepalive
        self._subs: list[tuple[str, Handler]] = []
        self._queue: asyncio.Queue[Message] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._task: asyncio.Task[None] | None = None
        self._connected = False
        c = mqtt.Client(callback_api_version=mqtt.CallbackAPIVersion.VERSION2, client_id=client_id,
                        protocol=mqtt.MQTTv5)
        if username:
            c.username_pw_set(username, password)
        if tls_context is not None:
            c.tls_set_context(tls_context)
        if will is not None:
            c.will_set(will.topic, will.payload, qos=1, retain=will.retain)
        c.reconnect_delay_set(min_delay=1, max_delay=5)
        # paho's own records (socket errors, callback exceptions) into the process's JSON log.
        c.enable_logger(logging.getLogger("paho.mqtt.client"))
        c.on_connect = self._on_connect
        c.on_disconnect = self._on_disconnect
        c.on_message = self._on_message
        self._client = c

    @property
    def connected(self) -> bool:
        return self._connected

    async def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._queue = asyncio.Queue()
        self._task = asyncio.create_task(self._dispatch(), name=f"pahobus[{self.client_id}].dispatch")
        props = Properties(PacketTypes.CONNECT)
        props.SessionExpiryInterval = 0
        self._client.connect_async(self.address.host, self.address.port, keepalive=self._keepalive,
                                   clean_start=True, properties=props)
        self._client.loop_start()

    async def close(self) -> None:
        self._client.disconnect()
        # loop_stop joins paho's network thread: never block the event loop on it.
        await asyncio.to_thread(self._client.loop_stop)
        self._connected = False
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task

    async def publish(self, topic: str, payload: bytes, *, retain: bool = False, qos: int = 0) -> None:
        check_size(topic, payload, self.max_payload)
        if not self._connected:
            raise NotConnected(topic)
        info = self._client.publish(topic, payload, qos=qos, retain=retain)
        if info.rc != mqtt.MQTT_ERR_SUCCESS:
            raise NotConnected(topic)

    async def subscribe(self, topic_filter: str, handler: Handler, *, qos: int = 0) -> None:
        self._subs.append((topic_filter, handler))
        if self._connected:
            self._client.subscribe(topic_filter, qos=qos)

    # -- paho thread -----------------------------------------------------------------

    def _on_connect(self, client: mqtt.Client, userdata: Any, flags: Any, reason: Any, props: Any) -> None:
        if getattr(reason, "is_failure", False):
            log.warning("connect refused: %s", reason)
            return
        for topic_filter, _ in self._subs:
            client.subscribe(topic_filter, qos=1)
        self._connected = True
        log.info("connected to %s:%s as %s", self.address.host, self.address.port, self.client_id)

    def _on_disconnect(self, client: mqtt.Client, userdata: Any, flags: Any, reason: Any, props: Any) -> None:
        self._connected = False
        log.warning("disconnected (%s); paho reconnects", reason)

    def _on_message(self, client: mqtt.Client, userdata: Any, m: mqtt.MQTTMessage) -> None:
        if self._loop is not None and self._queue is not None:
            self._loop.call_soon_threadsafe(self._queue.put_nowait, Message(m.topic, bytes(m.payload), bool(m.retain)))

    # -- asyncio side ----------------------------------------------------------------

    async def _dispatch(self) -> None:
        assert self._queue is not None
        while True:
            msg = await self._queue.get()
            for topic_filter, handler in list(self._subs):
                if matches(topic_filter, msg.topic):
                    try:
                        await handler(msg)
                    except Exception:
                        log.exception("handler for %s failed", topic_filter)
            # Give the loop back between messages: Queue.get does not suspend while
            # messages wait, nor does a handler that refuses one, so a flood (garbage on
            # the command topic) would otherwise keep the watchdog from its timer and the
            # robot past its command's expiry (DESIGN rule 6).
            await asyncio.sleep(0)
