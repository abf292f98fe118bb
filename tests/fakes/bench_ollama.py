"""Benchmark: what the Ollama scene backend adds around the model, against the fake server.

    python -m tests.fakes.bench_ollama [--frames 50] [--model-delay 0.0]

Prints per-frame wall time of `OllamaSceneBackend.interpret` (client-side resize to the
Qwen2.5-VL grid, JPEG re-encode, HTTP to the fake Ollama on loopback, mapping the answer
back) for the lab camera (640×480) and the Go2 camera (1280×720). The fake answers at
once (or after --model-delay seconds), so the numbers are reachgate's own overhead, not a
model's latency. Numbers only; nothing is asserted.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import time

import cv2
import numpy as np

from contracts import FrameRef, Pose
from services.scene.backends.ollama import OllamaSceneBackend
from tests.fakes.ollama_server import FakeOllama, delay, reply

ANSWER = json.dumps({"objects": [{"label": "person", "box": [100, 80, 180, 400], "confidence": 0.8}],
                     "floor": [{"label": "floor", "polygon": [[0, 300], [640, 300], [640, 476], [0, 476]]}],
                     "summary": "a person"})


def _jpeg(width: int, height: int) -> bytes:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (height, width, 3), dtype=np.uint8)
    ok, buf = cv2.imencode(".jpg", cv2.GaussianBlur(img, (9, 9), 3))
    assert ok
    return buf.tobytes()


async def _bench(width: int, height: int, frames: int, model_delay: float) -> dict[str, float]:
    frame = FrameRef(robot_id="go2", camera_id="front", seq=1, stamp=0.0, width=width, height=height,
                     camera_pose=Pose(x=0.0, y=0.0, theta=0.0))
    jpeg = _jpeg(width, height)
    times: list[float] = []
    with FakeOllama() as server:
        backend = OllamaSceneBackend(server.url, timeout_s=max(1.2, model_delay + 1.0))
        try:
            for _ in range(frames + 3):
                server.script(delay(model_delay, ANSWER) if model_delay > 0 else reply(ANSWER))
                t0 = time.perf_counter()
                await backend.interpret(jpeg, frame)
                times.append(time.perf_counter() - t0)
        finally:
            await backend.aclose()
    times = times[3:]  # connection set-up
    q = statistics.quantiles(times, n=20, method="inclusive")
    return {"p50_ms": 1e3 * statistics.median(times), "p95_ms": 1e3 * q[18], "max_ms": 1e3 * max(times)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.fakes.bench_ollama")
    p.add_argument("--frames", type=int, default=50)
    p.add_argument("--model-delay", type=float, default=0.0, help="seconds the fake model takes")
    args = p.parse_args(argv)
    out = {f"{w}x{h}": asyncio.run(_bench(w, h, args.frames, args.model_delay)) for w, h in ((640, 480), (1280, 720))}
    print(json.dumps({"model_delay_s": args.model_delay, "frames": args.frames, "interpret": out}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
