"""Controller gains as pytrees (NamedTuples of arrays), the paper's tables and our named sets.

Gains are data: every controller takes them as an argument, so a batch of gain sets is a pytree with a
leading axis and ``jax.vmap`` runs them all in one compiled program.

The NamedTuples below are the only declaration of the gains' shapes. Everything else derives from them
(``gain_fields``: the pytree's leaves, in ``jax.tree`` order): the flat vectors of ``tuning/gain_space.py``
(that order, the element labels ``K0 ... Kks0`` of results.csv) and the sections and lengths of a gains file
(``store/gains_io.py``). A new gain family is one edit: a field of a NamedTuple here, with its value in the
tables below.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from tecvp_jax.model import robot as robot_lib


class StanceGains(NamedTuple):
    """TeCVP stance phase (eq. 7 and 10)."""

    K: jnp.ndarray  # (4,) sliding-surface coefficients for [x, z, roll, pitch] [1/s]
    Kd: jnp.ndarray  # (2,) impedance damping on the foot velocity error [N s/m]
    Kk: jnp.ndarray  # (2,) impedance stiffness on the integral of the velocity error [N/m]


class SwingGains(NamedTuple):
    """Swing phase (eq. 13)."""

    Kdf: jnp.ndarray  # (2,) damping [N s/m]
    Kkf: jnp.ndarray  # (2,) stiffness [N/m]


class WheeledGains(NamedTuple):
    """Wheeled motion (eq. 17 and 20)."""

    Ks: jnp.ndarray  # (2,) sliding-surface coefficients for [z, pitch] [1/s]
    Kds: jnp.ndarray  # (1,) damping on the knee velocity error [N s/m]
    Kks: jnp.ndarray  # (1,) stiffness on the integral of the knee velocity error [N/m]


class TecvpGains(NamedTuple):
    """The TeCVP controller's gain pytree (Table 3's layout): ``stance``, ``swing`` and ``wheeled`` gains."""
    stance: StanceGains
    swing: SwingGains
    wheeled: WheeledGains


class VmcGains(NamedTuple):
    """Virtual model control baseline (eq. 23); the swing legs use ``SwingGains`` as in TeCVP."""

    Kvmck: jnp.ndarray  # (4,) virtual stiffness for [x, z, roll, pitch] [N/m, N m/rad]
    Kvmcd: jnp.ndarray  # (4,) virtual damping [N s/m, N m s/rad]
    swing: SwingGains


class ControlParams(NamedTuple):
    """Parameters of the controllers that are not gains of the paper's tables (our choices, SI).

    ``wheeled_integral_force_limit_n``: anti-windup bound on the integral term Kks * integral(dV) of the
    wheeled impedance [N] (a limited integrator, the paper's ref. [29]). The active wheel pins the torso
    height, so an unbounded integral would wind up on any height offset and unload the passive wheels.
    ``knee_hold_*``: PD holding the folded knee during one-joint support [N m/rad, N m s/rad].
    ``drive_*``: active-wheel speed loop, torque = gain * (omega_ref - omega) [N m s/rad], with the
    torso x error fed back into omega_ref at ``drive_position_gain`` [1/s].
    ``wheeled_roll_gain``: roll feedback added to the wheeled torso twist [1/s] (0 = the paper's eq. 15-17,
    which leave roll free; see ``controllers.wheeled_leg_torques``).
    ``wheel_press_m``: the wheeled height reference sits this far below the active wheel's contact height,
    so the torso leans on the active wheel [m].
    """

    wheeled_integral_force_limit_n: float = 30.0
    knee_hold_stiffness: float = 400.0
    knee_hold_damping: float = 10.0
    drive_gain: float = 10.0  # k dt / I_wheel = 0.8 < 2: stable on a slipping wheel (controllers.drive_torque)
    drive_position_gain: float = 10.0  # with drive_gain 10: x tracked as well as by the first (30, 2), see drive_torque
    wheel_press_m: float = 0.001
    wheeled_roll_gain: float = 300.0


def default_params(robot=None) -> ControlParams:
    """``ControlParams()`` for a robot.

    Forces scale with its weight, torques per radian with weight x size, the drive loop's gain with the robot's
    own wheel inertia over its control period (``Robot.active_wheel_inertia_kg_m2``, ``Robot.control_dt_s``): the
    discrete loop's gain k dt / I on a free wheel stays the paper robot's 0.8, below 2
    (``controllers.drive_torque``); the wheel press scales with its size; gains in 1/s do not scale
    (``Robot.weight_scale``, ``Robot.size_scale``).

    Args:
      robot: a ``model.robot.Robot``, or None for the paper's (whose values the defaults are).

    Returns:
      The ``ControlParams``.
    """
    p = ControlParams()
    if robot is None:
        return p
    w, s = robot.weight_scale, robot.size_scale
    paper = robot_lib.paper_robot()
    loop = (robot.active_wheel_inertia_kg_m2 / paper.active_wheel_inertia_kg_m2) * (paper.control_dt_s /
                                                                                    robot.control_dt_s)
    return p._replace(wheeled_integral_force_limit_n=p.wheeled_integral_force_limit_n * w,
                      knee_hold_stiffness=p.knee_hold_stiffness * (w * s),
                      knee_hold_damping=p.knee_hold_damping * (w * s),
                      drive_gain=p.drive_gain * loop,
                      wheel_press_m=p.wheel_press_m * s)


# How each gain vector scales from the paper's robot to another: "1" (a rate, 1/s: unchanged), "w" (a force per
# metre or per m/s: x weight), "wll" (a torque per radian or per rad/s: x weight x size^2); one entry per element.
GAIN_SCALING = {
    "tecvp": {"K": "1", "Kd": "w", "Kk": "w", "Kdf": "w", "Kkf": "w", "Ks": "1", "Kds": "w", "Kks": "w"},
    "vmc": {"Kvmck": ("w", "w", "wll", "wll"), "Kvmcd": ("w", "w", "wll", "wll"), "Kdf": "w", "Kkf": "w"},
}


# The SI unit of each gain vector as a name suffix (a ROS 2 parameter's name carries it, store/gains_export.py):
# one for the whole vector, or one per element where its elements differ (VMC's [x, z, roll, pitch]).
GAIN_UNITS = {
    "tecvp": {"K": "per_s", "Kd": "n_s_per_m", "Kk": "n_per_m", "Kdf": "n_s_per_m", "Kkf": "n_per_m",
              "Ks": "per_s", "Kds": "n_s_per_m", "Kks": "n_per_m"},
    "vmc": {"Kvmck": ("n_per_m", "n_per_m", "n_m_per_rad", "n_m_per_rad"),
            "Kvmcd": ("n_s_per_m", "n_s_per_m", "n_m_s_per_rad", "n_m_s_per_rad"), "Kdf": "n_s_per_m",
            "Kkf": "n_per_m"},
}
UNIT_TEXT = {"per_s": "1/s", "n_s_per_m": "N s/m", "n_per_m": "N/m", "n_m_per_rad": "N m/rad",
             "n_m_s_per_rad": "N m s/rad"}


def scaled_gains(gains, robot):
    """A named gain set of the paper's robot carried over to ``robot`` by ``GAIN_SCALING`` (the same closed-loop
    rates for a robot of another weight and size).

    Args:
      gains: an unbatched ``TecvpGains`` or ``VmcGains`` of the paper's robot.
      robot: the ``model.robot.Robot``, or None.

    Returns:
      The pytree of the same kind with every element scaled (float32); ``gains`` itself for None or a robot of
      weight and size scale 1.

    Raises:
      TypeError: ``gains`` is not a gain pytree (``controller_of``).
    """
    if robot is None or (robot.weight_scale == 1.0 and robot.size_scale == 1.0):
        return gains
    controller = controller_of(gains)
    factor = {"1": 1.0, "w": robot.weight_scale, "wll": robot.weight_scale * robot.size_scale ** 2}
    leaves = []
    for field, leaf in zip(gain_fields(controller), jax.tree.leaves(gains)):
        kinds = GAIN_SCALING[controller][field.name]
        kinds = (kinds,) * field.length if isinstance(kinds, str) else kinds
        leaves.append(gain_vector([float(v) * factor[k] for v, k in zip(leaf.tolist(), kinds)]))
    return gains_from_leaves(controller, leaves)


def gain_vector(values):
    """One gain vector as the controllers take it: ``values`` as a float32 array."""
    return jnp.asarray(values, dtype=jnp.float32)


def table3_gains() -> TecvpGains:
    """The paper's Table 3 (TeCVP), as printed."""
    return TecvpGains(
        stance=StanceGains(K=gain_vector([1000.0] * 4), Kd=gain_vector([10.0] * 2), Kk=gain_vector([200.0] * 2)),
        swing=SwingGains(Kdf=gain_vector([100.0] * 2), Kkf=gain_vector([3000.0] * 2)),
        wheeled=WheeledGains(Ks=gain_vector([1000.0] * 2), Kds=gain_vector([10.0]), Kks=gain_vector([200.0])),
    )


def table4_gains() -> VmcGains:
    """The paper's Table 4 (VMC); swing legs use Table 3's swing gains."""
    return VmcGains(Kvmck=gain_vector([10000.0] * 4), Kvmcd=gain_vector([100.0] * 4), swing=table3_gains().swing)


def tuned_gains() -> TecvpGains:
    """Our stance gains for the 57.8 kg model, with Table 3's swing and wheeled gains.

    Table 3's stance gains make the torso height loop unstable on this robot: with n stance legs the loop
    is m s^3 + n Kd s^2 + n (Kd K + Kk) s + n Kk K, stable only if n Kd (Kd K + Kk) > m Kk K, which for
    Table 3 (K = 1000, Kd = 10, Kk = 200) needs m < 1.5 kg (n = 3). In words: the inner velocity loop
    (bandwidth n Kd / m = 0.5 rad/s) is far slower than the outer sliding surface (K = 1000 1/s). We invert
    the cascade: a stiff inner velocity loop (Kd = 2000 N s/m, n Kd / m ~ 100 rad/s, Kk / Kd = 10 rad/s)
    under a slower outer loop (K = 25 1/s). Table 3's wheeled gains work as printed once the wheeled
    integral is bounded (``ControlParams.wheeled_integral_force_limit_n``).
    """
    table = table3_gains()
    return table._replace(stance=StanceGains(K=gain_vector([25.0] * 4), Kd=gain_vector([2000.0] * 2), Kk=gain_vector([20000.0] * 2)))


TECVP_GAIN_SETS = {"table3": table3_gains, "tuned": tuned_gains}
DEFAULT_TECVP_GAINS = "tuned"
DEFAULT_VMC_GAINS = "table4"
VMC_GAIN_SETS = {"table4": table4_gains}


def named_gain_set(controller: str, name: str | None = None, robot=None):
    """A named gain set of one controller.

    Args:
      controller: "tecvp", or "vmc" (any other value reads as "vmc").
      name: a key of ``TECVP_GAIN_SETS`` or ``VMC_GAIN_SETS``; None: the controller's default
        (``DEFAULT_TECVP_GAINS``, ``DEFAULT_VMC_GAINS``).
      robot: a ``model.robot.Robot`` to scale the set to (``scaled_gains``), or None for the paper's.

    Returns:
      (the gain pytree, the set's name).

    Raises:
      ValueError: ``name`` is not a set of ``controller``.
    """
    sets, default = (TECVP_GAIN_SETS, DEFAULT_TECVP_GAINS) if controller == "tecvp" else (VMC_GAIN_SETS,
                                                                                         DEFAULT_VMC_GAINS)
    name = default if name is None else name
    if name not in sets:
        raise ValueError(f"unknown {controller} gain set {name!r}; allowed: {', '.join(sorted(sets))}")
    return scaled_gains(sets[name](), robot), name


class GainField(NamedTuple):
    """One vector of a controller's gain pytree."""

    section: str  # its gains-file section: the sub-tuple it sits in ("stance", ...), or the controller's name
    name: str  # unique among the controller's fields: "K", "Kd", ...
    length: int  # number of elements


GAIN_TEMPLATES = {"tecvp": table3_gains, "vmc": table4_gains}  # each controller's pytree, with its shapes


@functools.cache
def gain_fields(controller: str) -> tuple[GainField, ...]:
    """The vectors of a controller's gain pytree.

    Args:
      controller: "tecvp" or "vmc".

    Returns:
      One ``GainField`` per leaf, in the pytree's leaf order (``jax.tree.leaves``).

    Raises:
      KeyError: ``controller`` is neither.
    """
    leaves = jax.tree_util.tree_flatten_with_path(GAIN_TEMPLATES[controller]())[0]
    return tuple(GainField(path[0].name if len(path) > 1 else controller, path[-1].name, int(leaf.shape[0]))
                 for path, leaf in leaves)


@functools.cache
def _structure(controller: str):
    return jax.tree.structure(GAIN_TEMPLATES[controller]())


def gains_from_leaves(controller: str, leaves):
    """A controller's gain pytree from its vectors.

    Args:
      controller: "tecvp" or "vmc".
      leaves: the vectors in ``gain_fields`` order (arrays of any kind, traced ones too; batched ones give a
        batched pytree).

    Returns:
      The ``TecvpGains`` or ``VmcGains``.
    """
    return jax.tree.unflatten(_structure(controller), list(leaves))


def controller_of(gains) -> str:
    """The controller whose gain pytree ``gains`` is.

    Args:
      gains: a gain pytree.

    Returns:
      "tecvp" or "vmc".

    Raises:
      TypeError: ``gains`` is neither a ``TecvpGains`` nor a ``VmcGains``.
    """
    for controller, template in GAIN_TEMPLATES.items():
        if isinstance(gains, type(template())):
            return controller
    raise TypeError(f"not a gain pytree: {type(gains).__name__}")
