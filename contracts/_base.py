"""Base class for every message contract, and the strict field types they are built from.

Every contract is frozen and forbids unknown fields: a robot or service that sends a
misspelled field gets a validation error at the boundary instead of a silently ignored
value. Times are seconds on the deployment clock (system epoch time on the lab server,
simulated seconds in the simulated lab). Poses are in the shared world frame: metres,
radians, counter-clockwise heading from the world x axis.

Fail closed at parse (DESIGN rule 10): every number field is `FiniteFloat` (NaN and ±Inf
are refused, the error names the field; JSON `NaN`/`Infinity` tokens are refused too) or
`StrictInt`, and nothing is coerced: "0.4" is not a speed, 1.0 is not a sequence number,
"true" is not a flag. A contract never serialises a non-finite number, because it can
never hold one.
"""

from __future__ import annotations

import math
import numbers
from typing import Annotated, Any, ClassVar, Self

from pydantic import AllowInfNan, BaseModel, ConfigDict, Strict
from pydantic_core import to_json

#: A real, finite number: no NaN, no ±Inf, no string, no bool. Integers are accepted
#: (JSON does not tell 1 from 1.0).
FiniteFloat = Annotated[float, Strict(), AllowInfNan(False)]
#: An integer that arrived as an integer (not "3", not 3.0, not true).
StrictInt = Annotated[int, Strict()]
#: A JSON boolean (not "yes", not 1).
StrictBool = Annotated[bool, Strict()]
#: A JSON string (never a number turned into text).
StrictStr = Annotated[str, Strict()]


def refuse_non_finite(value: Any, where: str = "") -> Any:
    """Walk a free-form JSON value (dicts, lists, numbers) and refuse NaN/±Inf anywhere.

    For the few contract fields that carry free-form data (a decision's certificate).
    A compiled encoder checks the whole value first (a certificate has hundreds of numbers
    and is built every cycle for every robot, its `None`s included): pydantic's JSON
    writer in `constants` mode writes every non-finite float as a `NaN`, `Infinity` or
    `-Infinity` token, so output without either word held none (a few µs, against tens
    for the strict stdlib encoder). Output with one (a non-finite float, or the word in a
    string), and a value it cannot write, are walked, which decides and names where."""
    if not where:
        try:
            out = to_json(value, inf_nan_mode="constants")
        except (TypeError, ValueError):
            out = None  # not JSON as such: walked below (only non-finite floats are refused)
        if out is not None and b"NaN" not in out and b"Infinity" not in out:
            return value
    return _walk_non_finite(value, where)


def _walk_non_finite(value: Any, where: str) -> Any:
    # Any real number type (a numpy float32 too, which is no `float`), never a bool or int.
    if isinstance(value, numbers.Real) and not isinstance(value, int) and not math.isfinite(value):
        raise ValueError(f"{where or 'value'} must be a finite number, got {value}")
    if isinstance(value, dict):
        for k, v in value.items():
            _walk_non_finite(v, f"{where}.{k}" if where else str(k))
    elif isinstance(value, list | tuple):
        for i, v in enumerate(value):
            _walk_non_finite(v, f"{where}[{i}]")
    return value


class Contract(BaseModel):
    """A message that crosses a process boundary."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    #: Short, stable name used for the exported JSON Schema file.
    schema_name: ClassVar[str] = ""

    def to_bytes(self) -> bytes:
        # pydantic's own JSON writer: the bytes `orjson.dumps(self.model_dump(mode="json"))`
        # gave, without building the dict first (tests/contracts: same bytes).
        return self.__pydantic_serializer__.to_json(self)

    @classmethod
    def from_bytes(cls, payload: bytes | str) -> Self:
        return cls.model_validate_json(payload)

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")
