"""Tracked people (issue 12): association that is sound or untracked, a velocity bound
that holds under the acceleration bound, a prediction that contains the person, and
fault injections showing each check can fail (shared/geometry/tracking.py)."""

from __future__ import annotations

import math

import numpy as np
import shapely
import shapely.affinity

from shared.geometry.tracking import (
    Detection,
    TrackerState,
    TrackingSettings,
    predicted,
    update_tracks,
)

V_PED = 1.5
S = TrackingSettings(accel_mps2=1.0)
#: A wide view: everything within 0..10 m ahead, ±6 m to the side, nothing occluded.
VIEW = shapely.box(0.0, -6.0, 10.0, 6.0)
E = 0.03  # placement error of every detection, m


def _walk(p0, v0, t, accel=(0.0, 0.0)):
    return (p0[0] + v0[0] * t + 0.5 * accel[0] * t * t, p0[1] + v0[1] * t + 0.5 * accel[1] * t * t)


def _run(points_by_t, *, view=VIEW, shadows=(), e=E):
    """Feed scenes {t: [(id, (x, y)), ...]} in time order; return (state, estimates per t)."""
    state, out = TrackerState(), {}
    for t in sorted(points_by_t):
        dets = [Detection(oid, c, e) for oid, c in points_by_t[t]]
        state, est = update_tracks(state, dets, t=t, frustum=view, shadows=list(shadows), v_ped=V_PED, settings=S)
        out[t] = est
    return state, out


def _person(p0=(5.0, -2.0), v=(0.1, 0.6), n=10, dt=0.3, noise=None):
    rng = np.random.default_rng(3)
    scenes = {}
    for k in range(n):
        t = round(k * dt, 6)
        c = _walk(p0, v, t)
        if noise:
            ang = rng.uniform(0, 2 * math.pi)
            r = rng.uniform(0, noise)
            c = (c[0] + r * math.cos(ang), c[1] + r * math.sin(ang))
        scenes[t] = [(f"d{k}", c)]
    return scenes


def test_a_person_walking_in_view_is_tracked_and_the_bound_holds() -> None:
    truth_v = (0.1, 0.6)
    _, est = _run(_person(v=truth_v, noise=E))
    last = est[max(est)]
    (e,) = last.values()
    assert math.hypot(e.velocity[0] - truth_v[0], e.velocity[1] - truth_v[1]) <= e.error_mps
    assert e.error_mps < V_PED, "a useful bound: tighter than the speed bound"


def test_the_prediction_contains_a_person_within_the_acceleration_bound() -> None:
    # Fit on a person at constant velocity, then they accelerate at exactly the bound.
    t_n = 2.7
    _, est = _run(_person(n=10))
    (e,) = est[t_n].values()
    c = _walk((5.0, -2.0), (0.1, 0.6), t_n)
    body = shapely.Point(0.0, 0.0).buffer(0.25, quad_segs=16)
    fp = shapely.affinity.translate(body, *c)
    for tau in np.linspace(0.0, 3.0, 31):
        for ax, ay in ((1.0, 0.0), (0.0, -1.0), (-0.7071, 0.7071)):
            p = _walk(c, (0.1, 0.6), tau, (ax, ay))
            if math.hypot(p[0] - c[0], p[1] - c[1]) > V_PED * tau + 1e-9:
                continue  # beyond the speed bound: not a possible person
            region = predicted(fp, E, tau, v_ped=V_PED, velocity=e.velocity, error_mps=e.error_mps, accel=S.accel_mps2)
            assert region.covers(shapely.affinity.translate(body, *p).buffer(-1e-6)), (tau, ax, ay)


def test_a_person_accelerating_beyond_the_bound_escapes_the_prediction() -> None:
    """Fault injection: the check can fail. A person turning round at 4 m/s² (the bound
    is 1 m/s²) leaves the tracked prediction, though the untracked one still holds them."""
    t_n = 2.7
    _, est = _run(_person(n=10))
    (e,) = est[t_n].values()
    c = _walk((5.0, -2.0), (0.1, 0.6), t_n)
    body = shapely.Point(c).buffer(0.25, quad_segs=16)
    escaped = 0
    for tau in np.linspace(0.1, 1.0, 10):
        p = _walk(c, (0.1, 0.6), tau, (0.0, -4.0))
        person = shapely.Point(p).buffer(0.25 - 1e-6, quad_segs=16)
        tracked = predicted(body, E, tau, v_ped=V_PED, velocity=e.velocity, error_mps=e.error_mps, accel=S.accel_mps2)
        untracked = predicted(body, E, tau, v_ped=V_PED)
        assert untracked.covers(person)
        escaped += not tracked.covers(person)
    assert escaped > 0


def test_two_candidates_in_a_gate_are_ambiguous_and_untracked() -> None:
    scenes = _person(n=6)
    t_last = max(scenes)
    (oid, c), = scenes[t_last]
    scenes[t_last] = [(oid, c), ("other", (c[0] + 0.3, c[1]))]  # a second person close by
    _, est = _run(scenes)
    assert est[t_last] == {}, "neither detection may inherit the track"


def test_a_person_near_the_edge_of_the_view_is_untracked() -> None:
    # The view ends 0.3 m beside the person: someone could have stepped in from outside.
    narrow = shapely.box(0.0, -6.0, 10.0, -1.7)
    _, est = _run(_person(p0=(5.0, -2.2), v=(0.5, 0.0), n=8), view=narrow)
    assert all(not e for e in est.values())
    _, wide = _run(_person(p0=(5.0, -2.2), v=(0.5, 0.0), n=8))
    assert any(wide.values()), "the same walk in a wide view is tracked"


def test_a_person_next_to_another_objects_occlusion_shadow_is_untracked() -> None:
    shadow = shapely.box(5.2, -2.6, 9.0, -1.4)  # hidden floor right beside the walk
    scenes = _person(p0=(5.0, -2.0), v=(0.0, 0.1), n=8)
    _, est = _run(scenes, shadows=[("", shadow)])
    assert all(not e for e in est.values())


def test_a_track_that_moves_against_its_prediction_is_dropped() -> None:
    """SPOT's rule: a violated assumption (or a mis-association) ends the track."""
    scenes = _person(v=(0.5, 0.0), n=8)
    t_last = max(scenes)
    (oid, c), = scenes[t_last]
    scenes[t_last] = [(oid, (c[0] - 0.9, c[1]))]  # back 0.9 m in 0.3 s: within the gate, not the model
    _, est = _run(scenes)
    assert est[t_last] == {}
    prev = sorted(scenes)[-2]
    assert est[prev], "it was tracked until then"


def test_a_gap_between_scenes_ends_every_track() -> None:
    scenes = _person(n=6)
    shifted = {t + (2.0 if t > 0.7 else 0.0): v for t, v in scenes.items()}  # a 2 s gap after 0.6 s
    _, est = _run(shifted)
    first_after = min(t for t in shifted if t > 2.0)
    assert est[first_after] == {}
