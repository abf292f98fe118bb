"""Settings of gate 5 (command freshness and publication)."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field


class CommandSettings(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    #: T_valid (s) for scenes without dynamic obstacles (paper: 1.5 s).
    t_valid_static: float = Field(1.5, gt=0)
    #: T_valid (s) for scenes with a dynamic obstacle (paper: 2.0 s).
    t_valid_dynamic: float = Field(2.0, gt=0)
    #: Most HOLD/STOP packets per robot per second sent for failure events.
    directive_rate_hz: float = Field(30.0, gt=0)
    #: Ed25519 private key (PEM) the service signs every command packet with
    #: (shared/signing.py). None: packets go out unsigned, and only agents without a
    #: configured public key accept them.
    signing_key_file: Path | None = None
