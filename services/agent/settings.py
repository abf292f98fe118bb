"""Settings of a robot agent (the robot-side guard and watchdog)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class AgentSettings(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    #: The watchdog re-applies the guarded velocity this often (Hz); it also wakes at the
    #: exact expiry of the command in force, so the stop manoeuvre starts on time.
    watchdog_hz: float = Field(20.0, gt=0)
    #: Largest T_valid (s) a command may carry; longer ones are refused
    #: (`outside_limits:T_valid`). Default: the dynamic-scene T_valid of gate 5.
    t_valid_max: float = Field(2.0, gt=0)
