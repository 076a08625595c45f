"""The paper's three simulations (Section 5) as scenarios: a plan, a terrain and a horizon.

- ``tripod``: N tripod-gait periods on flat ground (Fig. 9-10).
- ``switching``: 6 s, leg-to-wheel (0-3 s) then wheel-to-leg (3-6 s) on flat ground (Fig. 11-13).
- ``wheeled_slope``: wheeled driving from flat ground onto a slope (Fig. 14-19); variants ``all`` (every
  wheel meets the slope), ``one_side`` (the left knee wheels only), ``one_side_active`` (left knee wheels and
  the active wheel). The ramp starts where the front knee wheels reach it at 1.4 s, as in the paper; at
  0.6 m/s the active wheel reaches it at 2.2 s and the rear wheels at 3.07 s, and the run ends at 3.3 s.
  Known limit: on a 10 degree slope under one side only, the front-left knee runs out of travel (about
  0.18 m above its nominal height) near 3.4 s, and then a knee wheel lifts.
"""

from __future__ import annotations

from typing import NamedTuple

from tecvp_jax.control import planners
from tecvp_jax.control.gains import ControlParams
from tecvp_jax.model import robot
from tecvp_jax.model import terrain as terrain_lib
from tecvp_jax.sim import rollout

SCENARIOS = ("tripod", "switching", "wheeled_slope")
CONTROLLERS = ("tecvp", "vmc")
WHEELED_VARIANTS = ("all", "one_side", "one_side_active")
FLAT_RAMP_START_X = 100.0
WHEELED_SPEED = 0.6  # m/s
FRONT_WHEEL_ON_SLOPE_S = 1.4
DEFAULT_SLOPE_DEG = 10.0


class Scenario(NamedTuple):
    name: str
    setup: rollout.Setup
    terrain: terrain_lib.Terrain
    duration_s: float


def ramp_start_for_wheeled(speed=WHEELED_SPEED, accelerate_s=0.5, front_on_slope_s=FRONT_WHEEL_ON_SLOPE_S):
    """Ramp start x [m] so the front knee wheels reach it at ``front_on_slope_s``."""
    torso_x = speed * accelerate_s / 2 + speed * (front_on_slope_s - accelerate_s)
    return torso_x + planners.KNEE_WHEEL_X


def check_name(field, value, allowed):
    if value not in allowed:
        raise ValueError(f"{field}: unknown value {value!r}; allowed: {', '.join(allowed)}")


def plan_length_s(name: str, periods: int = 2) -> float:
    """Length [s] of the scenario's plan (its default horizon)."""
    check_name("scenario", name, SCENARIOS)
    if name == "tripod":
        return planners.tripod_plan(1.0, periods=int(periods)).total_time
    if name == "switching":
        return planners.switching_plan(1.0, ControlParams().wheel_press_m).total_time
    return planners.wheeled_plan(speed=WHEELED_SPEED, press_m=ControlParams().wheel_press_m).total_time


def make_scenario(name: str, controller: str = "tecvp", variant: str = "all", slope_deg: float = DEFAULT_SLOPE_DEG,
                  periods: int = 2, params: ControlParams | None = None, mj_model=None,
                  duration_s: float | None = None) -> Scenario:
    """The scenario ``name``; ``duration_s`` cuts its horizon short (default: the whole plan)."""
    check_name("scenario", name, SCENARIOS)
    check_name("controller", controller, CONTROLLERS)
    params = ControlParams() if params is None else params
    mj_model = robot.load_mj_model() if mj_model is None else mj_model
    index = robot.model_index(mj_model)
    weight = index.total_mass * robot.GRAVITY
    if name == "tripod":
        if int(periods) != periods or periods < 1:
            raise ValueError(f"periods: {periods} must be a positive integer")
        plan = planners.tripod_plan(weight, periods=int(periods))
        terrain = terrain_lib.make_terrain("flat", 0.0, FLAT_RAMP_START_X)
        follow = False
        ramps = (False, False, False)
    elif name == "switching":
        plan = planners.switching_plan(weight, params.wheel_press_m)
        terrain = terrain_lib.make_terrain("flat", 0.0, FLAT_RAMP_START_X)
        follow = False
        ramps = (False, False, False)
    else:
        check_name("variant", variant, WHEELED_VARIANTS)
        plan = planners.wheeled_plan(speed=WHEELED_SPEED, press_m=params.wheel_press_m)
        terrain = terrain_lib.make_terrain(variant, slope_deg, ramp_start_for_wheeled())
        follow = True
        ramps = tuple(bool(e) for e in terrain_lib.VARIANTS[variant])
    setup = rollout.Setup(plan=plan, index=index, controller=controller, params=params,
                          press_m=params.wheel_press_m, follow_terrain=follow, ramp_contacts=ramps)
    duration = plan.total_time if duration_s is None else float(duration_s)
    if not 0.0 < duration <= plan.total_time + 1e-9:
        raise ValueError(f"duration_s: {duration_s} must be in (0, {plan.total_time:g}] s")
    return Scenario(name=name, setup=setup, terrain=terrain, duration_s=duration)
