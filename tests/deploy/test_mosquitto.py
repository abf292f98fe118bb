"""The broker configs in mosquitto/, run on the real Mosquitto binary.

production.conf + acl: least authority. A robot writes only its own telemetry (camera
frames only if it has a camera) and reads only its own commands; only the command service
publishes commands, only reach publishes decisions, the scene service (which parses
untrusted images) can only publish scenes; anonymous and wrong-password clients are
refused; the TLS listener verifies against the test's own CA and binds client ids to
usernames so no one can take over a service's session. dev.conf: anonymous on loopback. Each test starts its own broker on a free loopback port (the config is copied
to a temp dir with the listener and file paths rewritten) and stops it by its pid.

Negative checks are ordered, not timed: after the forbidden message, an allowed one is
sent on the same connection; once the allowed one arrives, the forbidden one would have
arrived before it (Mosquitto delivers one client's messages in order).
"""

from __future__ import annotations

import contextlib
import getpass
import itertools
import queue
import re
import shutil
import socket
import ssl
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import paho.mqtt.client as mqtt
import pytest

from tests.deploy.certs import ScratchPki, make_pki

ROOT = Path(__file__).resolve().parents[2]
CONF_DIR = ROOT / "mosquitto"
MOSQUITTO = shutil.which("mosquitto") or (
    "/usr/sbin/mosquitto" if Path("/usr/sbin/mosquitto").exists() else None
)
MOSQUITTO_PASSWD = shutil.which("mosquitto_passwd")
SERVICES = ("sync", "scene", "geometry", "reasoner", "reach", "command")
PASSWORDS = {
    **{f"reachgate-{s}": f"{s}-pw" for s in SERVICES},
    "reachgate-monitor": "monitor-pw",
    "go2": "go2-pw",
    "svea": "svea-pw",
}

# Marked mqtt: without Mosquitto these fail with the line saying what to install (never a
# silent skip). mosquitto_passwd ships in the same Debian package.
pytestmark = [pytest.mark.mqtt]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rewrite(conf: str, key: str, value: str) -> str:
    """Replace the one active `key ...` line; fail if the config no longer has exactly one."""
    pattern = re.compile(rf"^{key}\b.*$", re.MULTILINE)
    assert len(pattern.findall(conf)) == 1, f"expected one `{key}` line"
    return pattern.sub(f"{key} {value}", conf)


@dataclass(frozen=True)
class Broker:
    port: int  # the internal (services) listener, or dev.conf's only listener
    tls_port: int | None = None
    pki: ScratchPki | None = None


def _replace(conf: str, old: str, new: str) -> str:
    assert old in conf, f"the config no longer contains {old!r}"
    return conf.replace(old, new)


@contextlib.contextmanager
def _broker(conf_text: str, tmp: Path, port: int, tls_port: int | None = None) -> Iterator[None]:
    # Started as root, Mosquitto would drop to user "mosquitto", who cannot read tmp files.
    conf_text += f"\nuser {getpass.getuser()}\n"
    conf = tmp / "mosquitto.conf"
    conf.write_text(conf_text)
    log = (tmp / "mosquitto.log").open("wb")
    proc = subprocess.Popen([str(MOSQUITTO), "-c", str(conf)], stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 10.0
        for p in (port, tls_port):
            while p is not None:
                assert proc.poll() is None, f"mosquitto exited: {(tmp / 'mosquitto.log').read_text()}"
                with socket.socket() as s:
                    if s.connect_ex(("127.0.0.1", p)) == 0:
                        break
                assert time.monotonic() < deadline, "mosquitto did not start listening"
                time.sleep(0.05)
        yield
    finally:
        proc.terminate()  # only the process this test started
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
        log.close()


@pytest.fixture
def production_broker(tmp_path: Path) -> Iterator[Broker]:
    passwd = tmp_path / "passwd"
    for i, (user, pw) in enumerate(PASSWORDS.items()):
        args = ["-c"] if i == 0 else []
        subprocess.run(
            [str(MOSQUITTO_PASSWD), *args, "-b", str(passwd), user, pw],
            check=True,
            capture_output=True,
            timeout=30,
        )
    passwd.chmod(0o600)
    pki = make_pki(tmp_path / "certs")
    port, tls_port = _free_port(), _free_port()
    text = (CONF_DIR / "production.conf").read_text()
    text = _replace(text, "\nlistener 1883\n", f"\nlistener {port} 127.0.0.1\n")
    text = _replace(text, "\nlistener 8883\n", f"\nlistener {tls_port} 127.0.0.1\n")
    text = _replace(text, "/mosquitto/config/passwd", str(passwd))
    text = _replace(text, "/mosquitto/config/acl", str(CONF_DIR / "acl"))
    text = _replace(text, "/mosquitto/config/certs/", f"{tmp_path}/certs/")
    text = _replace(text, "/mosquitto/data/", f"{tmp_path}/")
    with _broker(text, tmp_path, port, tls_port):
        yield Broker(port, tls_port, pki)


@pytest.fixture
def dev_broker(tmp_path: Path) -> Iterator[Broker]:
    port = _free_port()
    text = _rewrite((CONF_DIR / "dev.conf").read_text(), "listener", f"{port} 127.0.0.1")
    with _broker(text, tmp_path, port):
        yield Broker(port)


_ids = itertools.count()


class Client:
    """A paho client that records what it receives; connect() raises on refusal."""

    def __init__(self, port: int, user: str | None, password: str | None = None, *,
                 client_id: str | None = None, ca: Path | None = None) -> None:
        self.port = port
        self.received: queue.Queue[tuple[str, bytes]] = queue.Queue()
        self._connack: queue.Queue[mqtt.ReasonCode] = queue.Queue()
        self._suback: queue.Queue[list[mqtt.ReasonCode]] = queue.Queue()
        self.c = mqtt.Client(
            callback_api_version=mqtt.CallbackAPIVersion.VERSION2,
            protocol=mqtt.MQTTv5,
            client_id=client_id or f"test-{user or 'anon'}-{port}-{next(_ids)}",
        )
        self.disconnected: queue.Queue[mqtt.ReasonCode] = queue.Queue()
        self.c.on_disconnect = lambda c, u, flags, rc, props: self.disconnected.put(rc)
        if ca is not None:
            self.c.tls_set(ca_certs=str(ca), tls_version=ssl.PROTOCOL_TLS_CLIENT)
        if user is not None:
            self.c.username_pw_set(user, password)
        self.c.on_connect = lambda c, u, flags, rc, props: self._connack.put(rc)
        self.c.on_subscribe = lambda c, u, mid, rcs, props: self._suback.put(list(rcs))
        self.c.on_message = lambda c, u, msg: self.received.put((msg.topic, bytes(msg.payload)))

    def connect(self) -> mqtt.ReasonCode:
        self.c.connect("127.0.0.1", self.port)
        self.c.loop_start()
        rc = self._connack.get(timeout=5)
        return rc

    def subscribe(self, *topics: str) -> list[mqtt.ReasonCode]:
        self.c.subscribe([(t, mqtt.SubscribeOptions(qos=1)) for t in topics])
        return self._suback.get(timeout=5)

    def publish(self, topic: str, payload: bytes) -> None:
        self.c.publish(topic, payload, qos=1).wait_for_publish(timeout=5)

    def until(self, topic: str, timeout: float = 5.0) -> list[tuple[str, bytes]]:
        """Every message up to and including the first one on `topic`."""
        seen: list[tuple[str, bytes]] = []
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            assert left > 0, f"nothing on {topic}; got {seen}"
            msg = self.received.get(timeout=left)
            seen.append(msg)
            if msg[0] == topic:
                time.sleep(0.1)  # belt and braces: collect stragglers
                while not self.received.empty():
                    seen.append(self.received.get_nowait())
                return seen

    def close(self) -> None:
        self.c.disconnect()
        self.c.loop_stop()


@contextlib.contextmanager
def _clients(broker: Broker, *users: str) -> Iterator[list[Client]]:
    clients = [Client(broker.port, u, PASSWORDS[u]) for u in users]
    try:
        for cl in clients:
            rc = cl.connect()
            assert not rc.is_failure, f"{cl}: connect refused: {rc}"
        yield clients
    finally:
        for cl in clients:
            cl.close()


def test_robot_publishes_its_own_telemetry_only(production_broker: Broker) -> None:
    with _clients(production_broker, "reachgate-monitor", "go2") as (server, go2):
        server.subscribe("reachgate/#")
        go2.publish("reachgate/robots/svea/odom", b"forged")  # another robot's stream
        go2.publish("reachgate/pipeline/proposal", b"forged")  # a server topic
        go2.publish("reachgate/robots/go2/odom", b"own")
        seen = server.until("reachgate/robots/go2/odom")
    assert seen == [("reachgate/robots/go2/odom", b"own")]


@pytest.mark.parametrize("stream", ["odom", "imu", "state", "camera", "status"])
def test_robot_may_publish_each_of_its_streams(production_broker: Broker, stream: str) -> None:
    with _clients(production_broker, "reachgate-monitor", "go2") as (server, go2):
        server.subscribe(f"reachgate/robots/go2/{stream}")
        go2.publish(f"reachgate/robots/go2/{stream}", b"x")
        assert server.until(f"reachgate/robots/go2/{stream}") == [
            (f"reachgate/robots/go2/{stream}", b"x")
        ]


def test_robot_reads_its_own_commands_only(production_broker: Broker) -> None:
    with _clients(production_broker, "reachgate-command", "go2") as (server, go2):
        go2.subscribe("reachgate/robots/go2/cmd", "reachgate/robots/svea/cmd", "reachgate/#")
        server.publish("reachgate/robots/svea/cmd", b"for svea")
        server.publish("reachgate/robots/go2/cmd", b"for go2")
        seen = go2.until("reachgate/robots/go2/cmd")
    # Delivered once per matching subscription (go2/cmd and reachgate/#), nothing else.
    assert {m for m in seen} == {("reachgate/robots/go2/cmd", b"for go2")}


def test_robot_cannot_forge_commands(production_broker: Broker) -> None:
    with _clients(production_broker, "reachgate-command", "go2", "svea") as (server, go2, svea):
        svea.subscribe("reachgate/robots/svea/cmd")
        go2.publish("reachgate/robots/svea/cmd", b"forged")
        go2.publish("reachgate/robots/go2/cmd", b"forged own")  # robots never write commands
        server.publish("reachgate/robots/svea/cmd", b"real")
        assert svea.until("reachgate/robots/svea/cmd") == [("reachgate/robots/svea/cmd", b"real")]


def test_anonymous_and_wrong_password_are_refused(production_broker: Broker) -> None:
    port = production_broker.port
    for client in (Client(port, None), Client(port, "go2", "wrong")):
        try:
            rc = client.connect()
            assert rc.is_failure, f"connection was accepted: {rc}"
        finally:
            client.close()


def test_dev_config_accepts_anonymous_on_loopback(dev_broker: Broker) -> None:
    assert re.search(r"^listener 1883 127\.0\.0\.1$", (CONF_DIR / "dev.conf").read_text(), re.M)
    client = Client(dev_broker.port, None)
    try:
        assert not client.connect().is_failure
        client.subscribe("reachgate/robots/go2/cmd")
        client.publish("reachgate/robots/go2/cmd", b"hello")
        assert client.until("reachgate/robots/go2/cmd") == [("reachgate/robots/go2/cmd", b"hello")]
    finally:
        client.close()


def test_camera_frames_only_from_a_camera_robot(production_broker: Broker) -> None:
    with _clients(production_broker, "reachgate-sync", "go2", "svea") as (sync, go2, svea):
        sync.subscribe("reachgate/robots/+/camera")
        svea.publish("reachgate/robots/svea/camera", b"camera-less robot's frame")
        svea.publish("reachgate/robots/go2/camera", b"forged go2 frame")
        go2.publish("reachgate/robots/go2/camera", b"go2 frame")
        seen = sync.until("reachgate/robots/go2/camera")
    assert seen == [("reachgate/robots/go2/camera", b"go2 frame")]


# (account, topic it publishes for its role). Every account's role topic is delivered;
# every other account's role topic is not.
ROLE_TOPICS = [
    ("reachgate-sync", "reachgate/pipeline/synced"),
    ("reachgate-sync", "reachgate/pipeline/frame"),
    ("reachgate-scene", "reachgate/pipeline/scene"),
    ("reachgate-geometry", "reachgate/pipeline/geometry"),
    ("reachgate-reasoner", "reachgate/pipeline/proposal"),
    ("reachgate-reach", "reachgate/pipeline/decision/go2"),
    ("reachgate-command", "reachgate/robots/go2/cmd"),
]


@pytest.mark.parametrize("account", sorted({a for a, _ in ROLE_TOPICS} | {"go2", "reachgate-monitor"}))
def test_each_account_publishes_only_its_own_role(production_broker: Broker, account: str) -> None:
    mine = [t for a, t in ROLE_TOPICS if a == account]
    others = [t for a, t in ROLE_TOPICS if a != account]
    stage = account.removeprefix("reachgate-")
    with _clients(production_broker, "reachgate-monitor", account) as (monitor, actor):
        monitor.subscribe("reachgate/#")
        for topic in others:  # e.g. the scene service forging a command or a decision
            actor.publish(topic, b"forged")
        actor.publish(f"reachgate/events/{'geometry' if stage == 'scene' else 'scene'}", b"forged event")
        for topic in mine:
            actor.publish(topic, b"own")
        # A marker the account may always write... except observers and robots, which
        # write nothing on the server's side: for those, go2's own telemetry is the marker.
        marker = f"reachgate/health/{stage}" if account.startswith("reachgate-") else "reachgate/robots/go2/odom"
        if account == "reachgate-monitor":
            with _clients(production_broker, "go2") as (go2,):
                go2.publish("reachgate/robots/go2/odom", b"marker")
            marker = "reachgate/robots/go2/odom"
        else:
            actor.publish(marker, b"marker")
        seen = monitor.until(marker)
    assert sorted(t for t, p in seen if p != b"marker") == sorted(mine)


def test_scene_service_cannot_read_commands_or_telemetry(production_broker: Broker) -> None:
    with _clients(production_broker, "reachgate-scene", "reachgate-command", "reachgate-sync", "go2") as (
            scene, command, sync, go2):
        scene.subscribe("reachgate/robots/+/cmd", "reachgate/robots/+/odom", "reachgate/pipeline/frame")
        command.publish("reachgate/robots/go2/cmd", b"cmd")
        go2.publish("reachgate/robots/go2/odom", b"odom")
        sync.publish("reachgate/pipeline/frame", b"frame")
        assert scene.until("reachgate/pipeline/frame") == [("reachgate/pipeline/frame", b"frame")]


def test_tls_listener_verifies_the_broker_against_the_ca(production_broker: Broker) -> None:
    assert production_broker.tls_port is not None and production_broker.pki is not None
    port, ca = production_broker.tls_port, production_broker.pki.ca_crt
    go2 = Client(port, "go2", PASSWORDS["go2"], ca=ca)
    try:
        assert not go2.connect().is_failure
        go2.subscribe("reachgate/robots/go2/cmd")
        with _clients(production_broker, "reachgate-command") as (command,):
            command.publish("reachgate/robots/go2/cmd", b"over tls")
        assert go2.until("reachgate/robots/go2/cmd") == [("reachgate/robots/go2/cmd", b"over tls")]
    finally:
        go2.close()
    # A client that does not trust the test CA (the system store) refuses the broker.
    other = make_pki(production_broker.pki.ca_crt.parent.parent / "other", ca_name="some other CA")
    ctx = ssl.create_default_context(cafile=str(other.ca_crt))
    with socket.create_connection(("127.0.0.1", port), timeout=5) as raw, pytest.raises(
            ssl.SSLCertVerificationError):
        ctx.wrap_socket(raw, server_hostname="127.0.0.1").close()


def test_a_robot_cannot_take_over_a_service_session(production_broker: Broker) -> None:
    assert production_broker.tls_port is not None and production_broker.pki is not None
    victim = Client(production_broker.port, "reachgate-command", PASSWORDS["reachgate-command"],
                    client_id="reachgate-command-0")
    attacker = Client(production_broker.tls_port, "go2", PASSWORDS["go2"], client_id="reachgate-command-0",
                      ca=production_broker.pki.ca_crt)
    try:
        assert not victim.connect().is_failure
        assert not attacker.connect().is_failure  # admitted, but as client id "go2"
        victim.subscribe("reachgate/pipeline/decision/+")
        with _clients(production_broker, "reachgate-reach") as (reach,):
            reach.publish("reachgate/pipeline/decision/go2", b"still connected")
        assert victim.until("reachgate/pipeline/decision/go2") == [
            ("reachgate/pipeline/decision/go2", b"still connected")]
        assert victim.disconnected.empty(), "the service was knocked off the broker"
    finally:
        attacker.close()
        victim.close()


@pytest.mark.asyncio
async def test_both_clients_connect_over_tls(production_broker: Broker) -> None:
    import asyncio

    from services.agent.transport import PahoBus
    from shared.bus import Message
    from shared.bus.mqtt import BrokerTls, MqttBus

    assert production_broker.tls_port is not None and production_broker.pki is not None
    url = f"mqtts://127.0.0.1:{production_broker.tls_port}"
    tls = BrokerTls(ca_file=str(production_broker.pki.ca_crt))
    server = MqttBus(url=url, client_id="x", username="reachgate-command",
                     password=PASSWORDS["reachgate-command"], tls=tls)
    robot = PahoBus(url=url, client_id="go2", username="go2", password=PASSWORDS["go2"], tls=tls)
    got: asyncio.Queue[Message] = asyncio.Queue()

    async def on_cmd(msg: Message) -> None:
        await got.put(msg)

    await robot.subscribe("reachgate/robots/go2/cmd", on_cmd)
    await server.start()
    await robot.start()
    try:
        await server.wait_connected(10)
        for _ in range(100):  # the robot subscribes on connect
            if robot.connected:
                break
            await asyncio.sleep(0.05)
        assert robot.connected
        await asyncio.sleep(0.2)
        await server.publish("reachgate/robots/go2/cmd", b"hello", qos=1)
        msg = await asyncio.wait_for(got.get(), 5)
        assert msg.payload == b"hello"
    finally:
        await robot.close()
        await server.close()


def test_tls_urls_and_misconfiguration_are_explicit(tmp_path: Path) -> None:
    from shared.bus.mqtt import BrokerAddress, BrokerTls, tls_context_for

    assert BrokerAddress.parse("mqtts://lab:8884") == BrokerAddress("lab", 8884, True)
    assert BrokerAddress.parse("mqtts://lab").port == 8883
    assert BrokerAddress.parse("mqtt://lab").port == 1883
    with pytest.raises(ValueError, match="broker_url: expected"):
        BrokerAddress.parse("http://lab:80")
    with pytest.raises(ValueError, match="mqtt_ca_file: no such file"):
        tls_context_for(BrokerAddress.parse("mqtts://lab"), BrokerTls(ca_file=str(tmp_path / "missing.crt")))
    with pytest.raises(ValueError, match="use mqtts://"):
        tls_context_for(BrokerAddress.parse("mqtt://lab"), BrokerTls(ca_file="ca.crt"))
    pki = make_pki(tmp_path / "pki")
    with pytest.raises(ValueError, match="give both"):
        tls_context_for(BrokerAddress.parse("mqtts://lab"), BrokerTls(str(pki.ca_crt), str(pki.server_crt)))
    assert tls_context_for(BrokerAddress.parse("mqtt://lab"), None) is None
