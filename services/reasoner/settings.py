"""Settings of the reasoner (symbolic proposal; advisory only)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from services.reasoner.precedence import PrecedenceSettings
from shared.ollama import OllamaOptions


class ReasonerSettings(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    #: rules: the deterministic rule-based reasoner (embedded default); ollama: Qwen3;
    #: optimistic: always PROCEED (baseline; leaves every refusal to the reach gate).
    backend: Literal["rules", "ollama", "optimistic"] = "rules"
    ollama_host: str = "http://127.0.0.1:11434"
    ollama_model: str = "qwen3:8b"
    #: Model call budget (s); checked at start-up against T_valid and the proposal age limit.
    timeout_s: float = Field(1.0, gt=0)
    #: Sampling, context and residency of the Ollama model (sent with every call).
    ollama_seed: int = 0
    ollama_temperature: float = Field(0.0, ge=0)
    ollama_num_predict: int = Field(256, gt=0)
    ollama_num_ctx: int = Field(4096, gt=0)
    ollama_keep_alive: str = "30m"
    #: Load the model with a one-token call at start-up, waiting at most this long (s).
    warm_up: bool = True
    warm_up_timeout_s: float = Field(120.0, gt=0)
    #: Added model latency on the service clock (s), as for the scene gate (paper: 300 ms).
    extra_latency_s: float = Field(0.0, ge=0)
    #: Rule reasoner: look-ahead distance along the heading to the goal (m).
    lookahead_m: float = Field(2.0, gt=0)
    #: Rule reasoner: a robot this close to its goal holds (m).
    goal_tolerance_m: float = Field(0.35, gt=0)
    #: Precedence between robots whose ways meet (services/reasoner/precedence.py):
    #: `clearing` = the robot closer to clearing the conflict goes first, `fixed` = the
    #: order of `priority`. The other robot is proposed YIELD (rule reasoner; the LLM is
    #: told the same precedence). Advisory: the reach gate verifies every motion.
    precedence: Literal["clearing", "fixed"] = "clearing"
    #: Robot ids, first goes first (`fixed`; the tie-break of `clearing`). Robots not
    #: listed follow in configuration order.
    priority: list[str] = Field(default_factory=list)
    #: Ways within r_i + r_j + this (m) of the other robot meet (a conflict).
    conflict_margin_m: float = Field(0.5, ge=0)
    #: Length (m) of each robot's way ahead tested for conflicts.
    conflict_lookahead_m: float = Field(3.0, gt=0)

    def precedence_settings(self) -> PrecedenceSettings:
        return PrecedenceSettings(rule=self.precedence, priority=tuple(self.priority),
                                  margin_m=self.conflict_margin_m)

    def ollama_options(self) -> OllamaOptions:
        return OllamaOptions(seed=self.ollama_seed, temperature=self.ollama_temperature,
                             num_predict=self.ollama_num_predict, num_ctx=self.ollama_num_ctx,
                             keep_alive=self.ollama_keep_alive)
