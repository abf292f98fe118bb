"""Export the JSON Schemas of every contract to `contracts/schemas/`."""

from __future__ import annotations

import json
from pathlib import Path

from contracts import MESSAGES

SCHEMA_DIR = Path(__file__).parent / "schemas"


def render_schemas() -> dict[str, str]:
    """File name → schema text, deterministic (sorted keys, trailing newline)."""
    out: dict[str, str] = {}
    for model in MESSAGES:
        schema = model.model_json_schema(mode="validation")
        out[f"{model.schema_name}.schema.json"] = json.dumps(schema, indent=2, sort_keys=True) + "\n"
    return out


def write_schemas(directory: Path = SCHEMA_DIR) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in render_schemas().items():
        path = directory / name
        path.write_text(text)
        written.append(path)
    return written


def drifted(directory: Path = SCHEMA_DIR) -> list[str]:
    """Names of schema files missing or different from the models."""
    bad = []
    for name, text in render_schemas().items():
        path = directory / name
        if not path.exists() or path.read_text() != text:
            bad.append(name)
    return bad
