"""Constraint transfer: what the Go2's camera sees changes what the SVEA may do."""

from __future__ import annotations

from contracts import DecisionLabel
from shared.geometry.bench import panel_box
from shared.geometry.camera import CameraCalibration, CameraModel
from tests.pipeline.harness import CLEAR_SCENE, lab_settings

GO2 = (0.0, 1.0, 0.0)
SVEA = (3.0, -1.0, 0.0)
#: A box standing 1.3 m ahead of the SVEA, which has no camera; only the Go2 sees it.
BOX_WORLD = (4.3, -1.0)


def _scene_with_box() -> dict:
    model = CameraModel(CameraCalibration())
    body = (BOX_WORLD[0] - GO2[0], BOX_WORLD[1] - GO2[1])  # the Go2 faces +x
    u0, v0, u1, v1 = panel_box(model, None, body, 0.5, 0.5)  # type: ignore[arg-type]
    box = [max(0.0, u0), max(0.0, v0), min(639.0, u1), min(479.0, v1)]  # as a detector clips it
    return {**CLEAR_SCENE, "objects": [{"label": "box", "box": box, "confidence": 0.9}]}


def _svea_obstacle_refusals(stack) -> list:
    return [d for d in stack.decisions["svea"]
            if any(c["reason"] == "obstacle_intersection" for c in d.certificate.get("certificates", []))]


async def test_svea_verdicts_change_when_the_go2_sees_an_obstacle_in_the_svea_path(make_stack):
    settings = lab_settings()
    clear = await make_stack(settings, starts={"go2": GO2, "svea": SVEA})
    await clear.wait_for(lambda: len(clear.decisions["svea"]) > 60 and clear.safe_commands("svea"), 30.0,
                         "svea decisions on a clear scene")
    assert not _svea_obstacle_refusals(clear)
    assert any(d.label is DecisionLabel.PROCEED for d in clear.decisions["svea"])
    # On one broker the two stacks' scene workers would share the frames ($share group)
    # and geometry keeps one scene per frame: the clear stack must be gone first.
    await clear.stop()

    seen = await make_stack(settings, starts={"go2": GO2, "svea": SVEA}, scene_outputs=[_scene_with_box()])
    await seen.wait_for(lambda: len(_svea_obstacle_refusals(seen)) > 10, 30.0,
                        "svea candidates refused against the Go2's detection")
    refused = _svea_obstacle_refusals(seen)[-1]
    # From the Go2's frame: this frame's detection (`go2/<seq>/<i>`) or the world model's
    # entry for it (`mem/go2/<seq>/<i>`: a still camera's repeated sighting is that entry).
    assert any(oid.startswith(("go2/", "mem/go2/")) for oid in refused.certificate["obstacle_ids"])
    labels = {d.label for d in seen.decisions["svea"]}
    assert labels & {DecisionLabel.AVOID_AND_PROCEED, DecisionLabel.CAUTION}
