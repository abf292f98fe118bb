"""A fake Ollama server that speaks Ollama's HTTP protocol on a real loopback socket.

Backends under test talk to it through their real HTTP client (the `ollama` package on
httpx), so request encoding, status codes, timeouts and refused connections are the
real ones; only the model is scripted. Endpoints: `POST /api/chat` (one JSON reply, or
NDJSON chunks when the request says `"stream": true`), `GET /api/tags`, `GET /api/version`.

Every request is recorded (`server.requests`, `server.chats`) so tests can assert what a
backend sent: model name, `format` schema, base64 images, `think`, `options`.

Replies to `/api/chat` come from a FIFO script of behaviours:

    server.script(reply('{"objects": []}'), delay(3.0), status(404, {"error": "..."}))

- `reply(content)`: a normal assistant message with that content.
- `delay(seconds, content)`: wait, then reply (a client that gave up sees a timeout).
- `status(code, body)`: an HTTP error with a JSON body, as Ollama sends them.
- `malformed()`: HTTP 200 with a body that is not JSON.

An empty script answers 500 `{"error": "fake_ollama: no scripted reply"}` so a test that
forgot to script a reply fails loudly, unless `server.always(behaviour)` set a standing
answer (for long runs: every chat the script does not cover gets it; it can be changed
while the server runs).

`HOSTILE_SCENES` are replies a real VLM gives that must never open the gate: boxes in
0..1 instead of pixels, labels outside the vocabulary with and without a goal, numbers
sent as strings, an empty object, a reply without `objects`. A chat naming a model that is not in `models`
answers 404 like a server where the model was never pulled. This fake never emits
warnings or thread exceptions when a client hangs up early.
"""

from __future__ import annotations

import base64
import collections
import json
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import pytest

__all__ = [
    "Behaviour",
    "FakeOllama",
    "RecordedRequest",
    "delay",
    "CLEAR_FLOOR_SCENE",
    "HOSTILE_SCENES",
    "fake_ollama",
    "malformed",
    "reply",
    "status",
]

DEFAULT_MODELS = ("qwen2.5vl:7b", "qwen3:8b")
FAKE_VERSION = "0.6.5-fake"


@dataclass(frozen=True)
class Behaviour:
    """One scripted answer to one `/api/chat` request."""

    kind: str  # "reply" | "status" | "malformed"
    content: str = ""
    delay_s: float = 0.0
    code: int = 200
    body: dict[str, Any] = field(default_factory=dict)


def reply(content: str) -> Behaviour:
    return Behaviour("reply", content=content)


def delay(seconds: float, content: str = "{}") -> Behaviour:
    return Behaviour("reply", content=content, delay_s=seconds)


def status(code: int, body: dict[str, Any] | None = None) -> Behaviour:
    return Behaviour(
        "status", code=code, body=body if body is not None else {"error": f"HTTP {code}"}
    )


def malformed() -> Behaviour:
    return Behaviour("malformed")


_FLOOR_PX = [[0, 479], [639, 479], [639, 300], [0, 300]]

#: name → reply content (a 640x480 frame). Each must end in zero SAFE commands.
HOSTILE_SCENES: dict[str, str] = {
    # Boxes and polygons in 0..1 (the same scene in pixels is `person_px` below).
    "normalised_boxes": json.dumps({
        "objects": [{"label": "person", "box": [0.42, 0.45, 0.58, 0.95], "confidence": 0.9}],
        "floor": [{"label": "floor", "polygon": [[0, 1], [1, 1], [1, 0.62], [0, 0.62]], "confidence": 0.9}],
        "hazards": [], "goal": None, "summary": "a person ahead"}),
    # A person-sized box right ahead with a label outside the vocabulary.
    "unknown_label_no_goal": json.dumps({
        "objects": [{"label": "boy", "box": [270, 215, 370, 470], "confidence": 0.95}],
        "floor": [{"label": "floor", "polygon": _FLOOR_PX, "confidence": 0.9}],
        "hazards": [], "goal": None, "summary": "a boy ahead"}),
    "unknown_label_with_goal": json.dumps({
        "objects": [{"label": "worker", "box": [270, 215, 370, 470], "confidence": 0.95}],
        "floor": [{"label": "floor", "polygon": _FLOOR_PX, "confidence": 0.9}],
        "hazards": [], "goal": {"kind": "open_door", "box": [420, 150, 500, 330], "confidence": 0.8},
        "summary": "a worker ahead, a door"}),
    "number_strings": json.dumps({
        "objects": [{"label": "person", "box": ["270", "215", "370", "470"], "confidence": "0.9"}],
        "floor": [{"label": "floor", "polygon": _FLOOR_PX}], "hazards": [], "goal": None}),
    "empty_object": "{}",
    "missing_objects": json.dumps({"floor": [{"label": "floor", "polygon": _FLOOR_PX}], "hazards": [],
                                   "goal": None, "summary": "floor only"}),
}

#: The control: the floor ahead and nothing on it, in pixels (SAFE commands are possible).
CLEAR_FLOOR_SCENE = json.dumps({"objects": [], "floor": [{"label": "floor", "polygon": _FLOOR_PX, "confidence": 0.9}],
                                "hazards": [], "goal": None, "summary": "clear floor"})


@dataclass(frozen=True)
class RecordedRequest:
    method: str
    path: str
    headers: dict[str, str]
    raw: bytes
    #: The decoded JSON body, or None when the body was empty or not JSON.
    body: dict[str, Any] | None
    received_at: float

    @property
    def images(self) -> list[bytes]:
        """Decoded images of every message in a chat request."""
        out: list[bytes] = []
        for msg in (self.body or {}).get("messages", []):
            out.extend(base64.b64decode(img, validate=True) for img in msg.get("images") or [])
        return out


class FakeOllama:
    """The server. Use as a context manager, or through the `fake_ollama` fixture."""

    def __init__(self, *, models: Sequence[str] = DEFAULT_MODELS) -> None:
        self.models = list(models)
        self.requests: list[RecordedRequest] = []
        self._script: collections.deque[Behaviour] = collections.deque()
        self._always: Behaviour | None = None
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._httpd: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None

    # --- lifecycle -------------------------------------------------------------

    def start(self) -> FakeOllama:
        handler = _make_handler(self)
        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(
            target=self._httpd.serve_forever,
            kwargs={"poll_interval": 0.05},
            name=f"fake-ollama[{self.port}]",
            daemon=True,
        )
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stopping.set()  # wakes handlers sleeping in a delay()
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self._httpd = None
        self._thread = None

    def __enter__(self) -> FakeOllama:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # --- what tests use ------------------------------------------------------------

    @property
    def port(self) -> int:
        assert self._httpd is not None, "server not started"
        return int(self._httpd.server_address[1])

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def script(self, *behaviours: Behaviour) -> FakeOllama:
        with self._lock:
            self._script.extend(behaviours)
        return self

    def always(self, behaviour: Behaviour | None) -> FakeOllama:
        """Answer every chat the script does not cover with `behaviour` (None: 500 again)."""
        with self._lock:
            self._always = behaviour
        return self

    @property
    def chats(self) -> list[RecordedRequest]:
        with self._lock:
            return [r for r in self.requests if r.path == "/api/chat"]

    @property
    def last_chat(self) -> RecordedRequest:
        chats = self.chats
        assert chats, "no /api/chat request was received"
        return chats[-1]

    # --- used by the handler -----------------------------------------------------

    def _record(self, req: RecordedRequest) -> None:
        with self._lock:
            self.requests.append(req)

    def _next(self) -> Behaviour | None:
        with self._lock:
            return self._script.popleft() if self._script else self._always

    def _sleep(self, seconds: float) -> bool:
        """Sleep unless the server is stopping; True when the full delay elapsed."""
        return not self._stopping.wait(seconds)


def _now_iso() -> str:
    return datetime.now(UTC).isoformat().replace("+00:00", "Z")


def _make_handler(server: FakeOllama) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"
        server_version = "fake-ollama"

        def log_message(self, format: str, *args: Any) -> None:
            pass  # keep test output quiet

        # -- plumbing ----------------------------------------------------------

        def _read_body(self) -> bytes:
            n = int(self.headers.get("Content-Length") or 0)
            return self.rfile.read(n) if n else b""

        def _record(self, raw: bytes) -> dict[str, Any] | None:
            try:
                body = json.loads(raw) if raw else None
            except ValueError:
                body = None
            server._record(
                RecordedRequest(
                    method=self.command,
                    path=self.path,
                    headers={k.lower(): v for k, v in self.headers.items()},
                    raw=raw,
                    body=body if isinstance(body, dict) else None,
                    received_at=time.monotonic(),
                )
            )
            return body if isinstance(body, dict) else None

        def _send(self, code: int, payload: bytes, content_type: str = "application/json") -> None:
            try:
                self.send_response(code)
                self.send_header("Content-Type", content_type)
                self.send_header("Content-Length", str(len(payload)))
                self.end_headers()
                self.wfile.write(payload)
                self.wfile.flush()
            except (BrokenPipeError, ConnectionResetError, ConnectionAbortedError):
                self.close_connection = True  # the client gave up (timeout): not an error

        def _send_json(self, code: int, obj: Any) -> None:
            self._send(code, json.dumps(obj).encode())

        def _send_ndjson(self, chunks: list[dict[str, Any]]) -> None:
            try:
                self.send_response(200)
                self.send_header("Content-Type", "application/x-ndjson")
                self.send_header("Transfer-Encoding", "chunked")
                self.end_headers()
                for chunk in chunks:
                    line = json.dumps(chunk).encode() + b"\n"
                    self.wfile.write(f"{len(line):x}\r\n".encode() + line + b"\r\n")
                self.wfile.write(b"0\r\n\r\n")
                self.wfile.flush()
            except (BrokenPipeError, ConnectionResetError, ConnectionAbortedError):
                self.close_connection = True

        # -- endpoints ---------------------------------------------------------

        def do_GET(self) -> None:
            self._record(b"")
            if self.path == "/api/version":
                self._send_json(200, {"version": FAKE_VERSION})
            elif self.path == "/api/tags":
                self._send_json(200, {"models": [_tag(m) for m in server.models]})
            elif self.path == "/":
                self._send(200, b"Ollama is running", "text/plain; charset=utf-8")
            else:
                self._send_json(404, {"error": "404 page not found"})

        def do_POST(self) -> None:
            raw = self._read_body()
            body = self._record(raw)
            if self.path != "/api/chat":
                self._send_json(404, {"error": "404 page not found"})
                return
            if body is None:
                self._send_json(400, {"error": "invalid request body"})
                return
            model = str(body.get("model", ""))
            if not model:
                self._send_json(400, {"error": "model is required"})
                return
            if model not in server.models:
                self._send_json(404, {"error": f'model "{model}" not found, try pulling it first'})
                return
            behaviour = server._next()
            if behaviour is None:
                self._send_json(500, {"error": "fake_ollama: no scripted reply"})
                return
            if behaviour.delay_s > 0 and not server._sleep(behaviour.delay_s):
                self.close_connection = True
                return
            if behaviour.kind == "status":
                self._send_json(behaviour.code, behaviour.body)
            elif behaviour.kind == "malformed":
                self._send(200, b'{"model": "' + model.encode() + b'", "message": {"con')
            elif body.get("stream", True) is False:
                self._send_json(200, _final(model, behaviour.content))
            else:
                # Ollama streams by default: one chunk per token-ish piece, then a done chunk.
                text = behaviour.content
                pieces = [text[i : i + 8] for i in range(0, len(text), 8)] or [""]
                chunks = [
                    {
                        "model": model,
                        "created_at": _now_iso(),
                        "message": {"role": "assistant", "content": p},
                        "done": False,
                    }
                    for p in pieces
                ]
                chunks.append(_final(model, ""))
                self._send_ndjson(chunks)

    return Handler


def _final(model: str, content: str) -> dict[str, Any]:
    return {
        "model": model,
        "created_at": _now_iso(),
        "message": {"role": "assistant", "content": content},
        "done": True,
        "done_reason": "stop",
        "total_duration": 1_000_000,
        "load_duration": 100_000,
        "prompt_eval_count": 10,
        "prompt_eval_duration": 200_000,
        "eval_count": max(1, len(content) // 4),
        "eval_duration": 700_000,
    }


def _tag(model: str) -> dict[str, Any]:
    return {
        "name": model,
        "model": model,
        "modified_at": "2025-01-01T00:00:00Z",
        "size": 1,
        "digest": "0" * 64,
        "details": {
            "format": "gguf",
            "family": model.split(":")[0],
            "parameter_size": "",
            "quantization_level": "Q4_K_M",
        },
    }


@pytest.fixture
def fake_ollama() -> Iterator[FakeOllama]:
    """A started fake Ollama server on a free loopback port, stopped after the test."""
    with FakeOllama() as server:
        yield server
