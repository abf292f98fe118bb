"""Settings: the checked-in example loads, environment wins, bad values name the field."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from services.settings import Settings, load_settings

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


def test_the_noise_budget_has_one_k_sigma():
    # Issue 12: O⁺ (the obstacles' placement) and the tube's initial set (the robot's own
    # state) use one k_σ; two different ones are refused, naming both.
    assert Settings().reach.k_sigma == Settings().geometry.conversion.inflation.k_sigma
    with pytest.raises(ValidationError, match="one k_σ"):
        Settings(reach={"k_sigma": 2.0})
    s = Settings(reach={"k_sigma": 2.0}, geometry={"conversion": {"inflation": {"k_sigma": 2.0}}})
    assert s.reach.k_sigma == 2.0


# --- settings checked together (the latency budget, services.settings) -----------------------


def test_the_defaults_fit_together():
    from services.settings import timing_conflicts

    assert timing_conflicts(Settings()) == []


def test_a_model_timeout_longer_than_the_scene_can_carry_is_refused_with_a_fit():
    # A 2.0 s timeout: a scene that late (plus the frame's age and the longest tube, 1.3 s
    # for the default robots) is past the 3.0 s its sets cover.
    with pytest.raises(ValidationError) as err:
        Settings(scene={"timeout_s": 2.0})
    text = str(err.value)
    assert "scene.timeout_s=2" in text and "scene_expiry_s=3" in text and "longest tube 1.3 s" in text
    assert "fits: scene.timeout_s ≤ 1.57" in text


def test_a_1s_model_with_one_call_in_flight_is_refused_and_two_fit():
    with pytest.raises(ValidationError) as err:
        Settings(scene={"backend": "ollama", "expected_latency_s": 1.0})
    text = str(err.value)
    assert "scene model latency 1 s with scene.max_in_flight=1" in text
    assert "2.13 s old" in text and "fits: scene.max_in_flight ≥ 2" in text
    ok = Settings(scene={"backend": "ollama", "expected_latency_s": 1.0, "max_in_flight": 2})
    assert ok.scene.max_in_flight == 2


def test_a_model_slower_than_its_timeout_is_refused():
    with pytest.raises(ValidationError, match=r"scene.timeout_s=0.4 is not above the scene model latency 0.5 s"):
        Settings(scene={"backend": "ollama", "timeout_s": 0.4})


def test_a_model_that_cannot_beat_the_expiry_names_only_the_latency():
    with pytest.raises(ValidationError) as err:
        Settings(scene={"backend": "ollama", "expected_latency_s": 1.55, "timeout_s": 1.56})
    assert "fits: a model latency ≤" in str(err.value) and "max_in_flight ≥" not in str(err.value)


def test_a_reasoner_timeout_past_t_valid_is_refused():
    with pytest.raises(ValidationError, match=r"reasoner.timeout_s=2 exceeds min\(command.t_valid_static=1.5"):
        Settings(reasoner={"timeout_s": 2.0})


def test_the_checks_follow_the_configured_expiry_and_camera_rate():
    # A longer expiry (with observed floor eroded that far) lets one call in flight fit; a
    # slower camera makes frames older.
    Settings(scene={"backend": "ollama", "expected_latency_s": 1.0},
             geometry={"conversion": {"scene_expiry_s": 4.0, "world_model": {"people_lookahead_s": 4.0}}})
    with pytest.raises(ValidationError, match="frame age 0.533"):
        Settings(robots={"go2": {"camera": True, "rates": {"camera": 2.0}}})


def test_a_scene_valid_past_the_erosion_of_its_observed_floor_is_refused():
    # Issue 12: a scene's validity is what its sets cover; observed-free floor is eroded
    # for people only up to people_lookahead_s, so the expiry may not exceed it.
    with pytest.raises(ValidationError, match=r"scene_expiry_s=4 exceeds .*people_lookahead_s=3"):
        Settings(geometry={"conversion": {"scene_expiry_s": 4.0}})


def test_a_context_window_too_small_for_the_image_is_refused():
    # The Go2's 1280x720 frame is 46x26 = 1196 image tokens on Qwen2.5-VL's grid.
    go2 = {"width": 1280, "height": 720, "fx": 920.0, "fy": 920.0, "cx": 640.0, "cy": 360.0}
    with pytest.raises(ValidationError, match=r"cannot hold a 1288x728 image \(1196 tokens\)"):
        Settings(scene={"backend": "ollama", "ollama_num_ctx": 2048}, geometry={"camera": go2})
    Settings(scene={"backend": "ollama"}, geometry={"camera": go2})  # the default 8192 does
