"""Scene workers scale out for real: two `reachgate serve scene` processes on Mosquitto.

Each synced frame is interpreted by exactly one worker of the `$share/scene/` group;
killing one worker (SIGKILL, as a crash would) leaves the other interpreting every
frame, and the dead worker's Last Will marks only its own health topic offline.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import paho.mqtt.client as mqtt
import pytest

from contracts import FrameRef, Health, Pose, SceneInterpretation, SyncedPacket, encode_frame
from contracts import topics as T

pytestmark = [pytest.mark.mqtt, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
SCENE = {"objects": [{"label": "box", "box": [300, 200, 340, 300], "confidence": 0.9}], "floor": [], "hazards": [],
         "summary": "a box"}


def _jpeg(seq: int) -> bytes:
    # Each frame's pixels differ (the scene gate refuses a frozen camera).
    img = np.full((480, 640, 3), 90, np.uint8)
    img[:40, :40] = 40 + (seq * 37) % 180
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    return buf.tobytes()


def _frame_payload(seq: int) -> bytes:
    now = time.time()
    frame = FrameRef(robot_id="go2", camera_id="front", seq=seq, stamp=now, width=640, height=480,
                     camera_pose=Pose(x=0.0, y=0.0, theta=0.0))
    return encode_frame(SyncedPacket(cycle_id=seq, stamp=now, robots={}, frame=frame, skew=0.0), _jpeg(seq))


class Monitor:
    """Counts scenes per frame and keeps the latest health of every scene instance."""

    def __init__(self, port: int) -> None:
        self.scenes: Counter[int] = Counter()
        self.health: dict[str, Health] = {}
        self.lock = threading.Lock()
        self.client = mqtt.Client(callback_api_version=mqtt.CallbackAPIVersion.VERSION2,
                                  client_id="test-scene-workers", protocol=mqtt.MQTTv5)
        self.client.on_message = self._on_message
        self.client.on_connect = lambda c, *a: c.subscribe([(T.SCENE, 1), ("reachgate/health/scene/+", 1)])
        self.client.connect("127.0.0.1", port)
        self.client.loop_start()

    def _on_message(self, client: Any, userdata: Any, msg: Any) -> None:
        with self.lock:
            if msg.topic == T.SCENE:
                self.scenes[SceneInterpretation.from_bytes(msg.payload).frame.seq] += 1
            elif msg.payload:
                h = Health.from_bytes(msg.payload)
                self.health[h.instance] = h

    def publish_frames(self, seqs: range, period: float = 0.1) -> None:
        for seq in seqs:
            self.client.publish(T.SYNCED_FRAME, _frame_payload(seq), qos=0).wait_for_publish(2.0)
            time.sleep(period)

    def wait(self, predicate: Any, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if predicate():
                    return
            time.sleep(0.05)
        with self.lock:
            raise AssertionError(f"timed out waiting for {what}: scenes={dict(self.scenes)}, "
                                 f"health={ {k: (v.status, v.counters) for k, v in self.health.items()} }")

    def close(self) -> None:
        self.client.loop_stop()
        self.client.disconnect()


def _worker(broker_url: str, script: Path, log: Path) -> subprocess.Popen[bytes]:
    env = {**os.environ, "REACHGATE_BROKER_URL": broker_url, "REACHGATE_SCENE__BACKEND": "scripted",
           "REACHGATE_SCENE__SCRIPT": str(script), "PYTHONPATH": str(ROOT)}
    env.pop("REACHGATE_CONFIG", None)
    with open(log, "wb") as out:
        return subprocess.Popen([sys.executable, "-m", "shared.cli", "serve", "scene"], cwd=ROOT, env=env,
                                stdout=out, stderr=subprocess.STDOUT)


def test_two_workers_share_the_frames_and_one_survives_the_other(broker: Any, tmp_path: Path) -> None:
    script = tmp_path / "scene.json"
    script.write_text(json.dumps([SCENE]))
    workers = [_worker(broker.url, script, tmp_path / f"scene-{i}.log") for i in range(2)]
    monitor = Monitor(broker.port)
    try:
        monitor.wait(lambda: sum(h.status == "ok" for h in monitor.health.values()) == 2, 20.0,
                     "two scene workers reporting ok")
        instances = sorted(monitor.health)
        # Default instance ids are unique per process (host-pid): no client-id takeover.
        assert {inst.rsplit("-", 1)[1] for inst in instances} == {str(p.pid) for p in workers}

        monitor.publish_frames(range(1, 21))
        monitor.wait(lambda: len(monitor.scenes) == 20, 10.0, "a scene for each of 20 frames")
        time.sleep(0.5)  # a duplicate would arrive within this
        with monitor.lock:
            assert set(monitor.scenes) == set(range(1, 21))
            assert all(n == 1 for n in monitor.scenes.values()), monitor.scenes  # each frame once
        monitor.wait(lambda: all(h.counters.get("published.pipeline.scene", 0) > 0
                                 for h in monitor.health.values()), 5.0, "both workers to have published")

        victim, survivor = workers
        victim_id = next(i for i in instances if i.endswith(f"-{victim.pid}"))
        survivor_id = next(i for i in instances if i.endswith(f"-{survivor.pid}"))
        victim.send_signal(signal.SIGKILL)
        victim.wait(5.0)
        monitor.wait(lambda: monitor.health[victim_id].status == "offline", 10.0, "the dead worker's Last Will")

        monitor.publish_frames(range(21, 41))
        monitor.wait(lambda: len(monitor.scenes) == 40, 10.0, "the survivor to interpret every frame")
        with monitor.lock:
            assert all(n == 1 for n in monitor.scenes.values())
            assert monitor.health[survivor_id].status == "ok"  # the will overwrote nothing of it
        before = monitor.health[survivor_id].stamp
        monitor.wait(lambda: monitor.health[survivor_id].stamp > before, 5.0, "a fresh survivor heartbeat")
    finally:
        for p in workers:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in workers:
            try:
                p.wait(10.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        monitor.close()
