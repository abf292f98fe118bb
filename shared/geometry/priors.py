"""Class priors for obstacle footprints: depth, typical and plausible widths, dynamics.

One monocular box fixes the near edge of a footprint on the floor (ground-contact
assumption) but not its depth; the depth comes from this table. The defaults below are
the checked-in `config/class_priors.yaml` (a test keeps the two equal).
"""

from __future__ import annotations

import os

import yaml
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, model_validator


class PriorsError(ValueError):
    """A class-prior table is unusable; `field` names what is wrong."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


class ClassPrior(BaseModel):
    """Footprint prior of one obstacle class, metres."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    depth_m: float = Field(gt=0.0)
    typical_width_m: tuple[float, float]
    plausible_width_m: tuple[float, float]
    dynamic: bool = False
    aliases: tuple[str, ...] = ()

    @model_validator(mode="after")
    def _ranges(self) -> ClassPrior:
        for name in ("typical_width_m", "plausible_width_m"):
            lo, hi = getattr(self, name)
            if not (0.0 <= lo <= hi):
                raise ValueError(f"{name} must be [min, max] with 0 <= min <= max, got {(lo, hi)}")
        if not (self.plausible_width_m[0] <= self.typical_width_m[0] <= self.typical_width_m[1] <= self.plausible_width_m[1]):
            raise ValueError("typical_width_m must lie inside plausible_width_m")
        return self


def _p(depth: float, typ: tuple[float, float], plaus: tuple[float, float], dynamic: bool, aliases: tuple[str, ...]) -> ClassPrior:
    return ClassPrior(depth_m=depth, typical_width_m=typ, plausible_width_m=plaus, dynamic=dynamic, aliases=aliases)


DEFAULT_CLASSES: dict[str, ClassPrior] = {
    "person": _p(0.45, (0.40, 0.70), (0.15, 1.50), True, ("human", "pedestrian", "people", "man", "woman", "child")),
    "chair": _p(0.55, (0.40, 0.70), (0.15, 1.50), False, ("stool", "armchair", "office chair")),
    "cabinet": _p(0.50, (0.40, 1.20), (0.15, 3.00), False, ("shelf", "bookshelf", "locker", "drawer")),
    "table": _p(0.80, (0.60, 1.80), (0.25, 4.00), False, ("desk", "bench")),
    "wall": _p(0.20, (0.50, 10.0), (0.05, 30.0), False, ("partition", "pillar", "column")),
    "door": _p(0.10, (0.70, 1.00), (0.30, 2.50), False, ("closed door", "doorway")),
    "box": _p(0.40, (0.20, 0.80), (0.05, 2.00), False, ("carton", "package", "crate", "bin", "trash can")),
    "robot": _p(0.60, (0.30, 0.80), (0.15, 1.50), True, ("car", "vehicle", "svea", "go2", "dog")),
    # The most dangerous class (DESIGN rule 10): anything the model could not name may be a
    # person, so it moves at the pedestrian bound; projection gives it maximum
    # perception uncertainty (no confidence).
    "unknown": _p(0.60, (0.20, 1.00), (0.05, 5.00), True, ("object", "obstacle")),
}


class ClassPriors(BaseModel):
    """The prior table. Labels are matched case-insensitively, then by alias, then by a
    trailing plural "s"; anything else uses the `unknown` entry."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    classes: dict[str, ClassPrior] = Field(default_factory=lambda: dict(DEFAULT_CLASSES))
    _index: dict[str, str] | None = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _has_unknown(self) -> ClassPriors:
        if "unknown" not in self.classes:
            raise ValueError("classes must contain an 'unknown' entry (the fallback)")
        if not self.classes["unknown"].dynamic:
            raise ValueError("classes.unknown.dynamic must be true: an unrecognised obstacle may be a person")
        index: dict[str, str] = {}
        for name, prior in self.classes.items():
            for alias in prior.aliases:
                index.setdefault(_norm(alias), name)
        for name in self.classes:
            index[_norm(name)] = name
        self._index = index
        return self

    def lookup(self, label: str) -> tuple[str, ClassPrior]:
        """(canonical class name, prior) for a VLM label."""
        index = self._index or {}
        key = _norm(label)
        name = index.get(key) or (index.get(key[:-1]) if key.endswith("s") else None) or "unknown"
        return name, self.classes[name]


def _norm(label: str) -> str:
    return " ".join(label.strip().lower().replace("_", " ").replace("-", " ").split())


def load_class_priors(path: str | os.PathLike[str]) -> ClassPriors:
    """Read a class-prior table (format: config/class_priors.yaml); errors name the field."""
    try:
        with open(path, encoding="utf-8") as fh:
            doc = yaml.safe_load(fh)
    except OSError as exc:
        raise PriorsError("path", f"cannot read {path}: {exc}") from exc
    except yaml.YAMLError as exc:
        raise PriorsError("path", f"{path} is not valid YAML: {exc}") from exc
    if not isinstance(doc, dict) or not isinstance(doc.get("classes"), dict):
        raise PriorsError("classes", "expected a mapping `classes: {name: {...}}`")
    try:
        return ClassPriors.model_validate(doc)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err.get("loc", ())) or "classes"
        raise PriorsError(loc, err.get("msg", str(exc))) from exc
