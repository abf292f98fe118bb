"""The broker configs in mosquitto/, run on the real Mosquitto binary.

production.conf + acl: a robot writes only its own telemetry and reads only its own
commands; anonymous and wrong-password clients are refused. dev.conf: anonymous on
loopback. Each test starts its own broker on a free loopback port (the config is copied
to a temp dir with the listener and file paths rewritten) and stops it by its pid.

Negative checks are ordered, not timed: after the forbidden message, an allowed one is
sent on the same connection; once the allowed one arrives, the forbidden one would have
arrived before it (Mosquitto delivers one client's messages in order).
"""

from __future__ import annotations

import contextlib
import getpass
import queue
import re
import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import paho.mqtt.client as mqtt
import pytest

ROOT = Path(__file__).resolve().parents[2]
CONF_DIR = ROOT / "mosquitto"
MOSQUITTO = shutil.which("mosquitto") or (
    "/usr/sbin/mosquitto" if Path("/usr/sbin/mosquitto").exists() else None
)
MOSQUITTO_PASSWD = shutil.which("mosquitto_passwd")
PASSWORDS = {"reachgate-server": "server-pw", "go2": "go2-pw", "svea": "svea-pw"}

pytestmark = [
    pytest.mark.mqtt,
    pytest.mark.skipif(
        MOSQUITTO is None or MOSQUITTO_PASSWD is None,
        reason="needs the mosquitto and mosquitto_passwd binaries",
    ),
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rewrite(conf: str, key: str, value: str) -> str:
    """Replace the one active `key ...` line; fail if the config no longer has exactly one."""
    pattern = re.compile(rf"^{key}\b.*$", re.MULTILINE)
    assert len(pattern.findall(conf)) == 1, f"expected one `{key}` line"
    return pattern.sub(f"{key} {value}", conf)


@contextlib.contextmanager
def _broker(conf_text: str, tmp: Path) -> Iterator[int]:
    port = _free_port()
    conf_text = _rewrite(conf_text, "listener", f"{port} 127.0.0.1")
    # Started as root, Mosquitto would drop to user "mosquitto", who cannot read tmp files.
    conf_text += f"\nuser {getpass.getuser()}\n"
    conf = tmp / "mosquitto.conf"
    conf.write_text(conf_text)
    log = (tmp / "mosquitto.log").open("wb")
    proc = subprocess.Popen([str(MOSQUITTO), "-c", str(conf)], stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 10.0
        while True:
            assert proc.poll() is None, f"mosquitto exited: {(tmp / 'mosquitto.log').read_text()}"
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            assert time.monotonic() < deadline, "mosquitto did not start listening"
            time.sleep(0.05)
        yield port
    finally:
        proc.terminate()  # only the process this test started
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
        log.close()


@pytest.fixture
def production_broker(tmp_path: Path) -> Iterator[int]:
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
    text = (CONF_DIR / "production.conf").read_text()
    text = _rewrite(text, "password_file", str(passwd))
    text = _rewrite(text, "acl_file", str(CONF_DIR / "acl"))
    text = _rewrite(text, "persistence_location", f"{tmp_path}/")
    with _broker(text, tmp_path) as port:
        yield port


@pytest.fixture
def dev_broker(tmp_path: Path) -> Iterator[int]:
    with _broker((CONF_DIR / "dev.conf").read_text(), tmp_path) as port:
        yield port


class Client:
    """A paho client that records what it receives; connect() raises on refusal."""

    def __init__(self, port: int, user: str | None, password: str | None = None, *, tag: str = "") -> None:
        self.port = port
        self.received: queue.Queue[tuple[str, bytes]] = queue.Queue()
        self._connack: queue.Queue[mqtt.ReasonCode] = queue.Queue()
        self._suback: queue.Queue[list[mqtt.ReasonCode]] = queue.Queue()
        self.c = mqtt.Client(
            callback_api_version=mqtt.CallbackAPIVersion.VERSION2,
            protocol=mqtt.MQTTv5,
            client_id=f"test-{user or 'anon'}{tag}-{port}",
        )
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
def _clients(port: int, *users: str) -> Iterator[list[Client]]:
    clients = [Client(port, u, PASSWORDS[u]) for u in users]
    try:
        for cl in clients:
            rc = cl.connect()
            assert not rc.is_failure, f"{cl}: connect refused: {rc}"
        yield clients
    finally:
        for cl in clients:
            cl.close()


def test_robot_publishes_its_own_telemetry_only(production_broker: int) -> None:
    with _clients(production_broker, "reachgate-server", "go2") as (server, go2):
        server.subscribe("reachgate/#")
        go2.publish("reachgate/robots/svea/odom", b"forged")  # another robot's stream
        go2.publish("reachgate/pipeline/proposal", b"forged")  # a server topic
        go2.publish("reachgate/robots/go2/odom", b"own")
        seen = server.until("reachgate/robots/go2/odom")
    assert seen == [("reachgate/robots/go2/odom", b"own")]


@pytest.mark.parametrize("stream", ["odom", "imu", "state", "camera", "status"])
def test_robot_may_publish_each_of_its_streams(production_broker: int, stream: str) -> None:
    with _clients(production_broker, "reachgate-server", "go2") as (server, go2):
        server.subscribe(f"reachgate/robots/go2/{stream}")
        go2.publish(f"reachgate/robots/go2/{stream}", b"x")
        assert server.until(f"reachgate/robots/go2/{stream}") == [
            (f"reachgate/robots/go2/{stream}", b"x")
        ]


def test_robot_reads_its_own_commands_only(production_broker: int) -> None:
    with _clients(production_broker, "reachgate-server", "go2") as (server, go2):
        go2.subscribe("reachgate/robots/go2/cmd", "reachgate/robots/svea/cmd", "reachgate/#")
        server.publish("reachgate/robots/svea/cmd", b"for svea")
        server.publish("reachgate/robots/svea/odom", b"svea telemetry")
        server.publish("reachgate/robots/go2/cmd", b"for go2")
        seen = go2.until("reachgate/robots/go2/cmd")
    # Delivered once per matching subscription (go2/cmd and reachgate/#), nothing else.
    assert {m for m in seen} == {("reachgate/robots/go2/cmd", b"for go2")}


def test_robot_cannot_forge_commands(production_broker: int) -> None:
    with _clients(production_broker, "reachgate-server", "go2", "svea") as (server, go2, svea):
        svea.subscribe("reachgate/robots/svea/cmd")
        go2.publish("reachgate/robots/svea/cmd", b"forged")
        go2.publish("reachgate/robots/go2/cmd", b"forged own")  # robots never write commands
        server.publish("reachgate/robots/svea/cmd", b"real")
        assert svea.until("reachgate/robots/svea/cmd") == [("reachgate/robots/svea/cmd", b"real")]


def test_anonymous_and_wrong_password_are_refused(production_broker: int) -> None:
    for client in (Client(production_broker, None), Client(production_broker, "go2", "wrong")):
        try:
            rc = client.connect()
            assert rc.is_failure, f"connection was accepted: {rc}"
        finally:
            client.close()


def test_dev_config_accepts_anonymous_on_loopback(dev_broker: int) -> None:
    assert re.search(r"^listener 1883 127\.0\.0\.1$", (CONF_DIR / "dev.conf").read_text(), re.M)
    client = Client(dev_broker, None)
    try:
        assert not client.connect().is_failure
        client.subscribe("reachgate/robots/go2/cmd")
        client.publish("reachgate/robots/go2/cmd", b"hello")
        assert client.until("reachgate/robots/go2/cmd") == [("reachgate/robots/go2/cmd", b"hello")]
    finally:
        client.close()


def test_the_server_account_may_use_the_scene_workers_shared_subscription(production_broker: int) -> None:
    """Scene workers subscribe `$share/scene/...` under the production ACL: each frame once."""
    from contracts import topics as T

    shared = T.shared("scene", T.SYNCED_FRAME)
    w1 = Client(production_broker, "reachgate-server", PASSWORDS["reachgate-server"], tag="-w1")
    assert not w1.connect().is_failure
    try:
        with _clients(production_broker, "reachgate-server") as (w0,):
            assert not any(rc.is_failure for rc in w0.subscribe(shared))
            assert not any(rc.is_failure for rc in w1.subscribe(shared))
            for i in range(4):
                w0.publish(T.SYNCED_FRAME, str(i).encode())
            time.sleep(0.5)
            got0 = [m for m in list(w0.received.queue) if m[0] == T.SYNCED_FRAME]
            got1 = [m for m in list(w1.received.queue) if m[0] == T.SYNCED_FRAME]
    finally:
        w1.close()
    assert sorted(got0 + got1) == [(T.SYNCED_FRAME, str(i).encode()) for i in range(4)]  # each once
    assert got0 and got1  # shared between the two
