"""Settings of the reasoner (symbolic proposal; advisory only)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class ReasonerSettings(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    #: rules: the deterministic rule-based reasoner (embedded default); ollama: Qwen3;
    #: optimistic: always PROCEED (baseline; leaves every refusal to the reach gate).
    backend: Literal["rules", "ollama", "optimistic"] = "rules"
    ollama_host: str = "http://127.0.0.1:11434"
    ollama_model: str = "qwen3:8b"
    timeout_s: float = Field(2.0, gt=0)
    #: Added model latency on the service clock (s), as for the scene gate (paper: 300 ms).
    extra_latency_s: float = Field(0.0, ge=0)
    #: Rule reasoner: look-ahead distance along the heading to the goal (m).
    lookahead_m: float = Field(2.0, gt=0)
    #: Rule reasoner: a robot this close to its goal holds (m).
    goal_tolerance_m: float = Field(0.35, gt=0)
