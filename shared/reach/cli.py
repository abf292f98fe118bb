"""Command-line entry points of the reach engine (wired into ``reachgate`` by the project CLI).

* ``reachgate tube ...``  → :func:`tube_main`: prints the 2-D position (+footprint)
  time-interval sets of one input as JSON, world frame, metres, seconds.

Bad arguments exit with status 2 and an argparse-style message naming the
argument.
"""

from __future__ import annotations

import argparse
import json

from ._errors import ReachInputError
from .footprint import Disc
from .tube import DEFAULT_DISTURBANCE, reach_tube

__all__ = ["tube_main"]

_FLAG = {
    "x0": "--x",
    "x_radius": "--x-radius",
    "u": "--v/--omega",
    "du": "--dv/--domega",
    "disturbance": "--disturbance",
    "dt": "--dt",
    "steps": "--steps",
    "radius": "--footprint-radius",
    "pos_generators": "--pos-generators",
}


def tube_main(argv: list[str]) -> int:
    """``reachgate tube --x PX PY THETA --x-radius RX RY RT --v V --omega W ...``; returns the exit code."""
    p = argparse.ArgumentParser(
        prog="reachgate tube", description="Print a sound reachable tube as JSON."
    )
    p.add_argument(
        "--x",
        nargs=3,
        type=float,
        required=True,
        metavar=("PX", "PY", "THETA"),
        help="initial state",
    )
    p.add_argument(
        "--x-radius",
        nargs=3,
        type=float,
        default=[0.0, 0.0, 0.0],
        metavar=("RX", "RY", "RTHETA"),
        help="initial-box half-widths (m, m, rad)",
    )
    p.add_argument("--v", type=float, required=True, help="nominal speed v [m/s]")
    p.add_argument("--omega", type=float, required=True, help="nominal turn rate ω [rad/s]")
    p.add_argument("--dv", type=float, default=0.0, help="speed half-width δv [m/s]")
    p.add_argument("--domega", type=float, default=0.0, help="turn-rate half-width δω [rad/s]")
    p.add_argument(
        "--disturbance",
        nargs=3,
        type=float,
        default=list(DEFAULT_DISTURBANCE),
        metavar=("WX", "WY", "WT"),
        help="disturbance rate bounds W",
    )
    p.add_argument("--dt", type=float, default=0.1, help="step Δt [s]")
    p.add_argument("--steps", type=int, default=15, help="number of steps N")
    p.add_argument(
        "--footprint-radius", type=float, default=0.0, help="disc footprint radius [m] (0: point)"
    )
    p.add_argument(
        "--pos-generators", type=int, default=6, help="2-D Girard order before the footprint"
    )
    args = p.parse_args(argv)
    try:
        fp = Disc(args.footprint_radius) if args.footprint_radius != 0.0 else None
        tube = reach_tube(
            args.x,
            [args.v, args.omega],
            x_radius=args.x_radius,
            du=[args.dv, args.domega],
            disturbance=args.disturbance,
            dt=args.dt,
            steps=args.steps,
            footprint=fp,
            pos_generators=args.pos_generators,
        )
    except ReachInputError as exc:
        p.error(f"argument {_FLAG.get(exc.argument, exc.argument)}: {exc}")
    d = tube.to_dict(0)
    print(json.dumps({"steps": d["steps"]}))
    return 0
