"""OllamaSceneBackend against the fake Ollama server: request shape and error mapping."""

from __future__ import annotations

import json
import socket
import time

import cv2
import numpy as np
import pytest

from contracts import FrameRef, Pose, VlmScene
from services.scene.backends.base import BackendError
from services.scene.backends.ollama import OBJECT_LABELS, OllamaSceneBackend, scene_system_prompt
from tests.fakes.ollama_server import FakeOllama, delay, malformed, reply, status


def _jpeg(width: int, height: int) -> bytes:
    img = np.zeros((height, width, 3), np.uint8)
    img[:, : width // 2] = (40, 90, 200)
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    return buf.tobytes()


# A frame of the lab camera's size (640x480): the model sees it at 644x476.
JPEG = _jpeg(640, 480)

FRAME = FrameRef(
    robot_id="go2",
    camera_id="front",
    seq=7,
    stamp=12.5,
    width=640,
    height=480,
    camera_pose=Pose(x=0.0, y=0.0, theta=0.0),
)

SCENE = json.dumps(
    {
        "objects": [{"label": "person", "box": [10, 20, 110, 400], "confidence": None}],
        "summary": "a person",
    }
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def test_request_carries_model_image_schema_and_temperature(fake_ollama: FakeOllama) -> None:
    fake_ollama.script(reply(SCENE))
    backend = OllamaSceneBackend(fake_ollama.url)
    try:
        out = await backend.interpret(JPEG, FRAME)
    finally:
        await backend.aclose()

    # Boxes come back in frame pixels: the model answered on its 644x476 grid.
    assert json.loads(out.text)["objects"][0]["box"] == pytest.approx([10 * 640 / 644, 20 * 480 / 476,
                                                                      110 * 640 / 644, 400 * 480 / 476])
    assert out.durations["total"] == pytest.approx(0.001)
    body = fake_ollama.last_chat.body
    assert body is not None
    assert body["model"] == "qwen2.5vl:7b"
    assert body["stream"] is False
    assert body["format"] == VlmScene.model_json_schema()
    assert body["options"]["temperature"] == 0.0
    assert body["options"]["seed"] == 0
    assert body["options"]["num_predict"] == 1024 and body["options"]["num_ctx"] == 8192
    assert body["keep_alive"] == "30m"
    assert "think" not in body  # qwen2.5vl is not a thinking model
    (sent,) = fake_ollama.last_chat.images
    image = cv2.imdecode(np.frombuffer(sent, np.uint8), cv2.IMREAD_COLOR)
    assert image.shape[:2] == (476, 644)  # resized client-side to the model's own grid
    system = body["messages"][0]
    assert system["role"] == "system"
    assert "644 pixels wide and 476 pixels high" in system["content"]
    assert all(label in system["content"] for label in OBJECT_LABELS)


async def test_configured_model_and_temperature_are_sent() -> None:
    with FakeOllama(models=["llava:13b"]) as server:
        server.script(reply("{}"))
        backend = OllamaSceneBackend(server.url, model="llava:13b", temperature=0.2)
        try:
            await backend.interpret(JPEG, FRAME)
        finally:
            await backend.aclose()
        body = server.last_chat.body
        assert body is not None
        assert body["model"] == "llava:13b"
        assert body["options"]["temperature"] == 0.2


async def test_invalid_model_output_passes_through_for_the_gate(fake_ollama: FakeOllama) -> None:
    fake_ollama.script(reply("not json at all"))
    backend = OllamaSceneBackend(fake_ollama.url)
    try:
        assert (await backend.interpret(JPEG, FRAME)).text == "not json at all"
    finally:
        await backend.aclose()


async def test_streamed_server_reply_is_also_understood_by_the_fake() -> None:
    # The fake answers NDJSON when asked to stream, like Ollama does.
    import httpx

    with FakeOllama() as server:
        server.script(reply(SCENE))
        async with httpx.AsyncClient(base_url=server.url) as client:
            r = await client.post("/api/chat", json={"model": "qwen3:8b", "messages": []})
        lines = [json.loads(line) for line in r.text.splitlines()]
        assert r.headers["content-type"] == "application/x-ndjson"
        assert "".join(c["message"]["content"] for c in lines) == SCENE
        assert lines[-1]["done"] is True and all(not c["done"] for c in lines[:-1])


async def test_slow_model_is_a_timeout_within_about_the_timeout(fake_ollama: FakeOllama) -> None:
    fake_ollama.script(delay(5.0, SCENE))
    backend = OllamaSceneBackend(fake_ollama.url, timeout_s=0.3)
    t0 = time.monotonic()
    try:
        with pytest.raises(BackendError) as err:
            await backend.interpret(JPEG, FRAME)
    finally:
        await backend.aclose()
    elapsed = time.monotonic() - t0
    assert err.value.reason == "timeout"
    # Not before the timeout, and far below the scripted 3 s (room for a loaded CI core).
    assert 0.25 <= elapsed < 2.0


async def test_missing_model_is_model_not_found_with_pull_hint(fake_ollama: FakeOllama) -> None:
    fake_ollama.script(status(404, {"error": "model 'qwen2.5vl:7b' not found"}))
    backend = OllamaSceneBackend(fake_ollama.url)
    try:
        with pytest.raises(BackendError) as err:
            await backend.interpret(JPEG, FRAME)
    finally:
        await backend.aclose()
    assert err.value.reason == "model_not_found"
    assert "qwen2.5vl:7b" in err.value.detail
    assert "ollama pull qwen2.5vl:7b" in err.value.detail


async def test_model_not_pulled_on_server_is_model_not_found() -> None:
    with FakeOllama(models=["qwen3:8b"]) as server:
        backend = OllamaSceneBackend(server.url)
        try:
            with pytest.raises(BackendError) as err:
                await backend.interpret(JPEG, FRAME)
            assert err.value.reason == "model_not_found"
            with pytest.raises(BackendError) as err_check:
                await backend.check()
            assert err_check.value.reason == "model_not_found"
        finally:
            await backend.aclose()
        assert not any(r.path == "/api/pull" for r in server.requests)  # never downloads


async def test_check_passes_when_model_is_listed(fake_ollama: FakeOllama) -> None:
    backend = OllamaSceneBackend(fake_ollama.url)
    try:
        await backend.check()
    finally:
        await backend.aclose()
    assert [r.path for r in fake_ollama.requests] == ["/api/tags"]


@pytest.mark.parametrize("code", [400, 500, 503])
async def test_other_http_errors_are_backend_error(fake_ollama: FakeOllama, code: int) -> None:
    fake_ollama.script(status(code, {"error": "boom"}))
    backend = OllamaSceneBackend(fake_ollama.url)
    try:
        with pytest.raises(BackendError) as err:
            await backend.interpret(JPEG, FRAME)
    finally:
        await backend.aclose()
    assert err.value.reason == "backend_error"
    assert str(code) in err.value.detail and "boom" in err.value.detail


async def test_malformed_reply_is_backend_error(fake_ollama: FakeOllama) -> None:
    fake_ollama.script(malformed())
    backend = OllamaSceneBackend(fake_ollama.url)
    try:
        with pytest.raises(BackendError) as err:
            await backend.interpret(JPEG, FRAME)
    finally:
        await backend.aclose()
    assert err.value.reason == "backend_error"


async def test_closed_port_is_backend_unreachable() -> None:
    backend = OllamaSceneBackend(f"http://127.0.0.1:{_free_port()}", timeout_s=1.0)
    t0 = time.monotonic()
    try:
        with pytest.raises(BackendError) as err:
            await backend.interpret(JPEG, FRAME)
    finally:
        await backend.aclose()
    assert err.value.reason == "backend_unreachable"
    assert time.monotonic() - t0 < 1.0


async def test_backend_recovers_after_a_timeout(fake_ollama: FakeOllama) -> None:
    fake_ollama.script(delay(2.0, "{}"), reply(SCENE))
    backend = OllamaSceneBackend(fake_ollama.url, timeout_s=0.3)
    try:
        with pytest.raises(BackendError):
            await backend.interpret(JPEG, FRAME)
        assert json.loads((await backend.interpret(JPEG, FRAME)).text)["summary"] == "a person"
    finally:
        await backend.aclose()


def test_prompt_states_box_convention_and_null_confidence() -> None:
    text = scene_system_prompt(1280, 720)
    assert "[u_min, v_min, u_max, v_max]" in text
    assert "1280 pixels wide and 720 pixels high" in text
    assert "null" in text and "hazards" in text and "goal" in text


async def test_empty_frame_is_refused_before_any_request(fake_ollama: FakeOllama) -> None:
    backend = OllamaSceneBackend(fake_ollama.url)
    try:
        with pytest.raises(BackendError) as err:
            await backend.interpret(b"", FRAME)
    finally:
        await backend.aclose()
    assert err.value.reason == "empty_frame"
    assert fake_ollama.requests == []


async def test_warm_up_waits_for_a_cold_load_longer_than_a_frames_timeout(fake_ollama: FakeOllama) -> None:
    fake_ollama.script(delay(0.8, "{}"), delay(0.8, SCENE))
    backend = OllamaSceneBackend(fake_ollama.url, timeout_s=0.3)
    try:
        await backend.check()  # the client exists before the warm-up
        warm = await backend.warm_up(5.0)  # a cold load may take seconds: waited for
        assert warm.durations["load"] == pytest.approx(0.0001)
        with pytest.raises(BackendError) as err:  # a frame still gets only its 0.3 s
            await backend.interpret(JPEG, FRAME)
        assert err.value.reason == "timeout"
    finally:
        await backend.aclose()
    warm_body = fake_ollama.chats[0].body
    assert warm_body is not None and warm_body["options"]["num_predict"] == 1
    assert warm_body["keep_alive"] == "30m"
