"""OllamaReasonerBackend against the fake Ollama server, and its context digest."""

from __future__ import annotations

import json
import socket
import time

import pytest

from contracts import (
    Action,
    GeometricScene,
    GoalRegion,
    InflationTerms,
    Obstacle,
    Polygon,
    Pose,
    RobotConstraints,
    StreamStamp,
    SyncedRobotState,
)
from services.reasoner.backends.base import BackendError, ReasonerContext
from services.reasoner.backends.ollama import (
    MAX_OBSTACLES,
    OllamaReasonerBackend,
    build_context_json,
    polygon_distance,
    proposal_schema,
)
from tests.fakes.ollama_server import FakeOllama, delay, reply, status

ANSWER = json.dumps(
    {
        "action": "HOLD",
        "per_robot": {"go2": "HOLD", "svea": "PROCEED"},
        "rationale": "person ahead of go2",
    }
)


def _square(cx: float, cy: float, half: float) -> Polygon:
    return Polygon(
        exterior=[
            (cx - half, cy - half),
            (cx + half, cy - half),
            (cx + half, cy + half),
            (cx - half, cy + half),
        ]
    )


def _robot(rid: str, x: float, y: float, stamp: float) -> SyncedRobotState:
    return SyncedRobotState(
        robot_id=rid,
        pose=Pose(x=x, y=y, theta=0.5),
        v=0.3,
        omega=-0.1,
        yaw_rate=-0.1,
        mode="active",
        streams=[
            StreamStamp(stream="odom", seq=1, stamp=stamp),
            StreamStamp(stream="imu", seq=1, stamp=stamp - 0.01),
        ],
    )


def _terms(r_margin: float) -> InflationTerms:
    return InflationTerms(r_robot=0.3, r_loc=0.05, r_perc=0.1, r_delay=0.05, r_margin=r_margin)


def _context(n_obstacles: int = 1, observed_at: float = 9.0) -> ReasonerContext:
    obstacles = [
        Obstacle(
            obstacle_id="person_0",
            label="person",
            source="perception",
            footprint=_square(3.0, 0.0, 0.25),
            dynamic=True,
            confidence=None,
            observed_at=observed_at,
        ),
    ] + [
        Obstacle(
            obstacle_id=f"box_{i}",
            label="box",
            source="map",
            footprint=_square(10.0 + i, 5.0, 0.5),
            observed_at=observed_at,
            confidence=0.876,
        )
        for i in range(n_obstacles - 1)
    ]
    ids = [o.obstacle_id for o in obstacles]
    scene = GeometricScene(
        cycle_id=41,
        observed_at=observed_at,
        expires_at=observed_at + 2.0,
        frame=None,
        obstacles=obstacles,
        hazards=[_square(0.0, -4.0, 1.0)],
        free_space=None,
        robots={
            "go2": RobotConstraints(
                robot_id="go2",
                inflated={},
                terms={i: _terms(0.1) for i in ids},
                corridor=_square(0.0, 0.0, 5.0),
                candidate_path=[(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)],
            ),
            "svea": RobotConstraints(
                robot_id="svea",
                inflated={},
                terms={i: _terms(0.2) for i in ids},
                corridor=None,
                candidate_path=[],
            ),
        },
        goal=GoalRegion(point=(5.0, 0.0), region=_square(5.0, 0.0, 0.5), source="map"),
    )
    return ReasonerContext(
        scene=scene,
        robots={"go2": _robot("go2", 0.0, 0.0, 10.0), "svea": _robot("svea", 3.0, 2.0, 10.25)},
        goals={"go2": (5.0, 0.0)},
    )


# --- the digest --------------------------------------------------------------------


def test_context_digest_has_poses_goals_obstacles_hazards_and_age() -> None:
    d = build_context_json(_context())
    assert d["scene_cycle"] == 41
    assert d["scene_age_s"] == 1.25  # newest robot stamp 10.25 - observed 9.0
    go2, svea = d["robots"]["go2"], d["robots"]["svea"]
    assert go2["pose"] == [0.0, 0.0, 0.5] and go2["v"] == 0.3 and go2["omega"] == -0.1
    assert go2["goal"] == [5.0, 0.0] and go2["goal_dist"] == 5.0
    assert go2["has_path"] is True and go2["has_corridor"] is True
    assert svea["goal"] is None and svea["goal_dist"] is None
    assert svea["has_path"] is False and svea["has_corridor"] is False

    (person,) = d["obstacles"]
    assert person["label"] == "person" and person["dynamic"] is True
    assert person["centroid"] == [3.0, 0.0]
    assert person["dist"] == {"go2": 2.75, "svea": 1.75}
    assert person["r_safe"] == {"go2": 0.6, "svea": 0.7}
    assert person["conf"] is None  # missing confidence is kept, not dropped

    (hazard,) = d["hazards"]
    assert hazard["centroid"] == [0.0, -4.0] and hazard["dist"]["go2"] == 3.0
    assert d["goal_region"] == [5.0, 0.0]
    assert d["omitted"] == 0


def test_context_digest_is_compact_sorted_and_capped() -> None:
    d = build_context_json(_context(n_obstacles=MAX_OBSTACLES + 5))
    assert len(d["obstacles"]) == MAX_OBSTACLES
    assert d["omitted"] == 5
    nearest = [min(o["dist"].values()) for o in d["obstacles"]]
    assert nearest == sorted(nearest)
    assert d["obstacles"][0]["id"] == "person_0"
    assert len(json.dumps(d, separators=(",", ":"))) < 4000


def test_context_digest_is_deterministic_and_json_serialisable() -> None:
    a, b = build_context_json(_context()), build_context_json(_context())
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    assert build_context_json(_context(), now=9.5)["scene_age_s"] == 0.5
    assert build_context_json(_context(), now=8.0)["scene_age_s"] == 0.0  # never negative


def test_polygon_distance_is_zero_inside_and_euclidean_outside() -> None:
    sq = _square(0.0, 0.0, 1.0)
    assert polygon_distance((0.2, 0.3), sq) == 0.0
    assert polygon_distance((4.0, 0.0), sq) == pytest.approx(3.0)
    assert polygon_distance((4.0, 5.0), sq) == pytest.approx(5.0)  # to the corner (1, 1)
    ring = Polygon(
        exterior=sq.exterior, holes=[[(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)]]
    )
    assert polygon_distance((0.0, 0.0), ring) == pytest.approx(0.5)


def test_proposal_schema_lists_every_robot_and_the_action_vocabulary() -> None:
    schema = proposal_schema(["svea", "go2"])
    assert schema["properties"]["action"]["enum"] == [a.value for a in Action]
    assert schema["properties"]["per_robot"]["required"] == ["go2", "svea"]
    assert schema["required"] == ["action", "per_robot", "rationale"]


# --- the backend -------------------------------------------------------------------


async def test_request_is_non_thinking_qwen3_with_schema_and_context(
    fake_ollama: FakeOllama,
) -> None:
    fake_ollama.script(reply(ANSWER))
    backend = OllamaReasonerBackend(fake_ollama.url)
    try:
        out = await backend.propose(_context())
    finally:
        await backend.aclose()
    assert out.text == ANSWER
    # The fake reports Ollama's nanosecond durations; the backend hands them on in seconds.
    assert out.durations == {"total": 0.001, "load": 0.0001, "prompt_eval": 0.0002, "eval": 0.0007}
    body = fake_ollama.last_chat.body
    assert body is not None
    assert body["model"] == "qwen3:8b"
    assert body["think"] is False
    assert body["stream"] is False
    assert body["options"]["temperature"] == 0.0
    assert body["options"]["seed"] == 0
    assert body["options"]["num_predict"] == 256 and body["options"]["num_ctx"] == 4096
    assert body["keep_alive"] == "30m"
    assert body["format"] == proposal_schema(["go2", "svea"])
    assert fake_ollama.last_chat.images == []
    user = body["messages"][-1]
    assert user["role"] == "user"
    assert json.loads(user["content"]) == build_context_json(_context())


async def test_timeout_within_about_the_timeout(fake_ollama: FakeOllama) -> None:
    fake_ollama.script(delay(5.0, ANSWER))
    backend = OllamaReasonerBackend(fake_ollama.url, timeout_s=0.3)
    t0 = time.monotonic()
    try:
        with pytest.raises(BackendError) as err:
            await backend.propose(_context())
    finally:
        await backend.aclose()
    assert err.value.reason == "timeout"
    # Far below the scripted 5 s (room for a loaded CI core): the 0.3 s timeout cut it.
    assert time.monotonic() - t0 < 2.0


async def test_missing_model_is_model_not_found(fake_ollama: FakeOllama) -> None:
    fake_ollama.script(status(404, {"error": "model 'qwen3:8b' not found"}))
    backend = OllamaReasonerBackend(fake_ollama.url)
    try:
        with pytest.raises(BackendError) as err:
            await backend.propose(_context())
    finally:
        await backend.aclose()
    assert err.value.reason == "model_not_found"
    assert "ollama pull qwen3:8b" in err.value.detail


async def test_closed_port_is_backend_unreachable() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    backend = OllamaReasonerBackend(f"http://127.0.0.1:{port}")
    try:
        with pytest.raises(BackendError) as err:
            await backend.propose(_context())
    finally:
        await backend.aclose()
    assert err.value.reason == "backend_unreachable"


# --- the service: the call's deadline follows the scene's remaining life -------------------


async def _propose_once(server: FakeOllama, scene_life_s: float) -> tuple[list, float]:
    import asyncio

    from contracts import Proposal, SyncedPacket
    from contracts import topics as T
    from services.reasoner.service import ReasonerService
    from services.settings import Settings
    from shared.bus.memory import MemoryBroker
    from shared.clock import SystemClock
    from shared.runtime import start_service, stop_service

    settings = Settings(reasoner={"backend": "ollama", "ollama_host": server.url, "warm_up": False})
    broker = MemoryBroker()
    svc = ReasonerService(settings)
    ctx = await start_service(svc, bus=broker.client("reasoner"), clock=SystemClock(), instance="r0",
                              heartbeat=False)
    context = _context()
    now = time.time()
    scene = context.scene.model_copy(update={"observed_at": now - 1.0, "expires_at": now + scene_life_s})
    svc.states = SyncedPacket(cycle_id=1, stamp=now, robots=context.robots, skew=0.0)
    got: list[Proposal] = []
    mon = broker.client("mon")
    await mon.start()

    async def on_proposal(msg) -> None:  # type: ignore[no-untyped-def]
        got.append(Proposal.from_bytes(msg.payload))

    await mon.subscribe(T.PROPOSAL, on_proposal)
    t0 = time.monotonic()
    await svc.propose(ctx, scene)
    elapsed = time.monotonic() - t0
    await asyncio.sleep(0.05)
    await stop_service(ctx)
    await svc.backend.aclose()  # type: ignore[attr-defined]
    return got, elapsed


async def test_the_reasoner_does_not_wait_past_its_scenes_expiry(fake_ollama: FakeOllama) -> None:
    fake_ollama.script(delay(3.0, ANSWER))
    got, elapsed = await _propose_once(fake_ollama, 0.3)  # timeout 1.0 s, scene gone in 0.3 s
    (proposal,) = got
    assert proposal.action.value == "HOLD" and proposal.rationale.startswith("timeout")
    assert 0.25 <= elapsed < 0.7, elapsed


async def test_the_reasoner_proposal_carries_the_models_durations(fake_ollama: FakeOllama) -> None:
    fake_ollama.script(reply(ANSWER))
    got, _ = await _propose_once(fake_ollama, 1.0)
    (proposal,) = got
    assert proposal.action.value == "HOLD"  # what ANSWER says
    assert proposal.trace.model["llm.total"] == 0.001 and "llm.eval" in proposal.trace.model


async def test_a_reply_whose_per_robot_is_not_an_object_becomes_a_hold_proposal(fake_ollama: FakeOllama) -> None:
    # A list here raised AttributeError, which ended the service's loop without a HOLD
    # proposal: the previous PROCEED stayed in force (red-team finding).
    fake_ollama.script(reply(json.dumps({"action": "STOP", "per_robot": ["go2", "STOP"], "rationale": "x"})))
    got, _ = await _propose_once(fake_ollama, 1.0)
    (proposal,) = got
    assert proposal.action.value == "HOLD" and proposal.rationale.startswith("schema_invalid")
