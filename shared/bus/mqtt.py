"""MQTT v5 bus over aiomqtt: the only server-side module that imports an MQTT client.

Behaviour a deployment relies on:
- explicit client ids (`reachgate-<service>-<instance>`), protocol v5, a Last Will;
- reconnect with exponential backoff (capped) and re-subscribe of every filter;
- publish while disconnected raises `NotConnected` (the caller counts and logs it; a
  safety message is never queued for later, because later it would be stale);
- client-side size check before publishing (camera frames);
- TLS for `mqtts://` URLs (server verified against a CA file or the system store; an
  optional client certificate), never a silent fall-back to plain TCP.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import ssl
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlparse

import aiomqtt

from contracts.topics import matches
from shared.bus import Handler, Message, NotConnected, Will, check_size
from shared.tasks import cancel_and_wait

log = logging.getLogger("reachgate.bus.mqtt")


_PLAIN_SCHEMES = ("mqtt", "tcp")
_TLS_SCHEMES = ("mqtts", "ssl", "tls")


@dataclass(frozen=True)
class BrokerAddress:
    host: str
    port: int
    tls: bool = False

    @classmethod
    def parse(cls, url: str) -> BrokerAddress:
        """`mqtt://host:port`, `mqtts://host:port` (or `host:port`) → address.

        Plain schemes default to port 1883, TLS schemes to 8883; errors name the expected form.
        """
        parsed = urlparse(url if "://" in url else f"mqtt://{url}")
        if parsed.scheme not in _PLAIN_SCHEMES + _TLS_SCHEMES or not parsed.hostname:
            raise ValueError(f"broker_url: expected mqtt://HOST:PORT or mqtts://HOST:PORT, got {url!r}")
        tls = parsed.scheme in _TLS_SCHEMES
        return cls(parsed.hostname, parsed.port or (8883 if tls else 1883), tls)


@dataclass(frozen=True)
class BrokerTls:
    """Files for a TLS connection: the CA that signed the broker's certificate (None: the
    system trust store) and an optional client certificate + key (mutual TLS)."""

    ca_file: str | None = None
    cert_file: str | None = None
    key_file: str | None = None

    @classmethod
    def configured(cls, ca_file: str | None, cert_file: str | None, key_file: str | None) -> BrokerTls | None:
        """From the `mqtt_ca_file`/`mqtt_cert_file`/`mqtt_key_file` settings; None when none is set."""
        if not any((ca_file, cert_file, key_file)):
            return None
        return cls(ca_file, cert_file, key_file)

    def context(self) -> ssl.SSLContext:
        """A verifying client context; a missing file is an error that names the field."""
        for field, value in (("mqtt_ca_file", self.ca_file), ("mqtt_cert_file", self.cert_file),
                             ("mqtt_key_file", self.key_file)):
            if value is not None and not Path(value).is_file():
                raise ValueError(f"{field}: no such file {value!r}")
        if (self.cert_file is None) != (self.key_file is None):
            raise ValueError("mqtt_cert_file and mqtt_key_file: give both for a client certificate, or neither")
        ctx = ssl.create_default_context(ssl.Purpose.SERVER_AUTH, cafile=self.ca_file)
        ctx.minimum_version = ssl.TLSVersion.TLSv1_2
        if self.cert_file is not None:
            ctx.load_cert_chain(self.cert_file, self.key_file)
        return ctx


def tls_context_for(address: BrokerAddress, tls: BrokerTls | None) -> ssl.SSLContext | None:
    """The context a client must use for `address`: None for plain MQTT. TLS files given
    for a plain URL are a configuration error, not something to ignore."""
    if address.tls:
        return (tls or BrokerTls()).context()
    if tls is not None and any((tls.ca_file, tls.cert_file, tls.key_file)):
        raise ValueError("broker_url: TLS files are configured but the URL is plain mqtt://; use mqtts://")
    return None


class MqttBus:
    def __init__(
        self,
        *,
        url: str,
        client_id: str,
        will: Will | None = None,
        username: str | None = None,
        password: str | None = None,
        tls: BrokerTls | None = None,
        max_payload: int = 2 * 1024 * 1024,
        keepalive: int = 5,
        backoff_min: float = 0.2,
        backoff_max: float = 5.0,
        close_timeout: float = 2.0,
    ) -> None:
        self.address = BrokerAddress.parse(url)
        self._tls_context = tls_context_for(self.address, tls)
        self.client_id = client_id
        self._will = will
        self._username = username
        self._password = password
        self.max_payload = max_payload
        self._keepalive = keepalive
        self._backoff = (backoff_min, backoff_max)
        self.close_timeout = close_timeout
        self._subs: list[tuple[str, Handler, int]] = []
        self._client: aiomqtt.Client | None = None
        self._connected = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self.reconnects = 0

    @property
    def connected(self) -> bool:
        return self._connected.is_set()

    async def start(self) -> None:
        self._task = asyncio.create_task(self._run(), name=f"mqttbus[{self.client_id}].background")

    async def wait_connected(self, timeout: float | None = None) -> None:
        await asyncio.wait_for(self._connected.wait(), timeout)

    async def close(self) -> None:
        """Disconnect cleanly (no will), waiting at most `close_timeout` for the broker."""
        if self._task is not None:
            # A broker that vanished never acknowledges the DISCONNECT: do not hang on it.
            await cancel_and_wait([self._task], rounds=max(1, int(self.close_timeout / 0.1)))
            if not self._task.done():
                log.warning("%s: broker did not acknowledge the disconnect in %.1fs", self.client_id,
                            self.close_timeout)
            self._task = None
        self._connected.clear()

    async def publish(self, topic: str, payload: bytes, *, retain: bool = False, qos: int = 0) -> None:
        check_size(topic, payload, self.max_payload)
        client = self._client
        if client is None or not self._connected.is_set():
            raise NotConnected(topic)
        try:
            await client.publish(topic, payload, qos=qos, retain=retain)
        except aiomqtt.MqttError as exc:
            raise NotConnected(topic) from exc

    async def subscribe(self, topic_filter: str, handler: Handler, *, qos: int = 0) -> None:
        self._subs.append((topic_filter, handler, qos))
        client = self._client
        if client is not None and self._connected.is_set():
            with contextlib.suppress(aiomqtt.MqttError):  # re-subscribed on reconnect
                await client.subscribe(topic_filter, qos=qos)

    async def _run(self) -> None:
        delay = self._backoff[0]
        will = None
        if self._will is not None:
            will = aiomqtt.Will(self._will.topic, self._will.payload, qos=1, retain=self._will.retain)
        while True:
            try:
                async with aiomqtt.Client(
                    self.address.host,
                    self.address.port,
                    identifier=self.client_id,
                    protocol=aiomqtt.ProtocolVersion.V5,
                    will=will,
                    username=self._username,
                    password=self._password,
                    keepalive=self._keepalive,
                    timeout=2.0,
                    tls_context=self._tls_context,
                ) as client:
                    self._client = client
                    for topic_filter, _, qos in self._subs:
                        await client.subscribe(topic_filter, qos=qos)
                    self._connected.set()
                    delay = self._backoff[0]
                    log.info("connected to %s:%s as %s", self.address.host, self.address.port, self.client_id)
                    async for m in client.messages:
                        payload = m.payload if isinstance(m.payload, bytes | bytearray) else str(m.payload).encode()
                        msg = Message(m.topic.value, bytes(payload), bool(m.retain))
                        for topic_filter, handler, _ in list(self._subs):
                            if matches(topic_filter, msg.topic):
                                try:
                                    await handler(msg)
                                except Exception:  # a handler bug must not drop the connection
                                    log.exception("handler for %s failed on %s", topic_filter, msg.topic)
            except aiomqtt.MqttError as exc:
                log.warning("broker connection lost (%s); reconnecting in %.1fs", exc, delay)
            finally:
                self._connected.clear()
                self._client = None
            self.reconnects += 1
            await asyncio.sleep(delay)
            delay = min(delay * 2, self._backoff[1])
