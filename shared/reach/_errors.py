"""Exceptions of the reachability engine.

Exception tree::

    ReachError                      root of everything this package raises on purpose
    └── ReachInputError(ValueError) an argument has the wrong shape, is NaN/inf,
                                    is out of range or is empty; carries
                                    ``argument`` (the parameter name) and
                                    ``expected`` (what would have been accepted)

Public entry points validate once and raise :class:`ReachInputError`; the
vectorised kernels behind them never validate.
"""

from __future__ import annotations

__all__ = ["ReachError", "ReachInputError"]


class ReachError(Exception):
    """Root of the exceptions raised by :mod:`shared.reach`."""


class ReachInputError(ReachError, ValueError):
    """An argument of a public entry point is invalid.

    Attributes:
        argument: name of the offending parameter (e.g. ``"dt"``).
        expected: human-readable description of what is accepted.
        got: short description of what was passed (may be empty).
    """

    def __init__(self, argument: str, expected: str, got: object = "") -> None:
        self.argument = argument
        self.expected = expected
        self.got = str(got)
        message = f"invalid {argument!s}: expected {expected}"
        if self.got:
            message += f", got {self.got}"
        super().__init__(message)
