"""The embedded configs: what a command runs when it is given no config file. Each is a raw config (the
mapping a YAML file holds), validated like a file by ``tuning/config.py``.

Where every other default lives (one place each):

- a scenario's (tripod periods, wheeled variant, slope and speed, where the ramp starts, the controllers'
  parameters): ``sim/scenarios.py::default_config(name)``; the numbers of those controller parameters:
  ``control/gains.py::ControlParams``; the named gain sets: ``control/gains.py``;
- a key that a config leaves out: the field defaults of the models in ``tuning/config.py`` (its docstring
  lists every key with its default);
- the shipped experiments: ``configs/*.yaml``, each naming only what differs from those defaults.
"""

from __future__ import annotations

import math

from tecvp_jax.model import robot as robot_lib
from tecvp_jax.sim import perturbation_keys


def default_sweep_config() -> dict:
    """The embedded default of ``tecvp sweep`` with no file, as a raw config.

    A 5 x 5 log grid over stance K and Kk around the ``tuned`` set, one tripod period on flat ground, each gain set
    on the same 4 draws of a small realistic perturbation set (1 ms of latency or none, encoder and IMU noise, up
    to 10 kg of payload, friction 0.5-1), ranked by CVaR (the worse half of the draws) after survival; the paper's
    Table 3 as the reference. It runs on the ``mujoco`` backend, the fast path on CPUs, in one chunk of 104
    rollouts.

    Returns:
      A new raw config mapping (a fresh dict at every call).
    """
    return {
        "name": "default_tripod_grid",
        "backend": "mujoco",
        "scenarios": [{"name": "tripod", "periods": 1}],
        "slopes_deg": [0.0],
        "gain_space": {"base": "tuned", "parameters": [
            {"gain": "K", "low": 5.0, "high": 500.0, "scale": "log"},
            {"gain": "Kk", "low": 1000.0, "high": 100000.0, "scale": "log"},
        ]},
        "sampler": {"type": "grid", "points": 5},
        "batch_size": 104,  # (25 gain sets + the reference) x 4 draws: one chunk
        "objective": {"aggregate": {"method": "cvar", "alpha": 0.5}},
        "perturbations": {
            "samples": 4, "seed": 0,
            "latency_steps": {"low": 0, "high": 1},
            "joint_angle_noise_rad": 5.0e-5, "imu_attitude_noise_rad": 5.0e-4,
            "payload_kg": {"low": 0, "high": 10}, "friction": {"low": 0.5, "high": 1.0},
        },
        "output": "out/sweep",
    }


def default_robustness_config() -> dict:
    """The embedded default of ``tecvp robustness`` (no ``--config``), as a raw config.

    One tripod period under a realistic set of sensors, bus timing, payload, ground and a push, 32 draws, ranked by
    CVaR (alpha 0.2), on the ``mujoco`` backend. A ``--config`` without a ``perturbations:`` section gets this
    one's.

    Returns:
      A new raw config mapping (a fresh dict at every call).
    """
    return {
        "name": "robustness_default",
        "backend": "mujoco",
        "scenarios": [{"name": "tripod", "periods": 1}],
        "batch_size": 64,
        "objective": {"aggregate": {"method": "cvar", "alpha": 0.2}},
        "perturbations": {
            "samples": 32, "seed": 0,
            "latency_steps": {"low": 0, "high": 2},
            "encoder_resolution_rad": 1.0e-4, "joint_angle_noise_rad": 5.0e-5, "joint_rate_noise_rad_s": 0.02,
            "imu_attitude_noise_rad": 1.0e-3, "imu_rate_noise_rad_s": 5.0e-3,
            "torso_position_noise_m": 5.0e-4, "torso_velocity_noise_m_s": 5.0e-3,
            "payload_kg": {"low": 0, "high": 15}, "payload_offset_m": {"low": 0, "high": 0.1},
            "friction": {"low": 0.4, "high": 1.0},
            "push": {"force_n": 100, "duration_s": 0.1, "time_s": {"low": 0.5, "high": 2.0}},
        },
    }


# How a default perturbation range carries over from the paper's robot to another (``scaled_perturbations``): each
# key's ``scales_with`` (``perturbation_keys.KEYS``): masses and forces with its weight, lengths with its size, a
# delay in control periods with the paper robot's period over the robot's (the same delay in ms).
PERTURBATION_SCALING = {name: k.scales_with for name, k in perturbation_keys.KEYS.items() if k.scales_with}


def scaled_perturbations(section: dict, robot) -> dict:
    """A default ``perturbations:`` section (the paper robot's ranges) carried over to ``robot``.

    Masses and forces scale with the robot's ``weight_scale``, lengths with its ``size_scale``, delays counted in
    control periods with the paper robot's period over the robot's (``PERTURBATION_SCALING``): the low end of such
    a count rounds down and the high end up, so the range holds the paper's in ms (0-2 steps of 1 ms are 0-1 steps
    of 2 ms). Every other key is kept as it is.

    Args:
      section: a raw ``perturbations:`` section; not modified.
      robot: a ``model.robot.Robot``, or None.

    Returns:
      The scaled section (a new dict); ``section`` itself for None or a robot of the paper's weight, size and
      control period.
    """
    period = None if robot is None else robot_lib.paper_robot().control_dt_s / robot.control_dt_s
    if robot is None or (robot.weight_scale == 1.0 and robot.size_scale == 1.0 and period == 1.0):
        return section
    factor = {"weight": robot.weight_scale, "size": robot.size_scale, "period": period}

    def scale(value, kind):
        f = factor[kind]
        if kind == "period":
            if isinstance(value, dict):
                return {k: (_whole(v * f, k) if k in ("low", "high") else v) for k, v in value.items()}
            if isinstance(value, list):  # [low, high]
                return [_whole(v * f, end) for v, end in zip(value, ("low", "high"))]
            return _whole(value * f, "high")
        if isinstance(value, dict):
            return {k: (v * f if k in ("low", "high") else v) for k, v in value.items()}
        if isinstance(value, list):
            return [v * f for v in value]
        return value * f

    out = dict(section)
    for key, kind in PERTURBATION_SCALING.items():
        if key.startswith("push."):
            if isinstance(out.get("push"), dict) and key[5:] in out["push"]:
                out["push"] = {**out["push"], key[5:]: scale(out["push"][key[5:]], kind)}
        elif key in out:
            out[key] = scale(out[key], kind)
    return out


def _whole(periods: float, end: str) -> int:
    """A count of control periods rounded to whole ones: down for a range's ``low`` end, up otherwise (to 1e-9)."""
    return int(math.floor(periods + 1e-9) if end == "low" else math.ceil(periods - 1e-9))
