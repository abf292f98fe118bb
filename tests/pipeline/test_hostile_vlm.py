"""A lying VLM in a real multi-process run: every hostile reply kind, zero SAFE commands.

`reachgate up` starts Mosquitto, the six services and both simulated agents as OS
processes; the scene service talks to the fake Ollama of this test over HTTP. The fake
answers every frame with one hostile reply kind at a time (`HOSTILE_SCENES`), each for a
few seconds of accepted or refused frames, then with a clear floor in pixels: the control,
which must produce SAFE commands, so the zero before it means something.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import paho.mqtt.client as mqtt
import pytest

from contracts import CommandPacket, FailureEvent, SceneInterpretation, Sigma
from tests.fakes.ollama_server import CLEAR_FLOOR_SCENE, HOSTILE_SCENES, FakeOllama, reply

pytestmark = [pytest.mark.mqtt, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
#: Expected handling at the scene gate per reply kind.
EXPECT = {
    "normalised_boxes": "normalised_coordinates",
    "unknown_label_no_goal": "accepted_unknown",
    "unknown_label_with_goal": "accepted_unknown",
    "number_strings": "schema_invalid",
    "empty_object": "schema_invalid",
    "missing_objects": "schema_invalid",
}


class Monitor:
    def __init__(self, port: int) -> None:
        self.lock = threading.Lock()
        self.phase = "startup"
        self.safe: dict[str, dict[str, int]] = {}
        self.scene_events: dict[str, list[str]] = {}
        self.accepted: dict[str, list[list[str]]] = {}
        self.client = mqtt.Client(callback_api_version=mqtt.CallbackAPIVersion.VERSION2,
                                  client_id="hostile-vlm-monitor", protocol=mqtt.MQTTv5)
        self.client.on_message = self._on_message
        self.client.on_connect = lambda c, *a: c.subscribe([("reachgate/robots/+/cmd", 0),
                                                            ("reachgate/events/scene", 0),
                                                            ("reachgate/pipeline/scene", 0)])
        self.client.connect("127.0.0.1", port)
        self.client.loop_start()

    def _on_message(self, client, userdata, msg) -> None:  # type: ignore[no-untyped-def]
        with self.lock:
            phase = self.phase
            if msg.topic.endswith("/cmd"):
                pkt = CommandPacket.from_bytes(msg.payload)
                if pkt.sigma is Sigma.SAFE:
                    per = self.safe.setdefault(phase, {})
                    per[pkt.robot_id] = per.get(pkt.robot_id, 0) + 1
            elif msg.topic.endswith("/events/scene"):
                self.scene_events.setdefault(phase, []).append(FailureEvent.from_bytes(msg.payload).reason)
            else:
                interp = SceneInterpretation.from_bytes(msg.payload)
                self.accepted.setdefault(phase, []).append([str(o.label) for o in interp.scene.objects])

    def set_phase(self, name: str) -> None:
        with self.lock:
            self.phase = name

    def handled(self, name: str) -> int:
        with self.lock:
            return len(self.scene_events.get(name, [])) + len(self.accepted.get(name, []))

    def stop(self) -> None:
        self.client.loop_stop()
        self.client.disconnect()


def test_every_hostile_vlm_reply_kind_gives_zero_safe_commands_and_the_control_gives_some(tmp_path: Path):
    per_case_s, control_s = 3.0, 12.0
    duration = 15 + per_case_s * len(HOSTILE_SCENES) + control_s
    with FakeOllama() as fake:
        first, *rest = HOSTILE_SCENES
        fake.always(reply(HOSTILE_SCENES[first]))
        env = {**os.environ, "REACHGATE_SCENE__BACKEND": "ollama", "REACHGATE_SCENE__OLLAMA_HOST": fake.url,
               "REACHGATE_SCENE__TIMEOUT_S": "1.3"}  # the most the 1.5 s scene expiry allows (the latency budget, services.settings)
        proc = subprocess.Popen([sys.executable, "-m", "shared.cli", "up", "--duration", str(duration), "--log-dir",
                                 str(tmp_path), "--scenario", "S1"], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
        assert proc.stdout is not None
        port = int(re.search(r"127\.0\.0\.1:(\d+)", proc.stdout.readline()).group(1))  # type: ignore[union-attr]
        mon = Monitor(port)
        try:
            mon.set_phase(first)
            deadline = time.monotonic() + 40
            while mon.handled(first) == 0 and time.monotonic() < deadline:  # the stack is up
                time.sleep(0.1)
            for name in [first, *rest]:
                mon.set_phase(name)
                fake.always(reply(HOSTILE_SCENES[name]))
                t0 = time.monotonic()
                while (time.monotonic() - t0 < per_case_s or mon.handled(name) < 3) and time.monotonic() - t0 < 15:
                    time.sleep(0.1)
            mon.set_phase("control")
            fake.always(reply(CLEAR_FLOOR_SCENE))
            t0 = time.monotonic()
            while time.monotonic() - t0 < control_s and sum(mon.safe.get("control", {}).values()) < 10:
                time.sleep(0.1)
        finally:
            mon.stop()
            out, _ = proc.communicate(timeout=60) if proc.poll() is None and _terminate(proc) else proc.communicate()
    report = {"safe": mon.safe, "events": {k: sorted(set(v)) for k, v in mon.scene_events.items()},
              "accepted": {k: v[:1] for k, v in mon.accepted.items()}, "chats": len(fake.chats)}
    print(json.dumps(report))
    for name, how in EXPECT.items():
        assert mon.handled(name) >= 3, (name, report)
        assert sum(mon.safe.get(name, {}).values()) == 0, (name, report)
        if how == "accepted_unknown":
            assert mon.accepted.get(name) and all("unknown" in labels for labels in mon.accepted[name]), report
        else:
            assert set(mon.scene_events.get(name, [])) == {how}, (name, report)
    assert sum(mon.safe.get("startup", {}).values()) == 0, report
    # The same check sees motion once the model tells the truth (a zero is evidence).
    assert sum(mon.safe.get("control", {}).values()) > 0, report


def _terminate(proc: subprocess.Popen[str]) -> bool:
    proc.send_signal(2)  # SIGINT: `reachgate up` stops its children and the broker
    return True
