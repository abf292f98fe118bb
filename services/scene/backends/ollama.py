"""Scene backend on a vision-language model served by Ollama (qwen2.5vl by default).

One `/api/chat` request per frame through `shared.ollama.OllamaChat` (the one Ollama
client): a system prompt that states the VlmScene schema and its conventions, the size
of the image the model is given, and that image (Ollama carries images as base64 in the
message's `images`). Decoding is constrained with `format=VlmScene.model_json_schema()`
(Ollama structured outputs); seed, temperature, num_predict, num_ctx come from settings.

Qwen2.5-VL geometry. The model's image processor resizes every image so that both sides
are multiples of 28 (14-px patches merged 2×2) with the pixel count inside
[min_pixels, max_pixels], aspect ratio kept (`smart_resize`, Qwen2.5-VL's
`image_processing_qwen2_vl.py`; Ollama's `model/models/qwen25vl` does the same with
max_pixels = 28·28·1280), and answers in the pixels of *that* image. Sent as is, a
640×480 frame becomes 644×476 and every coordinate is off by up to 4 px (0.67 m of
range at 7 m on the lab camera, in the unsafe direction). So this backend resizes the
frame itself to exactly that size, tells the model that size, and maps every box and
polygon of the answer back to the original frame (`to_frame_pixels`). The geometry
gate scales its reprojection budget by the same factor (`model_pixel_scale`).

This module never validates, repairs or retries the output (the scene gate does that,
in one place); mapping back only rescales numbers where the schema puts coordinates
and leaves everything else as the model wrote it. It never pulls models: a missing
model is an operator's job (`ollama pull <model>` on the server) and is reported as
`BackendError("model_not_found")`.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import orjson

from contracts import FrameRef, ObjectLabel, VlmScene
from shared.backend import BackendError, ModelReply
from shared.model_grid import (
    QWEN_FACTOR,
    QWEN_MAX_PIXELS,
    QWEN_MIN_PIXELS,
    model_pixel_scale,
    smart_resize,
)
from shared.ollama import OllamaBackend, OllamaOptions

__all__ = [
    "OBJECT_LABELS",
    "ModelImage",
    "OllamaSceneBackend",
    "model_pixel_scale",
    "scene_system_prompt",
    "smart_resize",
    "to_frame_pixels",
]

#: Object labels the VLM is asked to use (the contract's closed vocabulary, also the enum
#: of the schema sent as `format`); anything else is read as "unknown".
OBJECT_LABELS = tuple(label.value for label in ObjectLabel)

@dataclass(frozen=True)
class ModelImage:
    """The frame as the model is given it, and the factors back to frame pixels."""

    jpeg: bytes
    width: int
    height: int
    sx: float  # frame px per model px, u
    sy: float  # frame px per model px, v


def model_image(jpeg: bytes, frame: FrameRef, *, factor: int = QWEN_FACTOR, min_pixels: int = QWEN_MIN_PIXELS,
                max_pixels: int = QWEN_MAX_PIXELS, jpeg_quality: int = 90) -> ModelImage:
    """Resize the frame to the model's own size (unchanged bytes when it already is).

    Raises BackendError("undecodable_frame") when the bytes are not an image of the
    size the frame reference says: a model must never describe a picture the geometry
    would place with the wrong calibration.
    """
    w, h = smart_resize(frame.width, frame.height, factor=factor, min_pixels=min_pixels, max_pixels=max_pixels)
    img = cv2.imdecode(np.frombuffer(jpeg, dtype=np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise BackendError("undecodable_frame", f"frame {frame.robot_id}/{frame.camera_id}#{frame.seq} "
                                                "is not a decodable image")
    if img.shape[1] != frame.width or img.shape[0] != frame.height:
        raise BackendError("undecodable_frame", f"frame #{frame.seq} decodes to {img.shape[1]}x{img.shape[0]}, "
                                                f"its reference says {frame.width}x{frame.height}")
    if (w, h) == (frame.width, frame.height):
        return ModelImage(jpeg, w, h, 1.0, 1.0)
    # INTER_AREA when shrinking (no aliasing), INTER_LINEAR when growing.
    interp = cv2.INTER_AREA if w * h < frame.width * frame.height else cv2.INTER_LINEAR
    resized = cv2.resize(img, (w, h), interpolation=interp)
    ok, buf = cv2.imencode(".jpg", resized, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
    if not ok:
        raise BackendError("undecodable_frame", f"frame #{frame.seq} could not be re-encoded at {w}x{h}")
    return ModelImage(buf.tobytes(), w, h, frame.width / w, frame.height / h)


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _scale_box(box: Any, sx: float, sy: float) -> Any:
    if isinstance(box, list) and len(box) == 4 and all(_is_number(c) for c in box):
        return [box[0] * sx, box[1] * sy, box[2] * sx, box[3] * sy]
    return box  # not a box: left for the scene gate to refuse


def _scale_polygon(poly: Any, sx: float, sy: float) -> Any:
    if isinstance(poly, list) and all(isinstance(p, list) and len(p) == 2 and all(_is_number(c) for c in p)
                                      for p in poly):
        return [[p[0] * sx, p[1] * sy] for p in poly]
    return poly


def to_frame_pixels(text: str, sx: float, sy: float) -> str:
    """The model's answer with every box and polygon mapped from model pixels to frame
    pixels. Text that is not a JSON object, and any field that is not where the schema
    puts coordinates, is returned as the model wrote it (the scene gate judges it)."""
    if sx == 1.0 and sy == 1.0:
        return text
    try:
        doc = orjson.loads(text)
    except orjson.JSONDecodeError:
        return text
    if not isinstance(doc, dict):
        return text
    for key in ("objects",):
        items = doc.get(key)
        if isinstance(items, list):
            for item in items:
                if isinstance(item, dict) and "box" in item:
                    item["box"] = _scale_box(item["box"], sx, sy)
    for key in ("floor", "hazards"):
        items = doc.get(key)
        if isinstance(items, list):
            for item in items:
                if isinstance(item, dict) and "polygon" in item:
                    item["polygon"] = _scale_polygon(item["polygon"], sx, sy)
    goal = doc.get("goal")
    if isinstance(goal, dict) and "box" in goal:
        goal["box"] = _scale_box(goal["box"], sx, sy)
    return orjson.dumps(doc).decode()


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


class OllamaSceneBackend(OllamaBackend):
    """A `SceneBackend` on an Ollama-served VLM, answering in frame pixels."""

    name = "ollama"

    def __init__(
        self,
        host: str,
        model: str = "qwen2.5vl:7b",
        timeout_s: float = 1.2,
        temperature: float = 0.0,
        *,
        options: OllamaOptions | None = None,
        image_factor: int = QWEN_FACTOR,
        image_min_pixels: int = QWEN_MIN_PIXELS,
        image_max_pixels: int = QWEN_MAX_PIXELS,
    ) -> None:
        opts = options if options is not None else OllamaOptions(temperature=temperature)
        super().__init__(host, model, timeout_s, opts)
        self._format = VlmScene.model_json_schema()
        self._bounds = {"factor": image_factor, "min_pixels": image_min_pixels, "max_pixels": image_max_pixels}

    async def interpret(self, jpeg: bytes, frame: FrameRef) -> ModelReply:
        if not jpeg:
            raise BackendError(
                "empty_frame", f"frame {frame.robot_id}/{frame.camera_id}#{frame.seq} has no bytes"
            )
        # Decoding and re-encoding take milliseconds: off the event loop, so heartbeats and
        # the frame inbox keep running meanwhile.
        image = await asyncio.to_thread(model_image, jpeg, frame, **self._bounds)
        messages: list[dict[str, Any]] = [
            {"role": "system", "content": scene_system_prompt(image.width, image.height)},
            {
                "role": "user",
                "content": (
                    f"Camera {frame.camera_id} of robot {frame.robot_id}, frame {frame.seq}, "
                    f"{image.width}x{image.height} pixels. Describe the scene as JSON."
                ),
                "images": [image.jpeg],
            },
        ]
        reply = await self._chat.chat(messages, format=self._format)
        return ModelReply(text=to_frame_pixels(reply.text, image.sx, image.sy), durations=reply.durations)
