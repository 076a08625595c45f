"""The paper's three simulations (Section 5) as scenarios: a plan, a terrain and a horizon.

- ``tripod``: N tripod-gait periods on flat ground (Fig. 9-10).
- ``switching``: 6 s, leg-to-wheel (0-3 s) then wheel-to-leg (3-6 s) on flat ground (Fig. 11-13).
- ``wheeled_slope``: wheeled driving from flat ground onto a slope (Fig. 14-19); variants ``all`` (every
  wheel meets the slope), ``one_side`` (the left knee wheels only), ``one_side_active`` (left knee wheels and
  the active wheel). The ramp starts where the front knee wheels reach it at 1.4 s, as in the paper; at
  0.6 m/s the active wheel reaches it at 2.2 s and the rear wheels at 3.07 s, and the run ends at 3.3 s.
  Known limit: on a 10 degree slope under one side only, the front-left knee runs out of travel (about
  0.18 m above its nominal height) near 3.4 s, and then a knee wheel lifts.

The cost of one rollout is bounded here, once, for every caller (``tecvp simulate``'s ``--periods`` and
``--duration-s``, a config's ``scenarios:`` entries): at most ``MAX_HORIZON_S`` of simulated time
(``max_periods``: the tripod periods that fit), and at least one control step (``horizon_refusal``).
"""

from __future__ import annotations

from typing import NamedTuple

from tecvp_jax._fields import number_text, value_text
from tecvp_jax.control import planners
from tecvp_jax.control.gains import ControlParams, default_params
from tecvp_jax.model import robot as robot_lib
from tecvp_jax.model import terrain as terrain_lib
from tecvp_jax.model.robot import Robot, resolve
from tecvp_jax.sim import rollout

SCENARIOS = ("tripod", "switching", "wheeled_slope")
MAX_HORIZON_S = 600.0  # the most simulated time of one rollout [s]: bounds the cost of a request
CONTROLLERS = ("tecvp", "vmc")
WHEELED_VARIANTS = ("all", "one_side", "one_side_active")


class ScenarioDefaults(NamedTuple):
    """What a scenario takes when nothing says otherwise: the one place for its defaults (as MuJoCo
    Playground keeps one ``default_config()`` per task). ``make_scenario`` and ``tecvp simulate`` read it, and
    so does a config's ``scenarios:`` entry (``tuning/config.py``); fields that do not apply are ``None``."""

    periods: int | None  # tripod: gait periods of make_scenario and `tecvp simulate` (2 s each)
    config_periods: int | None  # tripod: gait periods of a config's scenario entry (sweeps, tunes)
    variant: str | None  # wheeled_slope: which wheels meet the slope (WHEELED_VARIANTS)
    slope_deg: float | None  # wheeled_slope: the ramp's slope of make_scenario and `tecvp simulate` [deg]
    speed_m_s: float | None  # wheeled_slope: the driving speed of the plan [m/s]
    front_wheel_on_slope_s: float | None  # wheeled_slope: when the front knee wheels reach the ramp [s]
    ramp_start_x_m: float | None  # flat scenarios: the (unused) ramps start this far ahead, out of reach [m]
    params: ControlParams  # the controllers' parameters that are not gains (their values: control/gains.py)


WHEELED_SPEED_M_S = 0.6  # the paper robot's driving speed (Section 5.3); another robot's: x Robot.size_scale


def default_config(name: str, robot: Robot | None = None) -> ScenarioDefaults:
    """The defaults of one scenario.

    Args:
      name: one of ``SCENARIOS``.
      robot: the robot (default: the paper's); another robot's controller parameters and driving speed scale
        with its weight and size (``gains.default_params``, ``WHEELED_SPEED_M_S`` x ``Robot.size_scale``).

    Returns:
      The scenario's ``ScenarioDefaults``.

    Raises:
      ValueError: ``name`` is not a scenario (``scenario: unknown value ...``).
    """
    check_name("scenario", name, SCENARIOS)
    params = default_params(robot)
    flat = dict(variant=None, slope_deg=None, speed_m_s=None, front_wheel_on_slope_s=None, ramp_start_x_m=100.0,
                params=params)
    if name == "tripod":
        return ScenarioDefaults(periods=2, config_periods=1, **flat)
    if name == "switching":
        return ScenarioDefaults(periods=None, config_periods=None, **flat)
    speed = WHEELED_SPEED_M_S if robot is None else WHEELED_SPEED_M_S * robot.size_scale
    return ScenarioDefaults(periods=None, config_periods=None, variant="all", slope_deg=10.0, speed_m_s=speed,
                            front_wheel_on_slope_s=1.4, ramp_start_x_m=None, params=params)


class Scenario(NamedTuple):
    """One scenario as ``make_scenario`` builds it.

    Attributes:
      name: one of ``SCENARIOS``.
      setup: the closed loop's ``rollout.Setup``.
      terrain: its (unbatched) ``Terrain``.
      duration_s: the rollout's horizon [s].
    """
    name: str
    setup: rollout.Setup
    terrain: terrain_lib.Terrain
    duration_s: float


def ramp_start_for_wheeled(speed=None, accelerate_s=0.5, front_on_slope_s=None, robot: Robot | None = None):
    """Where the wheeled scenario's ramp starts.

    Args:
      speed: the driving speed [m/s] (default: the wheeled scenario's, ``default_config``).
      accelerate_s: the plan's acceleration from rest [s].
      front_on_slope_s: when the front knee wheels reach the ramp [s] (default: the wheeled scenario's).
      robot: the robot (default: the paper's): where its front knee wheels are (``Robot.knee_wheel_x_m``).

    Returns:
      The ramp start x [m].
    """
    defaults = default_config("wheeled_slope", robot)
    speed = defaults.speed_m_s if speed is None else speed
    front_on_slope_s = defaults.front_wheel_on_slope_s if front_on_slope_s is None else front_on_slope_s
    torso_x = speed * accelerate_s / 2 + speed * (front_on_slope_s - accelerate_s)
    return torso_x + resolve(robot).knee_wheel_x_m


def check_name(field, value, allowed):
    """Refuse a value that is not one of ``allowed``.

    Args:
      field: the option's name, for the message.
      value: the value given.
      allowed: the names allowed.

    Raises:
      ValueError: ``value`` is not in ``allowed`` (``field: unknown value ...; allowed: ...``).
    """
    if value not in allowed:
        raise ValueError(f"{field}: unknown value {value!r}; allowed: {', '.join(allowed)}")


def max_periods(robot: Robot | None = None) -> int:
    """The most tripod gait periods of ``robot`` (default: the paper's) whose plan fits in ``MAX_HORIZON_S``."""
    one, two = plan_length_s("tripod", 1, robot), plan_length_s("tripod", 2, robot)
    return int((MAX_HORIZON_S - one) // (two - one)) + 1


def periods_refusal(periods, robot: Robot | None = None) -> str | None:
    """Check a tripod's number of gait periods.

    Args:
      periods: what the user asked for (an integer from 1 to ``max_periods(robot)``).
      robot: the robot (default: the paper's).

    Returns:
      None when it is allowed, else the refusal that follows ``periods: ``, naming the limit.
    """
    try:
        whole = not isinstance(periods, bool) and int(periods) == periods
    except (TypeError, ValueError, OverflowError):  # a string, NaN, infinity
        whole = False
    if not whole or periods < 1:
        return f"{number_text(periods) if whole else value_text(periods)} must be a positive integer"
    most = max_periods(robot)
    if periods > most:
        return (f"must be at most {most} (at most {MAX_HORIZON_S:g} s of simulated time per rollout), "
                f"got {number_text(int(periods))}")
    return None


def horizon_refusal(duration_s: float, plan_s: float, control_dt_s: float) -> str | None:
    """Check a rollout's horizon.

    Args:
      duration_s: the horizon asked for [s].
      plan_s: the plan's length, itself at most ``MAX_HORIZON_S`` [s].
      control_dt_s: the robot's control period [s].

    Returns:
      None when ``control_dt_s <= duration_s <= plan_s``, else the refusal that follows ``duration_s: ``.
    """
    if not 0.0 < duration_s <= plan_s + 1e-9:  # also refuses NaN
        return f"{number_text(duration_s)} must be in (0, {plan_s:g}] s"
    if duration_s < control_dt_s:
        return (f"must be at least one control step ({control_dt_s:g} s) and at most {plan_s:g} s, "
                f"got {number_text(duration_s)}")
    return None


def plan_length_s(name: str, periods: int | None = None, robot: Robot | None = None) -> float:
    """The length of a scenario's plan, its default horizon.

    Args:
      name: one of ``SCENARIOS``.
      periods: a tripod's gait periods (default: its ``default_config``'s); not checked here (``periods_refusal``
        bounds it by ``max_periods``).
      robot: the robot (default: the paper's).

    Returns:
      The plan's length [s].

    Raises:
      ValueError: ``name`` is not a scenario.
    """
    defaults = default_config(name, robot)
    if name == "tripod":
        return planners.tripod_plan(1.0, periods=int(defaults.periods if periods is None else periods),
                                    robot=robot).total_time
    if name == "switching":
        return planners.switching_plan(1.0, defaults.params.wheel_press_m, robot=robot).total_time
    return planners.wheeled_plan(speed=defaults.speed_m_s, press_m=defaults.params.wheel_press_m,
                                 robot=robot).total_time


def scenario_plan(name: str, weight_n: float, variant: str | None = None, slope_deg: float | None = None,
                  periods: int | None = None, params: ControlParams | None = None, robot: Robot | None = None):
    """The plan and terrain of the scenario ``name`` (``make_scenario`` without the model and the rollout).

    Args:
      name: one of ``SCENARIOS``.
      weight_n: the robot's weight [N], shared by the plan's stance legs.
      variant, slope_deg, periods, params: as ``make_scenario`` takes them (``None``: the defaults).
      robot: the robot (default: the paper's).

    Returns:
      ``(plan, terrain, follow_terrain)``: the ``planners.Plan``, the unbatched ``Terrain`` and whether the
      references follow it.

    Raises:
      ValueError: an option is refused, in one line ``field: why``.
      postures.PoseError: a pose of the plan does not fit the robot (one line naming the robot-file key).
    """
    check_name("scenario", name, SCENARIOS)
    defaults = default_config(name, robot)
    params = defaults.params if params is None else params
    if name == "tripod":
        periods = defaults.periods if periods is None else periods
        refusal = periods_refusal(periods, robot)
        if refusal is not None:
            raise ValueError(f"periods: {refusal}")
        return (planners.tripod_plan(weight_n, periods=int(periods), robot=robot),
                terrain_lib.make_terrain("flat", 0.0, defaults.ramp_start_x_m), False)
    if name == "switching":
        return (planners.switching_plan(weight_n, params.wheel_press_m, robot=robot),
                terrain_lib.make_terrain("flat", 0.0, defaults.ramp_start_x_m), False)
    variant = defaults.variant if variant is None else variant
    slope_deg = defaults.slope_deg if slope_deg is None else slope_deg
    check_name("variant", variant, WHEELED_VARIANTS)
    plan = planners.wheeled_plan(speed=defaults.speed_m_s, press_m=params.wheel_press_m, robot=robot)
    return plan, terrain_lib.make_terrain(variant, slope_deg, ramp_start_for_wheeled(robot=robot)), True


def make_scenario(name: str, controller: str = "tecvp", variant: str | None = None, slope_deg: float | None = None,
                  periods: int | None = None, params: ControlParams | None = None, mj_model=None,
                  duration_s: float | None = None, robot: Robot | None = None) -> Scenario:
    """Build the scenario ``name`` of ``robot``, refusing its options before any rollout is built.

    Every option left ``None`` takes its ``default_config(name, robot)`` value; the options of another scenario
    (``variant``, ``slope_deg``, ``periods``) are ignored.

    Args:
      name: one of ``SCENARIOS``.
      controller: one of ``CONTROLLERS``.
      variant: wheeled_slope: which wheels meet the slope, one of ``WHEELED_VARIANTS``.
      slope_deg: wheeled_slope: the ramp's slope [deg].
      periods: tripod: gait periods, 1 to ``max_periods(robot)``.
      params: the controllers' ``ControlParams``.
      mj_model: the C MjModel the scenario is built on (default: ``robot``'s; when given, it must be ``robot``'s).
      duration_s: the horizon [s], at least one control step and at most the plan's length (default: the whole
        plan).
      robot: the robot (default: the paper's).

    Returns:
      The ``Scenario``.

    Raises:
      ValueError: an option is refused, in one line ``field: why`` (field ``scenario``, ``controller``,
        ``variant``, ``slope_deg``, ``periods`` or ``duration_s``).
    """
    check_name("scenario", name, SCENARIOS)
    check_name("controller", controller, CONTROLLERS)
    defaults = default_config(name, robot)
    params = defaults.params if params is None else params
    mj_model = robot_lib.load_mj_model(robot) if mj_model is None else mj_model
    index = robot_lib.model_index(mj_model)
    plan, terrain, follow = scenario_plan(name, index.total_mass * robot_lib.GRAVITY, variant, slope_deg, periods,
                                          params, robot)
    ramps = tuple(bool(e > 0.5) for e in terrain.enabled.tolist())  # flat scenarios carry no ramp contacts
    setup = rollout.Setup(plan=plan, index=index, controller=controller, params=params,
                          press_m=params.wheel_press_m, follow_terrain=follow, ramp_contacts=ramps,
                          robot=resolve(robot))
    duration = plan.total_time if duration_s is None else float(duration_s)
    refusal = horizon_refusal(duration, plan.total_time, resolve(robot).control_dt_s)
    if refusal is not None:
        raise ValueError(f"duration_s: {refusal}")
    return Scenario(name=name, setup=setup, terrain=terrain, duration_s=duration)
