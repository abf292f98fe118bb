"""Class-prior table and the package's public surface."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

import shared.geometry as geometry
from shared.geometry.priors import ClassPriors, PriorsError, load_class_priors

ROOT = Path(__file__).resolve().parents[2]


def test_checked_in_priors_equal_the_code_defaults() -> None:
    assert load_class_priors(ROOT / "config/class_priors.yaml") == ClassPriors()


def test_person_is_dynamic_and_furniture_is_not() -> None:
    p = ClassPriors()
    assert p.lookup("person")[1].dynamic
    assert not p.lookup("chair")[1].dynamic


@pytest.mark.parametrize(
    ("label", "cls"),
    [("Person", "person"), ("pedestrians", "person"), ("office_chair", "chair"), ("Chairs", "chair"), ("spaceship", "unknown")],
)
def test_labels_map_to_classes(label: str, cls: str) -> None:
    assert ClassPriors().lookup(label)[0] == cls


def test_bad_prior_file_names_the_field(tmp_path: Path) -> None:
    doc = yaml.safe_load((ROOT / "config/class_priors.yaml").read_text())
    doc["classes"]["chair"]["depth_m"] = -1.0
    p = tmp_path / "priors.yaml"
    p.write_text(yaml.safe_dump(doc))
    with pytest.raises(PriorsError) as exc:
        load_class_priors(p)
    assert exc.value.field == "classes.chair.depth_m"


def test_prior_table_needs_an_unknown_fallback(tmp_path: Path) -> None:
    p = tmp_path / "priors.yaml"
    p.write_text(yaml.safe_dump({"classes": {"chair": {"depth_m": 0.5, "typical_width_m": [0.4, 0.7], "plausible_width_m": [0.1, 2.0]}}}))
    with pytest.raises(PriorsError):
        load_class_priors(p)


def test_public_names_are_sorted_and_importable() -> None:
    assert geometry.__all__ == sorted(geometry.__all__)
    for name in geometry.__all__:
        assert hasattr(geometry, name), name
