"""reachgate reachability engine: sound zonotope tubes, predicates and the decision rule.

Pure library (no I/O, no MQTT).  World frame, metres, radians, seconds.
Zonotopes follow CORA: center c (..., n), generators G (..., n, m) as columns.
Nothing here approves motion that was not verified on a sound tube
(conservative linearisation, Althoff 2008; Girard 2005 reduction; CORA enclose).
"""

from ._errors import ReachError, ReachInputError
from .candidates import MODES, generate_candidates, nominal_endpoints, select_best
from .decision import REPLAN, SAFE, STOP, Certificate, Violation, certify, decide
from .footprint import Disc, Footprint, Rectangle, footprint_generators
from .gate import (
    GateResult,
    ReachConfig,
    RobotReachSpec,
    candidate_tube,
    committed_tube,
    other_robot_tube,
    other_robot_tubes,
    verify_cycle,
    verify_robot,
    verify_robots,
)
from .interval import (
    Interval,
    interval,
    interval_abs_max,
    interval_add,
    interval_cos,
    interval_mul,
    interval_sin,
    sup_abs_cos_sin,
)
from .predicates import (
    TOL,
    CompiledCorridor,
    CompiledObstacles,
    PredicateResult,
    StepwiseObstacles,
    compile_corridor,
    compile_obstacles,
    concat_obstacles,
    eta_cor,
    eta_int,
    eta_obs,
    sets_intersect_sets,
)
from .stop import StopManoeuvre, input_schedule, stop_steps
from .tube import DEFAULT_DISTURBANCE, Tube, reach_tube
from .unicycle import FP_PAD, UnicycleSets, unicycle_sets
from .zonotope import (
    Zonotope,
    add_box,
    contains_points,
    enclose,
    interval_hull,
    linear_map,
    minkowski_sum,
    polygon_vertices,
    project,
    reduce_girard,
    support,
)

__all__ = [
    "Certificate",
    "CompiledCorridor",
    "CompiledObstacles",
    "DEFAULT_DISTURBANCE",
    "Disc",
    "FP_PAD",
    "Footprint",
    "GateResult",
    "Interval",
    "MODES",
    "PredicateResult",
    "REPLAN",
    "ReachConfig",
    "ReachError",
    "ReachInputError",
    "Rectangle",
    "RobotReachSpec",
    "SAFE",
    "STOP",
    "StepwiseObstacles",
    "StopManoeuvre",
    "TOL",
    "Tube",
    "UnicycleSets",
    "Violation",
    "Zonotope",
    "add_box",
    "candidate_tube",
    "certify",
    "committed_tube",
    "compile_corridor",
    "compile_obstacles",
    "concat_obstacles",
    "contains_points",
    "decide",
    "enclose",
    "eta_cor",
    "eta_int",
    "eta_obs",
    "footprint_generators",
    "generate_candidates",
    "input_schedule",
    "interval",
    "interval_abs_max",
    "interval_add",
    "interval_cos",
    "interval_hull",
    "interval_mul",
    "interval_sin",
    "linear_map",
    "minkowski_sum",
    "nominal_endpoints",
    "other_robot_tube",
    "other_robot_tubes",
    "polygon_vertices",
    "project",
    "reach_tube",
    "reduce_girard",
    "select_best",
    "sets_intersect_sets",
    "stop_steps",
    "sup_abs_cos_sin",
    "support",
    "unicycle_sets",
    "verify_cycle",
    "verify_robot",
    "verify_robots",
]
