"""Commands authenticated end to end: Ed25519 signatures from the command service to
the robot agent.

The broker's ACL already lets only the command service's account publish on a command
topic; a signature makes the command itself the proof, so a compromised broker, another
service's credentials or a forged packet on the wire cannot move a robot. The command
service signs every `CommandPacket` as the last step before publishing, over its
canonical JSON (sorted keys, every field except `signature`: robot id, seq, epoch,
stamps, velocity, directive, trace). The agent verifies before anything else and refuses
unsigned or wrongly signed packets. Replays of a genuine packet are refused by the agent's
sequence numbers and freshness check, which the signature makes unforgeable.

Ed25519 rather than a shared secret: a robot holds only public keys, so a robot that is
taken apart yields nothing that could command another robot. Keys are PEM files named by
configuration; an agent accepts any of a list of public keys, which is the rotation
story (README: add the new public key to every robot, switch the server's private key,
then drop the old public key).

This module never decides motion: it says whether a packet carries a valid signature.
"""

from __future__ import annotations

import base64
import binascii
from collections.abc import Sequence
from pathlib import Path
from typing import TypeVar

import orjson
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from contracts import Contract

__all__ = [
    "SigningError",
    "canonical_bytes",
    "generate_keypair",
    "load_signing_key",
    "load_verify_keys",
    "sign",
    "signature_refusal",
]

SignedT = TypeVar("SignedT", bound=Contract)


class SigningError(ValueError):
    """A key file that is missing, unreadable or of the wrong kind; names the file."""


def canonical_bytes(message: Contract) -> bytes:
    """What is signed: the message's JSON with sorted keys, without its `signature`."""
    return orjson.dumps(message.model_dump(mode="json", exclude={"signature"}), option=orjson.OPT_SORT_KEYS)


def sign(message: SignedT, key: Ed25519PrivateKey) -> SignedT:
    sig = base64.b64encode(key.sign(canonical_bytes(message))).decode("ascii")
    return message.model_copy(update={"signature": sig})


def signature_refusal(message: Contract, keys: Sequence[Ed25519PublicKey]) -> str | None:
    """None when `message` carries a valid signature by one of `keys`, else the reason
    (`unsigned_command`, `bad_signature`). No keys configured refuses too: an agent that
    cannot check a signature must not trust one."""
    sig = getattr(message, "signature", None)
    if not sig:
        return "unsigned_command"
    try:
        raw = base64.b64decode(sig, validate=True)
    except (binascii.Error, ValueError):
        return "bad_signature"
    data = canonical_bytes(message)
    for key in keys:
        try:
            key.verify(raw, data)
            return None
        except InvalidSignature:
            continue
    return "bad_signature"


def _read(path: Path | str, field: str) -> bytes:
    p = Path(path)
    try:
        return p.read_bytes()
    except OSError as exc:
        raise SigningError(f"{field}: cannot read {str(p)!r} ({exc.strerror})") from exc


def load_signing_key(path: Path | str, *, field: str = "command.signing_key_file") -> Ed25519PrivateKey:
    data = _read(path, field)
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError) as exc:
        raise SigningError(f"{field}: {str(path)!r} is not an unencrypted PEM private key") from exc
    if not isinstance(key, Ed25519PrivateKey):
        raise SigningError(f"{field}: {str(path)!r} is not an Ed25519 key")
    return key


def load_verify_keys(paths: Sequence[Path | str], *, field: str) -> list[Ed25519PublicKey]:
    keys = []
    for path in paths:
        data = _read(path, field)
        try:
            key = serialization.load_pem_public_key(data)
        except (ValueError, TypeError) as exc:
            raise SigningError(f"{field}: {str(path)!r} is not a PEM public key") from exc
        if not isinstance(key, Ed25519PublicKey):
            raise SigningError(f"{field}: {str(path)!r} is not an Ed25519 public key")
        keys.append(key)
    return keys


def generate_keypair(folder: Path | str, name: str = "command") -> tuple[Path, Path]:
    """Write `<name>.key` (private, mode 0600) and `<name>.pub` into `folder`."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    key = Ed25519PrivateKey.generate()
    priv, pub = folder / f"{name}.key", folder / f"{name}.pub"
    priv.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                       serialization.NoEncryption()))
    priv.chmod(0o600)
    pub.write_bytes(key.public_key().public_bytes(serialization.Encoding.PEM,
                                                  serialization.PublicFormat.SubjectPublicKeyInfo))
    return priv, pub
