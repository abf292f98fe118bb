"""Scene backend on a vision-language model served by Ollama (qwen2.5vl by default).

One `/api/chat` request per frame: a system prompt that states the VlmScene schema and
its conventions, the frame's size, and the JPEG (Ollama carries images as base64 in the
message's `images`). Decoding is constrained with `format=VlmScene.model_json_schema()`
(Ollama structured outputs) and temperature 0.

This module returns the model's raw text. It never validates, repairs or retries the
output (the scene gate does that, in one place), and it never pulls models: a missing
model is an operator's job (`ollama pull <model>` on the server) and is reported as
`BackendError("model_not_found")`.

`OllamaChat` is the one place that talks to Ollama; the reasoner backend reuses it. It
puts a hard deadline on the whole call and maps every failure to a `BackendError`:

    timeout              no complete reply within timeout_s
    backend_unreachable  connection refused / host unreachable / connect timed out
    model_not_found      HTTP 404 (model not pulled on that server)
    backend_error        any other HTTP error, or a reply that is not Ollama's JSON
"""

from __future__ import annotations

import asyncio
import json
from typing import Any

import httpx
import ollama
import pydantic

from contracts import FrameRef, ObjectLabel, VlmScene
from services.scene.backends.base import BackendError

__all__ = ["OBJECT_LABELS", "OllamaChat", "OllamaSceneBackend", "scene_system_prompt"]

#: Object labels the VLM is asked to use (the contract's closed vocabulary, also the enum
#: of the schema sent as `format`); anything else is read as "unknown".
OBJECT_LABELS = tuple(label.value for label in ObjectLabel)


class OllamaChat:
    """One model on one Ollama server: a non-streaming chat call with a hard deadline."""

    def __init__(
        self,
        *,
        host: str,
        model: str,
        timeout_s: float,
        keep_alive: str | float | None = "30m",
    ) -> None:
        if not host:
            raise ValueError("host must be an Ollama URL such as http://ollama:11434")
        if not model:
            raise ValueError("model must name an Ollama model tag such as qwen3:8b")
        if not timeout_s > 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        self.host = host
        self.model = model
        self.timeout_s = float(timeout_s)
        self.keep_alive = keep_alive
        self._client: ollama.AsyncClient | None = None

    def _get_client(self) -> ollama.AsyncClient:
        if self._client is None:
            self._client = ollama.AsyncClient(host=self.host, timeout=self.timeout_s)
        return self._client

    async def chat(
        self,
        messages: list[dict[str, Any]],
        *,
        format: dict[str, Any],
        options: dict[str, Any],
        think: bool | None = None,
    ) -> str:
        """The assistant message's content, raw. Raises BackendError."""
        client = self._get_client()
        try:
            async with asyncio.timeout(self.timeout_s):
                response = await client.chat(
                    model=self.model,
                    messages=messages,
                    format=format,
                    options=options,
                    think=think,
                    stream=False,
                    keep_alive=self.keep_alive,
                )
        except TimeoutError:
            raise self._timeout() from None
        except httpx.ConnectTimeout:
            raise self._unreachable("connect timed out") from None
        except httpx.TimeoutException:
            raise self._timeout() from None
        except ConnectionError as e:  # what the ollama client raises on httpx.ConnectError
            raise self._unreachable(str(e)) from None
        except ollama.ResponseError as e:
            raise self._response_error(e) from None
        except (httpx.HTTPError, json.JSONDecodeError, pydantic.ValidationError) as e:
            raise BackendError(
                "backend_error",
                f"unreadable reply from {self.host} for model {self.model}: {type(e).__name__}: {e}",
            ) from None
        return response.message.content or ""

    async def check(self) -> None:
        """Fail with BackendError unless the server answers and has the model pulled."""
        client = self._get_client()
        try:
            async with asyncio.timeout(self.timeout_s):
                tags = await client.list()
        except (TimeoutError, httpx.TimeoutException):
            raise self._timeout() from None
        except ConnectionError as e:
            raise self._unreachable(str(e)) from None
        except ollama.ResponseError as e:
            raise self._response_error(e) from None
        except (httpx.HTTPError, json.JSONDecodeError, pydantic.ValidationError) as e:
            raise BackendError(
                "backend_error", f"unreadable /api/tags from {self.host}: {e}"
            ) from None
        names = {m.model for m in tags.models if m.model}
        wanted = {self.model} if ":" in self.model else {self.model, f"{self.model}:latest"}
        if not names & wanted:
            raise self._not_found(f"the server lists {sorted(names)}")

    async def aclose(self) -> None:
        if self._client is not None:
            await self._client.close()
            self._client = None

    # --- error mapping -----------------------------------------------------------

    def _timeout(self) -> BackendError:
        return BackendError(
            "timeout",
            f"no reply from model {self.model} at {self.host} within {self.timeout_s:g} s",
        )

    def _unreachable(self, why: str) -> BackendError:
        return BackendError(
            "backend_unreachable", f"cannot connect to Ollama at {self.host}: {why}"
        )

    def _not_found(self, why: str) -> BackendError:
        return BackendError(
            "model_not_found",
            f"model {self.model!r} is not available on {self.host} ({why}); an operator must pull "
            f"it once on that server: `ollama pull {self.model}` "
            f"(compose: `docker compose exec ollama ollama pull {self.model}`)",
        )

    def _response_error(self, e: ollama.ResponseError) -> BackendError:
        if e.status_code == 404:
            return self._not_found(str(e.error))
        return BackendError(
            "backend_error", f"Ollama at {self.host} answered HTTP {e.status_code}: {e.error}"
        )


def scene_system_prompt(width: int, height: int) -> str:
    """What the VLM is told about the output schema, for a width×height frame."""
    labels = ", ".join(OBJECT_LABELS)
    return f"""\
You are the perception module of a mobile robot. You look at one camera image and \
describe what a ground robot must know to move safely. Reply with one JSON object and \
nothing else, following this schema exactly (no other keys):

{{
  "objects": [{{"label": str, "box": [u_min, v_min, u_max, v_max], "confidence": number in [0,1] or null}}],
  "floor":   [{{"label": "floor", "polygon": [[u, v], ...], "confidence": number or null}}],
  "hazards": [{{"label": str, "polygon": [[u, v], ...], "confidence": number or null}}],
  "goal":    {{"kind": "open_door" | "waypoint" | "marker", "box": [u_min, v_min, u_max, v_max], "confidence": number or null}} or null,
  "summary": str
}}

Conventions:
- The image is {width} pixels wide and {height} pixels high. Coordinates are pixels: u \
from 0 (left edge) to {width} (right edge), v from 0 (top edge) to {height} (bottom edge). \
Every coordinate must lie inside the image.
- "objects": every obstacle a robot could hit, one entry per physical object. "label" is \
exactly one of: {labels}. Use "unknown" for an obstacle that fits none of them. "box" is \
the tightest axis-aligned box around the object, with u_min < u_max and v_min < v_max; \
its bottom edge v_max is where the object touches the floor.
- "confidence" is your probability that the entry is correct. Use null when you are \
unsure; never invent a confident number.
- "floor": polygons (3 to 64 vertices, in order around the boundary) covering the floor \
a robot can drive on.
- "hazards": polygons around places a robot must not enter although they may look like \
floor: stairs, drops, holes, ramps, wet or cluttered floor; "label" names the hazard \
(for example "stairs", "drop", "hole").
- "goal": the most visible goal cue (an open door, a waypoint marker), or null if none.
- "summary": one short sentence (at most 400 characters).
- Report only what is visible. Empty lists are valid answers.
"""


class OllamaBackend:
    """What every Ollama-served backend shares: one `OllamaChat`, the model name, the
    sampling temperature, a readiness check and closing."""

    def __init__(self, host: str, model: str, timeout_s: float, temperature: float,
                 keep_alive: str | float | None) -> None:
        self._chat = OllamaChat(host=host, model=model, timeout_s=timeout_s, keep_alive=keep_alive)
        self.temperature = float(temperature)

    @property
    def model(self) -> str:
        return self._chat.model

    async def check(self) -> None:
        """Raise BackendError unless the server is up and the model is pulled."""
        await self._chat.check()

    async def aclose(self) -> None:
        await self._chat.aclose()


class OllamaSceneBackend(OllamaBackend):
    """A `SceneBackend` on an Ollama-served VLM."""

    name = "ollama"

    def __init__(
        self,
        host: str,
        model: str = "qwen2.5vl:7b",
        timeout_s: float = 2.0,
        temperature: float = 0.0,
        *,
        keep_alive: str | float | None = "30m",
    ) -> None:
        super().__init__(host, model, timeout_s, temperature, keep_alive)
        self._format = VlmScene.model_json_schema()


    async def interpret(self, jpeg: bytes, frame: FrameRef) -> str:
        if not jpeg:
            raise BackendError(
                "empty_frame", f"frame {frame.robot_id}/{frame.camera_id}#{frame.seq} has no bytes"
            )
        messages: list[dict[str, Any]] = [
            {"role": "system", "content": scene_system_prompt(frame.width, frame.height)},
            {
                "role": "user",
                "content": (
                    f"Camera {frame.camera_id} of robot {frame.robot_id}, frame {frame.seq}, "
                    f"{frame.width}x{frame.height} pixels. Describe the scene as JSON."
                ),
                "images": [jpeg],
            },
        ]
        return await self._chat.chat(
            messages, format=self._format, options={"temperature": self.temperature}
        )
