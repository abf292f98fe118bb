"""Settings of gate 4 (zonotope reachability)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class ReachSettings(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    #: Δt (s) and N of the tube (paper: 0.1 s × 15 = 1.5 s).
    dt: float = Field(0.1, gt=0)
    steps: int = Field(15, gt=0)
    #: Execution phase of a verified command (s; passive safety with a verified stop,
    #: issue 12): the gate proves that executing the command for this long and then the
    #: platform's stop manoeuvre to standstill stays safe, and the command is valid for
    #: no longer (the agent's watchdog stops the robot at its expiry, DESIGN rule 8).
    #: Commands are renewed every cycle (30 Hz), so this only has to cover the delivery
    #: of the next one; a shorter commitment lets a robot near a person prove it can stop
    #: before any possible contact instead of proving 1.5 s of motion. Rounded up to
    #: whole steps of `dt`. None: the paper's horizon `steps` holds execution and stop.
    commit_s: float | None = Field(0.4, gt=0)
    #: Candidate arcs per robot per cycle (paper: 9).
    n_candidates: int = Field(9, gt=0)
    #: Girard reduction order of the stored 3-D sets (None: unreduced; the predicates
    #: use the reduced 2-D projections either way).
    max_order: int | None = Field(None, ge=3)
    #: Dynamic obstacles are re-inflated for this many bands of tube steps (each band by
    #: the motion up to its last step): more bands, less conservatism, more compile work.
    dynamic_bands: int = Field(5, ge=1)
    #: Initial-set half-width = k_sigma · σ (localisation) + motion during the latency.
    #: The noise budget's one k_σ: it must equal geometry.conversion.inflation.k_sigma
    #: (the settings refuse two; shared/geometry/inflation.py).
    k_sigma: float = Field(3.0, gt=0)
    #: Allowance (s) added to the measured age of a robot's state for the initial set: the
    #: gate's own work between the packet's arrival (where the age is measured) and the
    #: decision's time (where the tube starts). Delivery after that is in the tube: its
    #: execution hull holds every command the robot may still be executing.
    delivery_allowance_s: float = Field(0.05, ge=0)
    #: A proposal older than this (s) is not used: the robot waits (fail closed).
    proposal_max_age_s: float = Field(3.0, gt=0)
    #: After a withheld decision a robot waits this long (s) before motion is approved
    #: again (anti-chatter; only ever withholds). 0 disables it. Not after a hold the
    #: reasoner asked for, when the gate finds the release will last the dwell
    #: (`TeamGate._released_to_last`: still verified at the dwell's end, people aged by it).
    reapproval_dwell_s: float = Field(0.3, ge=0)
    #: Approvals creeping no faster than this (m/s, |v| > 0) skip the dwell (issue 12).
    dwell_exempt_speed_mps: float = Field(0.1, ge=0)
    #: Risk score: clearance scale (m) of the obstacle term and of the corridor term.
    risk_obstacle_scale_m: float = Field(1.0, gt=0)
    risk_corridor_scale_m: float = Field(0.4, gt=0)
    #: Candidates steer toward the point this far ahead on the scene's candidate path (m).
    path_lookahead_m: float = Field(1.0, gt=0)
    #: A SAFE arc whose |ω| exceeds this (rad/s) is labelled TURN_LEFT / TURN_RIGHT.
    turn_label_omega: float = Field(0.35, ge=0)
    #: YIELD (issue 12): the yielding robot seeks r_self + r_other + this (m) off the way of
    #: each robot it gives way to, along the next `yield_way_m` metres of that way.
    yield_margin_m: float = Field(0.8, ge=0)
    yield_way_m: float = Field(4.0, gt=0)
    #: Progress rule: a SAFE turn on the spot is chosen only if turning on in the same
    #: direction for at most this long (s) reaches a heading from which a translating
    #: candidate is verified; headings are probed every `turn_probe_rad`. Else the robot
    #: holds (`no_progress`), and it never reverses the direction of a turn in progress.
    turn_exit_s: float = Field(3.0, gt=0)
    turn_probe_rad: float = Field(0.2, gt=0)
    #: Among SAFE candidates, an arc ending closer than this (m) to the corridor's
    #: boundary costs the shortfall as metres of progress, and a steering target that
    #: close moves inward by the shortfall (keeps a robot centred in a narrow passage,
    #: where its tube has the most room, instead of cutting the corner the shortest path
    #: hugs). 0 disables both.
    centre_margin_m: float = Field(0.3, ge=0)
    #: A robot passing another steers to r_self + r_other + this (m) beside it.
    pass_margin_m: float = Field(0.5, ge=0)
    #: After an approval is cut short (the robot's next gate verdict, within `commit_s` of
    #: it, withholds: it is stopped again at once), the robot tries the slow CREEP fan
    #: first for this long, s. In a doorway, facing a jamb, the cruise fan is provable from
    #: standing but not once moving (every new commitment reaches further), and the robot
    #: starts and stops a centimetre at a time; creeping, each commitment is short enough to
    #: be renewed. Selection only (the creep is verified like any candidate); 0 disables.
    creep_after_cut_s: float = Field(3.0, ge=0)
    #: A scene (or a scene failure event) stamped further than this ahead of the gate's
    #: clock is refused (s): it could otherwise pin the gate ("older_scene" for every real
    #: scene after it).
    max_future_s: float = Field(0.05, ge=0)
    #: Clock offsets (DESIGN rule 9): a robot is held (`clock_offset`) while its offset
    #: θ = t_robot − t_server is unknown, known only within more than
    #: `max_clock_offset_error_s`, or may exceed `max_clock_offset_s` (the sync gate's
    #: stamp windows compare robots' stamps directly, so offsets must stay small).
    max_clock_offset_s: float = Field(0.25, gt=0)
    max_clock_offset_error_s: float = Field(0.05, gt=0)
    #: Largest drift rate of a robot clock against the server's (1e-4 = 100 ppm); every
    #: offset bound widens by it with its age.
    clock_drift_bound: float = Field(1e-4, ge=0, lt=0.01)
    #: Offset observations older than this (s) are forgotten.
    clock_window_s: float = Field(10.0, gt=0)
