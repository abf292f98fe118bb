"""The people against the band sets the reach gate USED (shared/sim/people_bands.py).

`people_prediction` tests each true position against the prediction at its own age, so it
could not see the band-end defect (a tracked person's set for a band of tube steps was the
prediction at the band's last age only: the person's earlier positions lay outside the
set the gate verified against, tests/reach/test_people_bands.py). The band check reads
the compiled band sets through the gate's observer seam and tests the true body, grown by
the robot's footprint, at every physics step of each band. Shown failing on that defect
(monkeypatched back into services.reach.stepwise) and passing on the code as it is.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
import shapely
from shapely.geometry import Point

import services.reach.stepwise as stepwise
from services.reach.stepwise import StepwiseInflation
from shared.geometry.tracking import (
    predicted,
)
from shared.sim.people_bands import (
    PeopleBandLog,
    people_band_soundness,
    pool_people_bands,
    signed_distance,
)
from tests.fakes.braking_person import (
    ACCEL,
    BAND_STEPS,
    DT,
    R_BODY,
    R_ROBOT,
    T_N,
    V_PED,
    braking_person,
    tracked_obstacle,
)

PHYSICS_DT = 1.0 / 200.0


def band_end(footprint, base_m, age_lo_s, age_hi_s, **kw):  # type: ignore[no-untyped-def]
    """FAULT INJECTION: the band set before the fix, the prediction at the band's end age."""
    return predicted(footprint, base_m, age_hi_s, **kw)


def _scripted(steps: int = 12) -> dict[str, Any]:
    """One robot verified each of three cycles against the gate's own band sets of a
    braking tracked person (as `TeamGate.verify` hands them to its observer), then checked
    against the person's true path at the physics rate."""
    person, rc = tracked_obstacle()
    inc = StepwiseInflation([person], rc, pedestrian_speed=V_PED, dt=DT, band_steps=BAND_STEPS, accel=ACCEL)
    scene = SimpleNamespace(cycle_id=3, obstacles=[person])
    log = PeopleBandLog(dt=DT, radius={"go2": R_ROBOT})
    for k, now in enumerate((T_N + 0.3, T_N + 0.3 + 1 / 30, T_N + 0.3 + 2 / 30)):
        sets = SimpleNamespace(obstacles=inc.at(now, steps, 0.0, 0.0), obstacle_ids=("o2",))
        cycle = SimpleNamespace(now=now, sets={"go2": sets},
                                inputs={"go2": SimpleNamespace(scene=scene, cycle_id=100 + k, clock=None)})
        log.verifying(cycle, "go2", [], {})  # type: ignore[arg-type]
    ts = np.arange(int(T_N / PHYSICS_DT) - 10, int((T_N + 2.0) / PHYSICS_DT)) * PHYSICS_DT
    path = [(*braking_person(float(t)), True) for t in ts]
    return people_band_soundness(log, ts.tolist(), {"walker": path}, {"walker": R_BODY})


def test_signed_distance_reads_the_compiled_boundary_like_shapely() -> None:
    from shared.reach import compile_obstacles

    ring = shapely.Polygon([(0, 0), (4, 0), (4, 3), (2, 1.5), (0, 3)], holes=[[(0.5, 0.3), (1, 0.3), (1, 0.8)]])
    comp = compile_obstacles([ring])
    pts = np.array([[1.0, 0.5], [2.0, 0.5], [2.0, 2.5], [3.9, 2.0], [5.0, 1.0], [0.8, 0.4]])
    d = signed_distance(pts, comp.seg.a, comp.seg.b)
    want = [ring.boundary.distance(Point(p)) * (1 if ring.contains(Point(p)) else -1) for p in pts]
    assert d == pytest.approx(want, abs=1e-12)


def test_band_sets_hold_the_true_person_and_the_band_end_defect_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    good = _scripted()
    assert good["verifications"] == 3 and good["detections"] == 3 and good["unmatched"] == 0
    assert good["band_sets"] == 12  # 3 cycles x 4 bands of 3 steps
    assert good["tracked"]["checks"] == good["checks"] > 3 * 12 * 20  # every physics step of every band
    assert good["violations"] == 0 and good["worst_margin_m"] >= 0.0

    monkeypatch.setattr(stepwise, "predicted_over", band_end)
    bad = _scripted()
    assert bad["checks"] == good["checks"]  # same windows, same truth: only the sets differ
    assert bad["violations"] > 0 and bad["worst_margin_m"] < -0.05, bad
    worst = bad["worst"]
    assert worst["tracked"] and worst["band_steps"][0] == 0 and worst["t_minus_now_s"] < 0.1  # a band's first step
    pooled = pool_people_bands([good, bad])
    assert pooled["violations"] == bad["violations"] and pooled["checks"] == 2 * good["checks"]


def test_a_body_that_only_fits_without_the_robot_footprint_is_a_violation() -> None:
    """The sets are in centre-point space: the body is grown by the robot's footprint."""
    person, rc = tracked_obstacle()
    inc = StepwiseInflation([person], rc, pedestrian_speed=V_PED, dt=DT, band_steps=BAND_STEPS, accel=ACCEL)
    good = _scripted()
    now = T_N + 0.3
    # The same sets checked for a robot claimed 0.5 m wider than the sets were grown for.
    log = PeopleBandLog(dt=DT, radius={"go2": R_ROBOT + 0.5})
    sets = SimpleNamespace(obstacles=inc.at(now, 12, 0.0, 0.0), obstacle_ids=("o2",))
    scene = SimpleNamespace(cycle_id=3, obstacles=[person])
    log.verifying(SimpleNamespace(now=now, sets={"go2": sets},  # type: ignore[arg-type]
                                  inputs={"go2": SimpleNamespace(scene=scene, cycle_id=1, clock=None)}), "go2", [], {})
    ts = np.arange(int(T_N / PHYSICS_DT), int((T_N + 2.0) / PHYSICS_DT)) * PHYSICS_DT
    wide = people_band_soundness(log, ts.tolist(), {"walker": [(*braking_person(float(t)), True) for t in ts]},
                                 {"walker": R_BODY})
    assert wide["violations"] > 0
    assert wide["worst_margin_m"] < good["worst_margin_m"] - 0.4
