"""The one client of Ollama in reachgate: both model backends (scene VLM, reasoner LLM)
talk to the model server through `OllamaChat` and nothing else.

What it guarantees:
- a hard deadline on every call: the configured `timeout_s`, or less when the caller
  says the answer would be useless later (`chat(..., timeout_s=remaining)`: a scene
  model is not waited for past the moment its scene would expire);
- the sampling and context options come from configuration (`OllamaOptions`: seed,
  temperature, num_predict, num_ctx, keep_alive), so a run is reproducible and the
  server never has to guess a context size;
- a warm-up call that loads the model before the first frame (a cold load takes
  seconds, far past any frame's budget);
- the model server's own durations (total, load, prompt_eval, eval) with every reply
  (`ModelReply.durations`), for the latency trace.

It never pulls models (an operator does: `ollama pull <tag>`) and never validates,
repairs or retries what the model said (the gates do that, in one place each).
Every failure is a `BackendError`:

    timeout              no complete reply within the call's deadline
    backend_unreachable  connection refused / host unreachable / connect timed out
    model_not_found      HTTP 404 (model not pulled on that server)
    backend_error        any other HTTP error, or a reply that is not Ollama's JSON
"""

from __future__ import annotations

import asyncio
import json
import math
from dataclasses import dataclass
from typing import Any

import httpx
import ollama
import pydantic

from shared.backend import BackendError, ModelReply

__all__ = ["OllamaBackend", "OllamaChat", "OllamaOptions", "durations_of"]

#: Ollama reports durations in nanoseconds under these keys.
_DURATION_KEYS = {"total_duration": "total", "load_duration": "load",
                  "prompt_eval_duration": "prompt_eval", "eval_duration": "eval"}


@dataclass(frozen=True)
class OllamaOptions:
    """Sampling and residency options sent with every call (from the service settings).

    `seed` and `temperature` 0 make the model's answer a function of its input;
    `num_predict` caps the reply length (a runaway answer is cut, then refused by the
    schema check, instead of eating the frame's budget); `num_ctx` fixes the context
    window (image tokens plus prompt must fit); `keep_alive` keeps the model resident.
    """

    seed: int = 0
    temperature: float = 0.0
    num_predict: int = 1024
    num_ctx: int = 8192
    keep_alive: str | float = "30m"

    def as_request(self) -> dict[str, Any]:
        return {"seed": self.seed, "temperature": self.temperature, "num_predict": self.num_predict,
                "num_ctx": self.num_ctx}


def durations_of(response: Any) -> dict[str, float]:
    """The server's own durations of one reply, in seconds (keys it did not send are absent)."""
    out: dict[str, float] = {}
    for key, name in _DURATION_KEYS.items():
        ns = getattr(response, key, None)
        # A server's garbage (negative, NaN, inf) is left out, never carried as a number.
        if isinstance(ns, int | float) and not isinstance(ns, bool) and math.isfinite(ns) and ns >= 0:
            out[name] = float(ns) / 1e9
    return out


class OllamaChat:
    """One model on one Ollama server: non-streaming chat calls with a hard deadline."""

    def __init__(
        self,
        *,
        host: str,
        model: str,
        timeout_s: float,
        options: OllamaOptions | None = None,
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
        self.options = options or OllamaOptions()
        self._client: ollama.AsyncClient | None = None

    @property
    def keep_alive(self) -> str | float:
        return self.options.keep_alive

    def _get_client(self) -> ollama.AsyncClient:
        if self._client is None:
            # Each call's asyncio deadline is the real limit (the warm-up's is minutes, a
            # frame's a second); the socket only bounds connecting, so a dead host is
            # reported as unreachable rather than as a slow model.
            self._client = ollama.AsyncClient(host=self.host, timeout=httpx.Timeout(None, connect=self.timeout_s))
        return self._client

    async def chat(
        self,
        messages: list[dict[str, Any]],
        *,
        format: dict[str, Any],
        think: bool | None = None,
        timeout_s: float | None = None,
        options: dict[str, Any] | None = None,
    ) -> ModelReply:
        """The assistant message's content, raw, with the server's durations.

        `timeout_s` shortens (never lengthens) the configured deadline for this call.
        Raises BackendError.
        """
        deadline = self.timeout_s if timeout_s is None else min(self.timeout_s, timeout_s)
        return await self._call(messages, format=format, think=think, deadline=deadline, options=options)

    async def _call(self, messages: list[dict[str, Any]], *, format: dict[str, Any], think: bool | None,
                    deadline: float, options: dict[str, Any] | None) -> ModelReply:
        if not deadline > 0:
            raise BackendError("timeout", f"no time left for model {self.model} (budget {deadline:.3f} s)")
        client = self._get_client()
        try:
            async with asyncio.timeout(deadline):
                response = await client.chat(
                    model=self.model,
                    messages=messages,
                    format=format,
                    options={**self.options.as_request(), **(options or {})},
                    think=think,
                    stream=False,
                    keep_alive=self.options.keep_alive,
                )
        except TimeoutError:
            raise self._timeout(deadline) from None
        except httpx.ConnectTimeout:
            raise self._unreachable("connect timed out") from None
        except httpx.TimeoutException:
            raise self._timeout(deadline) from None
        except ConnectionError as e:  # what the ollama client raises on httpx.ConnectError
            raise self._unreachable(str(e)) from None
        except ollama.ResponseError as e:
            raise self._response_error(e) from None
        except (httpx.HTTPError, json.JSONDecodeError, pydantic.ValidationError) as e:
            raise BackendError(
                "backend_error",
                f"unreadable reply from {self.host} for model {self.model}: {type(e).__name__}: {e}",
            ) from None
        return ModelReply(text=response.message.content or "", durations=durations_of(response))

    async def warm_up(self, timeout_s: float) -> ModelReply:
        """Load the model into memory with a one-token call (a cold load takes seconds:
        better before the first frame than inside its budget). Raises BackendError."""
        return await self._call([{"role": "user", "content": "Reply with {}."}], format={"type": "object"},
                                think=None, deadline=timeout_s, options={"num_predict": 1})

    async def check(self) -> None:
        """Fail with BackendError unless the server answers and has the model pulled."""
        client = self._get_client()
        try:
            async with asyncio.timeout(self.timeout_s):
                tags = await client.list()
        except (TimeoutError, httpx.TimeoutException):
            raise self._timeout(self.timeout_s) from None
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

    def _timeout(self, deadline: float) -> BackendError:
        return BackendError(
            "timeout",
            f"no reply from model {self.model} at {self.host} within {deadline:g} s",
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


class OllamaBackend:
    """What every Ollama-served backend shares: one `OllamaChat`, the model name, a
    readiness check, a warm-up call and closing."""

    def __init__(self, host: str, model: str, timeout_s: float, options: OllamaOptions) -> None:
        self._chat = OllamaChat(host=host, model=model, timeout_s=timeout_s, options=options)

    @property
    def model(self) -> str:
        return self._chat.model

    @property
    def options(self) -> OllamaOptions:
        return self._chat.options

    @property
    def temperature(self) -> float:
        return self._chat.options.temperature

    async def check(self) -> None:
        """Raise BackendError unless the server is up and the model is pulled."""
        await self._chat.check()

    async def warm_up(self, timeout_s: float) -> ModelReply:
        """Load the model before the first real call (raises BackendError)."""
        return await self._chat.warm_up(timeout_s)

    async def aclose(self) -> None:
        await self._chat.aclose()
