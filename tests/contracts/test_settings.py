"""Settings: the checked-in example loads, environment wins, bad values name the field."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from shared.settings import Settings, load_settings

EXAMPLE = Path(__file__).resolve().parents[2] / "config" / "reachgate.example.yaml"


def test_the_example_file_lists_the_defaults():
    assert load_settings(EXAMPLE).model_dump(exclude={"mqtt_password"}) == Settings().model_dump(
        exclude={"mqtt_password"})


def test_environment_overrides_the_file(monkeypatch):
    monkeypatch.setenv("REACHGATE_SYNC__MAX_AGE", "0.4")
    monkeypatch.setenv("REACHGATE_BROKER_URL", "mqtt://broker:1883")
    s = load_settings(EXAMPLE)
    assert s.sync.max_age == 0.4 and s.broker_url == "mqtt://broker:1883"


def test_a_bad_value_names_the_field(monkeypatch):
    monkeypatch.setenv("REACHGATE_SYNC__MAX_AGE", "-1")
    with pytest.raises(ValidationError, match="sync.max_age"):
        Settings()


def test_a_missing_config_file_is_named(monkeypatch):
    monkeypatch.setenv("REACHGATE_CONFIG", "/nonexistent/reachgate.yaml")
    with pytest.raises(FileNotFoundError, match="REACHGATE_CONFIG"):
        Settings()


def test_cruise_faster_than_the_limit_is_refused():
    with pytest.raises(ValidationError, match="v_cruise"):
        Settings(robots={"r1": {"v_max": 0.5, "v_cruise": 0.8}})
