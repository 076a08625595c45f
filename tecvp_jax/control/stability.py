"""Analytic stability margin of TeCVP's stance height loop (derivation: ``docs/stability.md``).

With n stance legs carrying a torso of mass m, the vertical loop of eq. 7-11 linearised about a standing
pose is

    m s^3 + n Kd s^2 + n (Kd K + Kk) s + n Kk K = 0

(z components of the stance gains: K [1/s], Kd [N s/m], Kk [N/m]). Routh-Hurwitz: all coefficients are
positive, so the loop is stable exactly when n Kd (Kd K + Kk) > m Kk K. The Routh margin is the ratio of the
two sides: above 1 stable, below 1 unstable, and its size says how far the gains sit from the boundary.
"""

from __future__ import annotations

import numpy as np

from tecvp_jax.control import gains

TRIPOD_LEGS = 3
STANDING_LEGS = 6


def routh_margin(K_z, Kd_z, Kk_z, mass_kg: float, stance_legs: int):
    """The Routh margin n Kd (Kd K + Kk) / (m Kk K) of the linearised height loop (above 1: stable).

    Args:
      K_z: the stance sliding-surface coefficient's z component [1/s].
      Kd_z: the stance damping's z component [N s/m].
      Kk_z: the stance stiffness's z component [N/m].
      mass_kg: the mass m the stance legs carry [kg].
      stance_legs: the number n of stance legs.

    Returns:
      The margin, float64 (numpy; the gains broadcast).
    """
    K_z, Kd_z, Kk_z = (np.asarray(x, np.float64) for x in (K_z, Kd_z, Kk_z))
    return stance_legs * Kd_z * (Kd_z * K_z + Kk_z) / (mass_kg * Kk_z * K_z)


def routh_margins(stance, mass_kg: float) -> dict:
    """The Routh margins of a stance gain set with 3 and with 6 legs in stance.

    Args:
      stance: a ``StanceGains`` (or any object with K, Kd, Kk vectors, batched or not: K[..., 1], Kd[..., 1],
        Kk[..., 1] are the z components).
      mass_kg: the mass the stance legs carry [kg].

    Returns:
      ``{"routh_margin_tripod": ..., "routh_margin_standing": ...}``, float64 of the gains' batch shape.
    """
    k, kd, kk = (np.asarray(x, np.float64)[..., 1] for x in (stance.K, stance.Kd, stance.Kk))
    return {"routh_margin_tripod": routh_margin(k, kd, kk, mass_kg, TRIPOD_LEGS),
            "routh_margin_standing": routh_margin(k, kd, kk, mass_kg, STANDING_LEGS)}


def loop_gain(omega_rad_s, K_z, Kd_z, Kk_z, mass_kg: float, stance_legs: int):
    """Open-loop gain L(j omega) of the height loop above: L(s) = n (Kd s^2 + (Kd K + Kk) s + Kk K) / (m s^3).

    Args:
      omega_rad_s: angular frequencies [rad/s], any shape.
      K_z: [1/s].
      Kd_z: [N s/m].
      Kk_z: [N/m].
      mass_kg: the mass the stance legs carry [kg].
      stance_legs: the number of stance legs.

    Returns:
      complex128 of ``omega_rad_s``'s shape.
    """
    s = 1j * np.asarray(omega_rad_s, np.float64)
    return stance_legs * (Kd_z * s ** 2 + (Kd_z * K_z + Kk_z) * s + Kk_z * K_z) / (mass_kg * s ** 3)


def delay_margin_s(K_z, Kd_z, Kk_z, mass_kg: float, stance_legs: int) -> float:
    """The largest pure delay of the torques that keeps the linearised height loop stable.

    The smallest phase margin / crossover frequency over the gain crossovers of ``loop_gain`` (on a log grid of
    1e-2 to 1e7 rad/s). Continuous time: a 1 kHz controller with a zero-order hold adds about half a step of delay
    to this.

    Args:
      K_z: [1/s].
      Kd_z: [N s/m].
      Kk_z: [N/m].
      mass_kg: the mass the stance legs carry [kg].
      stance_legs: the number of stance legs.

    Returns:
      The delay margin [s] (scalar gains): 0.0 if unstable already (``routh_margin`` <= 1), inf without a gain
      crossover on the grid.
    """
    if routh_margin(K_z, Kd_z, Kk_z, mass_kg, stance_legs) <= 1.0:
        return 0.0
    omega = np.logspace(-2, 7, 20000)
    magnitude = np.abs(loop_gain(omega, K_z, Kd_z, Kk_z, mass_kg, stance_legs))
    crossings = np.flatnonzero(np.diff(np.sign(magnitude - 1.0)))
    margins = []
    log_m, log_w = np.log(magnitude), np.log(omega)
    for i in crossings:  # log-linear interpolation of |L| = 1 between the two grid points
        t = -log_m[i] / (log_m[i + 1] - log_m[i])
        w = np.exp(log_w[i] + t * (log_w[i + 1] - log_w[i]))
        phase_margin = np.mod(np.pi + np.angle(loop_gain(w, K_z, Kd_z, Kk_z, mass_kg, stance_legs)), 2 * np.pi)
        margins.append(phase_margin / w)
    return float(min(margins)) if margins else float("inf")


def growth_rate_1_s(K_z, Kd_z, Kk_z, mass_kg: float, stance_legs: int) -> float:
    """The largest real part of the height loop's characteristic roots.

    Args:
      K_z: [1/s].
      Kd_z: [N s/m].
      Kk_z: [N/m].
      mass_kg: the mass the stance legs carry [kg].
      stance_legs: the number of stance legs.

    Returns:
      The rate [1/s] (scalar gains): negative when stable; when unstable, how fast a deviation grows (e-fold time
      1 / rate).
    """
    roots = np.roots([mass_kg, stance_legs * Kd_z, stance_legs * (Kd_z * K_z + Kk_z), stance_legs * Kk_z * K_z])
    return float(np.max(roots.real))


def tuned_margins_on(robot, mass_kg: float) -> dict:
    """The Routh margins of the tuned stance gains carried over to another robot (``gains.scaled_gains``).

    Args:
      robot: a ``model.robot.Robot``.
      mass_kg: the mass its stance legs carry (its total mass) [kg].

    Returns:
      ``routh_margins`` of the paper robot's ``tuned`` set scaled to ``robot``: above 1 is stable.
    """
    return routh_margins(gains.named_gain_set("tecvp", "tuned", robot)[0].stance, mass_kg)
