"""Commands are authenticated end to end: the agent moves only on packets signed by the
command service's key; forged, tampered, unsigned and replayed packets change nothing."""

from __future__ import annotations

from pathlib import Path

import pytest

from contracts import CommandPacket, Decision, DecisionLabel, Sigma, Verdict
from contracts import topics as T
from services.agent.service import RobotAgent
from services.command.service import CommandService
from services.settings import RobotConfig, Settings
from shared.bus.memory import MemoryBroker
from shared.clock import SimClock
from shared.runtime import start_service, stop_service
from shared.signing import (
    SigningError,
    canonical_bytes,
    generate_keypair,
    load_signing_key,
    load_verify_keys,
    sign,
    signature_refusal,
)
from tests.fakes.robots import KinematicRobot


def _packet(seq: int = 1, t_k: float = 10.0, v: float = 0.3) -> CommandPacket:
    return CommandPacket(robot_id="svea", seq=seq, cycle_id=seq, t_k=t_k, t_state=t_k, T_valid=1.5,
                         u_safe={"v": v, "omega": 0.0}, d=DecisionLabel.PROCEED, sigma=Sigma.SAFE,
                         reason="verified")


@pytest.fixture
def keys(tmp_path: Path) -> tuple[Path, Path]:
    return generate_keypair(tmp_path / "keys")


def test_a_signature_survives_the_wire_and_any_change_breaks_it(keys: tuple[Path, Path], tmp_path: Path):
    private, public = keys
    key, (pub,) = load_signing_key(private), load_verify_keys([public], field="f")
    signed = sign(_packet(), key)
    received = CommandPacket.from_bytes(signed.to_bytes())
    assert signature_refusal(received, [pub]) is None
    assert canonical_bytes(received) == canonical_bytes(_packet())  # the signature is not signed
    for change in ({"u_safe": {"v": 0.6, "omega": 0.0}}, {"seq": 2}, {"t_k": 10.5}, {"T_valid": 1.4},
                   {"robot_id": "go2"}, {"t_state": 10.5}, {"epoch": 9}):
        tampered = CommandPacket.model_validate({**received.to_dict(), **change})
        assert signature_refusal(tampered, [pub]) == "bad_signature", change
    assert signature_refusal(_packet(), [pub]) == "unsigned_command"
    assert signature_refusal(received.model_copy(update={"signature": "%%%"}), [pub]) == "bad_signature"
    other_priv, other_pub = generate_keypair(tmp_path / "other")
    assert signature_refusal(sign(_packet(), load_signing_key(other_priv)), [pub]) == "bad_signature"
    # Rotation: an agent that holds the old and the new public key accepts both.
    both = load_verify_keys([public, other_pub], field="f")
    assert signature_refusal(sign(_packet(), load_signing_key(other_priv)), both) is None
    assert signature_refusal(signed, []) == "bad_signature"  # no key to check against: refused


def test_key_files_that_are_missing_or_wrong_are_named(keys: tuple[Path, Path], tmp_path: Path):
    private, public = keys
    with pytest.raises(SigningError, match="command.signing_key_file: cannot read"):
        load_signing_key(tmp_path / "nope.key")
    with pytest.raises(SigningError, match="not an unencrypted PEM private key"):
        load_signing_key(public)
    with pytest.raises(SigningError, match=r"robots.svea.command_public_keys: .* is not a PEM public key"):
        load_verify_keys([private], field="robots.svea.command_public_keys")


class _Run:
    """The command service and the SVEA's agent on the in-memory bus, in simulated time."""

    def __init__(self, keys: tuple[Path, Path], tmp_path: Path) -> None:
        private, public = keys
        robot_cfg = RobotConfig(platform="svea", footprint_radius=0.32, command_public_keys=(str(public),))
        self.settings = Settings(robots={"svea": robot_cfg}, command={"signing_key_file": private})
        self.clock = SimClock(start=10.0)
        self.broker = MemoryBroker()
        self.robot = KinematicRobot(self.clock, (0.0, 0.0, 0.0), platform="svea")
        self.agent = RobotAgent("svea", self.robot, robot_cfg, keep_log=True)
        self.forger = self.broker.client("forger")
        self.seen: list[CommandPacket] = []

    async def start(self) -> None:
        self.command_ctx = await start_service(CommandService(self.settings), bus=self.broker.client("command"),
                                               clock=self.clock, heartbeat=False)
        self.agent_ctx = await start_service(self.agent, bus=self.broker.client("agent"), clock=self.clock,
                                             heartbeat=False)
        await self.forger.start()

        async def record(msg):  # type: ignore[no-untyped-def]
            self.seen.append(CommandPacket.from_bytes(msg.payload))
        await self.forger.subscribe(T.command("svea"), record)
        await self.broker.settle()

    async def decide(self, v: float = 0.3) -> None:
        now = self.clock.now()
        d = Decision(cycle_id=1, robot_id="svea", stamp=now, sensor_stamp=now - 0.02, label=DecisionLabel.PROCEED,
                     sigma=Sigma.SAFE, verdict=Verdict.SAFE, reason="verified", u_safe={"v": v, "omega": 0.0},
                     verified_until=now + 1.4, t_state=now - 0.02, valid_until_robot=now + 1.4)
        await self.forger.publish(T.decision("svea"), d.to_bytes())
        await self.broker.settle()

    async def inject(self, pkt: CommandPacket) -> None:
        await self.forger.publish(T.command("svea"), pkt.to_bytes())
        await self.broker.settle()

    async def stop(self) -> None:
        await stop_service(self.agent_ctx)
        await stop_service(self.command_ctx)
        await self.forger.close()


async def test_the_agent_moves_only_on_commands_signed_by_the_command_service(keys, tmp_path):
    run = _Run(keys, tmp_path)
    await run.start()
    try:
        # A forged packet (no signature, or signed with another key) moves nothing.
        other_priv, _ = generate_keypair(tmp_path / "attacker")
        await run.inject(_packet(seq=100, t_k=run.clock.now(), v=0.5))
        await run.inject(sign(_packet(seq=101, t_k=run.clock.now(), v=0.5), load_signing_key(other_priv)))
        assert run.agent.applied == (0.0, 0.0)
        assert run.agent_ctx.counters["rejected.unsigned_command"] == 1
        assert run.agent_ctx.counters["rejected.bad_signature"] == 1
        # The command service's own signed packet moves the robot.
        await run.decide(v=0.3)
        genuine = [p for p in run.seen if p.signature and p.seq < 100]
        assert genuine and genuine[-1].sigma is Sigma.SAFE
        assert run.agent.applied == (0.3, 0.0)
        # A replay of that genuine packet is refused by its sequence number.
        await run.inject(genuine[-1])
        assert run.agent_ctx.counters["rejected.old_seq"] == 1
        # A tampered copy of it (faster) is refused before anything else.
        tampered = genuine[-1].model_copy(update={"u_safe": genuine[-1].u_safe.model_copy(update={"v": 0.9}),
                                                  "seq": genuine[-1].seq + 1})
        await run.inject(tampered)
        assert run.agent.applied == (0.3, 0.0)
        assert run.agent_ctx.counters["rejected.bad_signature"] == 2
    finally:
        await run.stop()


def test_reachgate_keys_writes_a_pair_and_a_bad_key_file_is_a_named_startup_error(tmp_path: Path):
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-m", "shared.cli", "keys", "--out", str(tmp_path / "k")], cwd=root,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "k" / "command.key").stat().st_mode & 0o077 == 0  # private key not world-readable
    load_verify_keys([tmp_path / "k" / "command.pub"], field="f")
    env = {"REACHGATE_COMMAND__SIGNING_KEY_FILE": str(tmp_path / "k" / "command.pub"),
           "REACHGATE_BROKER_URL": "mqtt://127.0.0.1:9", "PATH": "/usr/bin:/bin"}
    bad = subprocess.run([sys.executable, "-m", "shared.cli", "serve", "command"], cwd=root, env=env,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2
    assert "command.signing_key_file" in bad.stderr and "not an unencrypted PEM private key" in bad.stderr
