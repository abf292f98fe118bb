"""Binary framing of camera frames: a small header, then the JPEG bytes.

Layout: b"RGF1" | uint32 big-endian header length | header JSON | JPEG bytes. Robots
send a CameraFrameHeader; the sync gate republishes admitted frames with the whole
SyncedPacket (frame reference and camera pose at frame time) as the header. JPEG is never base64-encoded inside JSON: that inflates every frame by a
third and costs a decode per hop.
"""

from __future__ import annotations

import struct
from typing import TypeVar

from contracts._base import Contract
from contracts.telemetry import CameraFrameHeader

H = TypeVar("H", bound=Contract)

MAGIC = b"RGF1"
_LEN = struct.Struct(">I")
#: Largest header accepted; protects against a corrupt length field.
MAX_HEADER = 4096


class FrameDecodeError(ValueError):
    """A camera frame payload is not a valid RGF1 frame."""


def encode_frame(header: Contract, jpeg: bytes) -> bytes:
    head = header.to_bytes()
    return MAGIC + _LEN.pack(len(head)) + head + jpeg


def decode_frame(payload: bytes, model: type[H] = CameraFrameHeader) -> tuple[H, bytes]:  # type: ignore[assignment]
    if len(payload) < 8 or payload[:4] != MAGIC:
        raise FrameDecodeError("missing RGF1 magic")
    (n,) = _LEN.unpack_from(payload, 4)
    if n > MAX_HEADER or 8 + n > len(payload):
        raise FrameDecodeError(f"header length {n} out of range")
    try:
        header = model.from_bytes(payload[8 : 8 + n])
    except ValueError as exc:
        raise FrameDecodeError(f"invalid frame header: {exc}") from exc
    jpeg = payload[8 + n :]
    if not jpeg.startswith(b"\xff\xd8"):
        raise FrameDecodeError("payload after header is not a JPEG (no SOI marker)")
    return header, jpeg
