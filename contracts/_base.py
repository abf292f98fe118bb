"""Base class for every message contract.

Every contract is frozen and forbids unknown fields: a robot or service that sends a
misspelled field gets a validation error at the boundary instead of a silently ignored
value. Times are seconds on the deployment clock (system epoch time on the lab server,
simulated seconds in the simulated lab). Poses are in the shared world frame: metres,
radians, counter-clockwise heading from the world x axis.
"""

from __future__ import annotations

from typing import Any, ClassVar, Self

import orjson
from pydantic import BaseModel, ConfigDict


class Contract(BaseModel):
    """A message that crosses a process boundary."""

    model_config = ConfigDict(frozen=True, extra="forbid", ser_json_inf_nan="constants")

    #: Short, stable name used for the exported JSON Schema file.
    schema_name: ClassVar[str] = ""

    def to_bytes(self) -> bytes:
        return orjson.dumps(self.model_dump(mode="json"))

    @classmethod
    def from_bytes(cls, payload: bytes | str) -> Self:
        return cls.model_validate_json(payload)

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")
