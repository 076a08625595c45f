"""The table of perturbation keys (``sim/perturbation_keys.py``) and what is derived from it: the random streams
in their fixed order, the config's ``perturbations:`` fields, the scaling of the default ranges, the draw's
leaves and what ``tecvp identify`` fits. Plain data: nothing is compiled."""

from __future__ import annotations

from typing import NamedTuple

import pytest

from tecvp_jax.identify import keys as identify_keys
from tecvp_jax.sim import perturbation_keys
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.store import identified_io
from tecvp_jax.tuning import config, defaults

KEYS = perturbation_keys.KEYS


def test_the_random_streams_keep_their_order():
    """Each stream's index seeds its draws: the order is the one every committed result was drawn with."""
    assert pert._STREAMS == (
        "payload_kg", "payload_offset_m", "friction", "joint_damping_scale", "joint_armature_scale",
        "motor_strength_scale", "link_length_error_m", "joint_angle_noise_rad", "joint_rate_noise_rad_s",
        "imu_attitude_noise_rad", "imu_rate_noise_rad_s", "torso_position_noise_m", "torso_velocity_noise_m_s",
        "encoder_resolution_rad", "latency_steps", "control_period_steps", "terrain_roughness_m",
        "terrain_wavelength_m", "push.force_n", "push.duration_s", "push.time_s", "push.direction",
        "payload.direction", "noise_key", "terrain.phases", "payload_offset_x_m", "payload_offset_y_m",
        "thigh_length_error_m", "shank_length_error_m")
    indices = sorted([k.stream for k in KEYS.values()] + list(perturbation_keys.OTHER_STREAMS.values()))
    assert indices == list(range(len(pert._STREAMS)))


def test_every_config_key_has_one_entry_and_every_entry_a_config_key():
    fields = [f for f in config.Perturbations.model_fields if f not in ("samples", "seed", "scale_with_robot")]
    flat = [n for f in fields for n in ([f"push.{s}" for s in config.Push.model_fields] if f == "push" else [f])]
    assert flat == list(KEYS)
    assert list(pert.SCALAR_KEYS) == [f for f in fields if f != "push"]
    assert {k.group for k in KEYS.values()} == set(perturbation_keys.GROUPS)
    properties = config.json_schema()["$defs"]
    for name, k in KEYS.items():
        section, field = ("Push", name[5:]) if k.group == "push" else ("Perturbations", name)
        schema = properties[section]["properties"][field]
        assert schema["description"] == k.description, name
        numbers = [f for o in schema["anyOf"] for f in o.get("oneOf", [o]) if f.get("type") in ("number", "integer")]
        assert (numbers[0]["minimum"], numbers[0]["maximum"]) == (k.low, k.high), name
        assert numbers[0]["type"] == ("integer" if k.integer else "number"), name
        assert k.nominal is None or k.low <= k.nominal <= k.high, name
    assert pert.INTEGER_KEYS == ("latency_steps", "control_period_steps")


def test_each_key_fills_leaves_of_the_draw():
    leaves = set(pert.Perturbation._fields)
    filled = {f for k in KEYS.values() for f in k.fills}
    assert filled <= leaves
    assert leaves - filled == {"noise_key"}  # a stream of its own, drawn whatever the keys
    assert pert.MODEL_DRAW_FIELDS == ("payload_kg", "payload_offset_m", "friction", "joint_damping_scale",
                                      "joint_armature_scale", "motor_strength_scale", "link_length_error_m",
                                      "terrain_heights")


def test_the_default_ranges_scale_as_masses_forces_lengths_and_delays():
    assert defaults.PERTURBATION_SCALING == {
        "payload_kg": "weight", "push.force_n": "weight", "payload_offset_m": "size", "link_length_error_m": "size",
        "latency_steps": "period", "terrain_roughness_m": "size", "terrain_wavelength_m": "size"}


class _Robot(NamedTuple):
    weight_scale: float = 1.0
    size_scale: float = 1.0
    control_dt_s: float = 0.001


def test_a_delay_range_keeps_its_milliseconds_on_another_control_period():
    """Counted in control periods, a range of the paper robot's (1 ms) rounds outwards to whole periods of the
    robot's: its low end down, its high end up, so the robot's range holds the paper's in ms."""
    section = {"latency_steps": {"low": 0, "high": 2}, "payload_kg": {"low": 0, "high": 15}}
    assert defaults.scaled_perturbations(section, _Robot()) is section
    assert defaults.scaled_perturbations(section, _Robot(control_dt_s=0.002)) == {
        "latency_steps": {"low": 0, "high": 1}, "payload_kg": {"low": 0, "high": 15}}
    three_ms = defaults.scaled_perturbations({"latency_steps": {"low": 1, "high": 4}}, _Robot(control_dt_s=0.003))
    assert three_ms == {"latency_steps": {"low": 0, "high": 2}}  # 0-6 ms holds 1-4 ms
    assert defaults.scaled_perturbations({"latency_steps": [2, 4]}, _Robot(control_dt_s=0.002)) == {"latency_steps": [1, 2]}
    half_ms = defaults.scaled_perturbations({"latency_steps": 3}, _Robot(control_dt_s=0.0005))
    assert half_ms == {"latency_steps": 6}


def test_identify_fits_the_identifiable_keys_of_the_table():
    identified = {name: k.identified for name, k in KEYS.items() if k.identified is not None}
    assert set(identify_keys.ASKABLE) == {i.asked_as for i in identified.values()}
    assert identify_keys.ASKABLE == ("payload_kg", "payload_offset_xy_m", "friction", "joint_damping_scale",
                                     "joint_armature_scale", "motor_strength_scale", "latency_steps",
                                     "link_length_error_m")
    assert set(identify_keys._KEYS) == set(identified) - {"latency_steps"}  # the latency is profiled
    for name, key in identify_keys._KEYS.items():
        assert key.name == name and key.low < key.nominal < key.high and key.scale > 0, name
    assert identify_keys._KEYS["payload_kg"] == ("payload_kg", -10.0, 60.0, 0.0, 5.0)
    assert identify_keys.EXPANDS == {"payload_offset_xy_m": ("payload_offset_x_m", "payload_offset_y_m"),
                                     "link_length_error_m": ("thigh_length_error_m", "shank_length_error_m")}
    assert identify_keys.GEOMETRY == ("payload_offset_x_m", "payload_offset_y_m", "thigh_length_error_m",
                                      "shank_length_error_m")


def test_identified_json_is_written_strict_and_read_back_checked(tmp_path):
    """The writer's file is what the reader accepts (a non-finite number as null); a wrong schema is one line."""
    doc = {"schema": identified_io.SCHEMA, "parameters": {
        "payload_kg": {"value": 4.0, "half_width95": 0.5, "identifiable": True},
        "friction": {"value": float("nan"), "identifiable": False}}}
    path = str(tmp_path / "identified.json")
    identified_io.write_identified(path, doc)
    back = config.read_identified(path)
    assert back["parameters"]["friction"]["value"] is None and back["parameters"]["payload_kg"]["value"] == 4.0
    identified_io.write_identified(path, {**doc, "schema": "tecvp-identified/0"})
    with pytest.raises(config.ConfigError) as refusal:
        config.read_identified(path)
    assert str(refusal.value) == (f"perturbations.from: {path}: schema must be 'tecvp-identified/1' (tecvp "
                                  "identify's identified.json)")
