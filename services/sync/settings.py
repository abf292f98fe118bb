"""Settings of gate 1 (timestamp synchronisation)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class SyncSettings(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    #: Decision cycle: a state packet is attempted this often.
    rate_hz: float = Field(30.0, gt=0)
    #: ε_t of paper eq. 2 per stream (s). A pair (a, b) must satisfy
    #: |t_a − t_b| ≤ max(ε_a, ε_b): each stream says how far it may lag the others.
    #: The state stream is slow and slowly varying, so it is allowed more.
    tolerance: dict[str, float] = Field(
        default_factory=lambda: {"odom": 0.05, "imu": 0.05, "camera": 0.05, "state": 0.25}
    )
    #: A packet whose oldest stamp is older than this (s) is stale → HOLD.
    max_age: float = Field(0.25, gt=0)
    #: Stamps further than this in the future (s) mean clock skew → rejected.
    max_future: float = Field(0.05, ge=0)
    #: How long a new frame may wait for the other streams to catch up (s).
    frame_wait: float = Field(0.05, ge=0)
    #: Messages kept per stream for alignment.
    buffer: int = Field(16, ge=2)
