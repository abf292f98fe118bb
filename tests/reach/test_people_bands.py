"""A tracked person's set for a band of tube steps holds the person at every age of the
band (DESIGN rule 2 over each step's whole time interval).

Found by a red-team pass: the band's set was the tracked prediction at the band's END age
only. The tracked set moves with the velocity estimate while it grows, so it left behind
where the person was at the band's first steps: a robot standing in contact with a
braking person at t = now passed η_obs for its whole tube (0.09 m outside the set at step
0 with the default 5 bands, 0.11 m with a 50 ms camera clock offset bound).
"""

from __future__ import annotations

import numpy as np
from shapely.geometry import Point

from services.reach.stepwise import StepwiseInflation
from shared.geometry.tracking import predicted, predicted_over
from shared.reach import eta_obs, reach_tube
from tests.fakes.braking_person import (
    ACCEL,
    BAND_STEPS,
    DT,
    R_BODY,
    R_ROBOT,
    T_N,
    V_PED,
    braking_person,
    tracked,
    tracked_obstacle,
)


def test_a_robot_in_contact_with_a_braking_tracked_person_is_refused_at_the_first_step() -> None:
    person, rc = tracked_obstacle()
    assert person.velocity is not None and person.velocity[0] > 2.0  # the estimate overshoots
    now = T_N + 0.3  # the scene is 0.3 s old at the decision
    for shift_low in (0.0, -0.05):  # the camera clock's offset known exactly, or within 50 ms
        bands = StepwiseInflation([person], rc, pedestrian_speed=V_PED, dt=DT, band_steps=BAND_STEPS,
                                  accel=ACCEL).at(now, 8, 0.0, shift_low)
        # A robot standing with its body touching the person's trailing edge at t = now.
        x = braking_person(now)[0] - R_BODY - R_ROBOT + 1e-3
        tube = reach_tube([x, 0.0, 0.0], [[0.0, 0.0]], x_radius=[1e-4] * 3, du=[0.0, 0.0],
                          disturbance=[0.0] * 3, dt=DT, steps=8)
        result = eta_obs(tube, bands)
        assert not result.ok[0] and result.step[0] == 0


def test_a_band_set_holds_the_tracked_prediction_at_every_age_of_the_band() -> None:
    track = tracked()
    footprint = Point(0.0, 0.0).buffer(R_BODY, quad_segs=16)
    for lo, hi in ((0.3, 0.6), (0.25, 0.6), (0.0, 1.5), (0.9, 1.2)):
        band = predicted_over(footprint, 0.3, lo, hi, v_ped=V_PED, velocity=track.velocity,
                              error_mps=track.error_mps, accel=ACCEL)
        for tau in np.linspace(lo, hi, 13):
            at = predicted(footprint, 0.3, float(tau), v_ped=V_PED, velocity=track.velocity,
                           error_mps=track.error_mps, accel=ACCEL)
            assert at.difference(band).area < 1e-9, (lo, hi, tau)
    # Untracked, the band's set is the disc of its largest age, as before.
    assert predicted_over(footprint, 0.3, 0.3, 0.6, v_ped=V_PED).equals(predicted(footprint, 0.3, 0.6, v_ped=V_PED))
