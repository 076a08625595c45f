"""Operation counts of the controllers, read off their jaxprs, beside the paper's Tables 1 and 2 (Section 4.2).

``count_operations(fn, *args)`` traces ``fn`` with ``jax.make_jaxpr`` and walks the jaxpr, descending into
sub-jaxprs (``jit``/``pjit``, ``closed_call``, ``custom_jvp_call``, ``custom_vjp_call``, ``cond`` branches, and
``scan`` bodies times their length; a ``while`` body is counted once and flagged, its trip count being
unknown). What is counted, on floating-point values only (integer index arithmetic goes to ``other``):

- ``multiplications``: ``mul`` per output element; ``square`` 1 and ``integer_pow`` x^p the multiplications
  of binary exponentiation (p = 2: 1, p = 3: 2) per output element; ``dot_general`` M N K (output elements
  times contraction size); ``lu`` and ``triangular_solve`` as below.
- ``additions``: ``add``, ``sub``, ``add_any`` per output element; ``reduce_sum`` (n - 1) per output element
  (input minus output elements); ``dot_general`` M N (K - 1). ``neg`` is not an addition (it goes to other).
- ``lu`` (LAPACK getrf, n x n, partial pivoting): textbook Doolittle elimination, sum_{j=1}^{n-1} j^2
  multiplications and as many additions, n (n - 1) / 2 divisions (``other['div']``); pivot search and row
  swaps are not counted. ``triangular_solve`` (n x n, k right-hand sides): k n (n - 1) / 2 multiplications
  and additions, k n divisions unless the diagonal is unit.
- ``other``: every other primitive with the number of output elements it produced (``div``, ``sin``,
  ``cos``, ``neg``, ``select_n``, data movement such as ``slice``, ``stack``, ``concatenate``, ...); integer and
  boolean arithmetic under ``<name>[int]``.

The counts are of what the traced code executes, zeros included: a product with a constant 0 entry (the
y rows of planar vectors, for example) counts like any other.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.extend import core as jax_core

from tecvp_jax.control import controllers as ctl
from tecvp_jax.control import gains as gains_lib
from tecvp_jax.control import planners
from tecvp_jax.model import kinematics, robot
from tecvp_jax.model import robot as _robot_mod

PAPER_LENGTHS = _robot_mod.paper_robot().lengths_m  # (l0, l1, l2) of the paper robot [m]

_ADDITIONS = {"add", "sub", "add_any"}
_MULTIPLICATIONS = {"mul"}
# others that do arithmetic (the rest of ``other`` is data movement, comparisons and selection)
ARITHMETIC_OTHER = ("div", "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sqrt", "rsqrt", "exp", "log",
                    "tanh", "logistic", "pow", "abs", "sign", "max", "min", "neg", "clamp")


class OpCount(NamedTuple):
    """Operation counts of traced code (the module docstring's rules).

    Attributes:
      multiplications: floating-point multiplications.
      additions: floating-point additions and subtractions.
      other: ``{primitive name: output elements}`` of every other primitive (``<name>[int]`` for integer and
        boolean arithmetic).
    """

    multiplications: int
    additions: int
    other: dict  # primitive name -> output elements

    def plus(self, other: "OpCount") -> "OpCount":
        """The sum of two counts (``other`` merged by primitive name)."""
        merged = dict(self.other)
        for name, n in other.other.items():
            merged[name] = merged.get(name, 0) + n
        return OpCount(self.multiplications + other.multiplications, self.additions + other.additions, merged)

    def scaled(self, factor: int) -> "OpCount":
        """Every count times ``factor`` (a ``scan`` body times its length)."""
        return OpCount(self.multiplications * factor, self.additions * factor,
                       {k: v * factor for k, v in self.other.items()})

    def minus(self, other: "OpCount") -> "OpCount":
        """This count less ``other`` (entries of ``other`` that become 0 are dropped; a negative one is kept)."""
        names = set(self.other) | set(other.other)
        diff = {k: self.other.get(k, 0) - other.other.get(k, 0) for k in names}
        return OpCount(self.multiplications - other.multiplications, self.additions - other.additions,
                       {k: v for k, v in diff.items() if v})

    def arithmetic_other(self) -> dict:
        """The floating-point operations of ``other`` that are neither multiplications nor additions."""
        return {k: v for k, v in sorted(self.other.items()) if k in ARITHMETIC_OTHER}


ZERO = OpCount(0, 0, {})


def _size(aval) -> int:
    return int(np.prod(aval.shape, dtype=np.int64)) if hasattr(aval, "shape") else 1


def _is_float(aval) -> bool:
    return hasattr(aval, "dtype") and jnp.issubdtype(aval.dtype, jnp.inexact)


def _pow_multiplications(p: int) -> int:
    p = abs(int(p))
    return 0 if p < 2 else (p.bit_length() - 1) + (bin(p).count("1") - 1)


def _subjaxprs(value):
    if isinstance(value, jax_core.ClosedJaxpr):
        yield value.jaxpr
    elif isinstance(value, jax_core.Jaxpr):
        yield value
    elif isinstance(value, (tuple, list)):
        for item in value:
            yield from _subjaxprs(item)


def _count_eqn(eqn) -> OpCount:
    name = eqn.primitive.name
    params = eqn.params
    out_aval = eqn.outvars[0].aval
    out_size = sum(_size(v.aval) for v in eqn.outvars)
    if name == "scan":
        return _count_jaxpr(params["jaxpr"].jaxpr).scaled(int(params["length"]))
    if name == "while":
        body = _count_jaxpr(params["body_jaxpr"].jaxpr).plus(_count_jaxpr(params["cond_jaxpr"].jaxpr))
        return body.plus(OpCount(0, 0, {"while (body counted once)": 1}))
    if name == "cond":
        branches = [_count_jaxpr(b.jaxpr) for b in params["branches"]]
        return max(branches, key=lambda c: (c.multiplications + c.additions, c.multiplications))
    subs = [j for value in params.values() for j in _subjaxprs(value)]
    if subs:  # jit / pjit, closed_call, custom_jvp_call, custom_vjp_call, remat, ...
        total = ZERO
        for sub in subs:
            total = total.plus(_count_jaxpr(sub))
        return total
    if not _is_float(out_aval) and name not in ("lu",):
        return OpCount(0, 0, {f"{name}[int]": out_size}) if name in _ADDITIONS | _MULTIPLICATIONS else OpCount(
            0, 0, {name: out_size})
    if name in _MULTIPLICATIONS or name == "square":
        return OpCount(out_size, 0, {})
    if name == "integer_pow":
        count = OpCount(out_size * _pow_multiplications(params["y"]), 0, {})
        return count.plus(OpCount(0, 0, {"div": out_size})) if params["y"] < 0 else count
    if name in _ADDITIONS:
        return OpCount(0, out_size, {})
    if name == "reduce_sum":
        return OpCount(0, _size(eqn.invars[0].aval) - out_size, {})
    if name == "dot_general":
        (lhs_contract, _), _ = params["dimension_numbers"]
        k = int(np.prod([eqn.invars[0].aval.shape[i] for i in lhs_contract], dtype=np.int64))
        return OpCount(out_size * k, out_size * (k - 1), {})
    if name == "lu":
        shape = eqn.invars[0].aval.shape
        n, batch = min(shape[-2:]), int(np.prod(shape[:-2], dtype=np.int64))
        updates = sum(j * j for j in range(1, n))
        return OpCount(batch * updates, batch * updates, {"div": batch * n * (n - 1) // 2})
    if name == "triangular_solve":
        a_shape, b_shape = eqn.invars[0].aval.shape, eqn.invars[1].aval.shape
        n = a_shape[-1]
        rhs = b_shape[-1] if params["left_side"] else b_shape[-2]
        batch = int(np.prod(b_shape[:-2], dtype=np.int64))
        off_diagonal = batch * rhs * n * (n - 1) // 2
        divisions = 0 if params["unit_diagonal"] else batch * rhs * n
        return OpCount(off_diagonal, off_diagonal, {"div": divisions} if divisions else {})
    return OpCount(0, 0, {name: out_size})


def _count_jaxpr(jaxpr) -> OpCount:
    total = ZERO
    for eqn in jaxpr.eqns:
        total = total.plus(_count_eqn(eqn))
    return total


def count_operations(fn, *example_args) -> OpCount:
    """Operation counts of ``fn(*example_args)`` from its jaxpr (the module docstring's rules).

    Args:
      fn: a JAX-traceable function.
      *example_args: arguments of the shapes and dtypes to count for (the counts depend on those only).

    Returns:
      The ``OpCount`` of one call.
    """
    closed = jax.make_jaxpr(fn)(*example_args)
    return _count_jaxpr(closed.jaxpr)


# --------------------------------------------------------------------------------- the paper's numbers


def eq26_lu_operations(n: int) -> int:
    """The paper's eq. 26: N_m = N_a = n (n - 1) + (n - 1)(n - 2) + ... + 2 x 1 (70 for n = 6)."""
    return sum(j * (j - 1) for j in range(2, n + 1))


def paper_tables() -> dict:
    """Tables 1 and 2 and the numbers around them (Section 4.2, Section 5.1), as printed."""
    return {
        "table1_tecvp_stance_per_leg": {  # (multiplications, additions) per equation
            "(6)": (0, 4), "(7)": (4, 0), "(8)": (2, 3), "(9)": (0, 2), "(10)": (4, 2), "(11)": (4, 2),
            "total": (14, 13),
        },
        "tecvp_stance_three_legs": (42, 39),
        "table2_vmc_main_process": {
            "Calculation of CoM desired force": (8, 12),
            "LU decomposition": (70, 70),
            "Calculation of joint torques": (12, 6),
            "total": (90, 88),
        },
        "eq26_lu": {"n": 6, "multiplications": 70, "additions": 70},
        # Section 5.1: mean runtime of one 2 s tripod period (1 kHz control, Matlab/Simulink, i7-10510U)
        "runtime_s_per_gait_period": {"vmc": 0.2967, "tecvp": 0.2216},
    }


# ------------------------------------------------------------------------------------- example inputs


def example_torso(dtype=jnp.float32) -> ctl.TorsoState:
    """A level torso at the paper robot's legged CoM height, at rest (the counts depend on shapes only).

    Args:
      dtype: the dtype of every array.

    Returns:
      A ``controllers.TorsoState`` (com (3,) [m], identity rotation (3, 3), roll-pitch (2,), zero velocities).
    """
    rotation = jnp.eye(3, dtype=dtype)
    return ctl.TorsoState(jnp.asarray([0.0, 0.0, robot.paper_robot().legged_com_height_m], dtype), rotation,
                          kinematics.roll_pitch_from_rotation(rotation), jnp.zeros(3, dtype), jnp.zeros(3, dtype))


def tripod_leg_mode(stance_group=robot.GROUP_B) -> np.ndarray:
    """(6,) leg modes of a tripod phase: ``stance_group`` in STANCE, the other three in SWING."""
    mode = np.full(robot.NUM_LEGS, ctl.SWING, np.int32)
    mode[list(stance_group)] = ctl.STANCE
    return mode


def _stance_leg_example(leg=robot.MR):
    q = jnp.asarray(planners.stance_joints(robot.paper_robot().legged_com_height_m)[leg], jnp.float32)
    return dict(joint_angles=q, joint_rates=jnp.zeros(2), velocity_error_integral=jnp.zeros(2),
                torso=example_torso(), reference_pose=jnp.asarray([0.0, robot.paper_robot().legged_com_height_m, 0.0, 0.0]),
                hip_in_com=jnp.asarray(robot.paper_robot().hip_in_com_m[leg], jnp.float32), gains=gains_lib.tuned_gains().stance,
                dt=robot.paper_robot().control_dt_s, pose_error_mask=jnp.ones(4))


# ----------------------------------------------------------------------------------------- counts


def tecvp_stance_leg_count() -> OpCount:
    """``controllers.stance_torques`` on one leg's state, with a (4,) pose-error mask as ``tecvp_control``
    passes it (the paper's Table 1)."""
    ex = _stance_leg_example()
    return count_operations(ctl.stance_torques, *ex.values())


def tecvp_stance_tripod_count() -> OpCount:
    """``stance_torques`` under ``jax.vmap`` over the three stance legs of a tripod: the torso terms (eq. 6-7)
    do not depend on the leg and are computed once, not three times. (``tecvp_control`` itself maps
    ``stance_torques`` over all six legs and selects the stance ones by mode.)"""
    ex = _stance_leg_example()
    legs = list(robot.GROUP_B)
    q = jnp.asarray(np.stack([np.asarray(ex["joint_angles"])] * 3))
    fn = jax.vmap(ctl.stance_torques, in_axes=(0, 0, 0, None, None, 0, None, None, None))
    return count_operations(fn, q, jnp.zeros((3, 2)), jnp.zeros((3, 2)), ex["torso"], ex["reference_pose"],
                            jnp.asarray(robot.paper_robot().hip_in_com_m[legs], jnp.float32), ex["gains"], ex["dt"],
                            ex["pose_error_mask"])


def _vmc_example():
    q = jnp.asarray(planners.stance_joints(robot.paper_robot().legged_com_height_m), jnp.float32)
    return dict(joint_angles=q, torso=example_torso(), reference_pose=jnp.asarray([0.0, robot.paper_robot().legged_com_height_m,
                                                                                 0.0, 0.0]),
                reference_velocity=jnp.zeros(4), leg_mode=jnp.asarray(tripod_leg_mode()),
                gains=gains_lib.table4_gains(), weight_n=jnp.asarray(600.0))


def vmc_tripod_count() -> OpCount:
    """``controllers.vmc_support_torques`` for a tripod phase (3 STANCE, 3 SWING legs; the paper's Table 2).

    The count does not depend on which legs are in stance: the function computes every leg's contact point,
    Jacobian and torque and masks the columns of the force distribution."""
    ex = _vmc_example()
    return count_operations(ctl.vmc_support_torques, *ex.values())


class Stage(NamedTuple):
    """One stage of a controller's step and its operation count.

    Attributes:
      name: what the stage computes (the equation and function).
      paper_key: the row of the paper's table it corresponds to (``"(6)"``, ``"table2:LU decomposition"``), or
        None when the table has no such row.
      count: its ``OpCount``.
    """

    name: str
    paper_key: str | None  # row of the paper's table this stage corresponds to, None: not in the table
    count: OpCount


def tecvp_stance_stages() -> list[Stage]:
    """``stance_torques`` (one leg) split into its sub-functions, in the order it calls them."""
    ex = _stance_leg_example()
    q, qd, integral, torso = ex["joint_angles"], ex["joint_rates"], ex["velocity_error_integral"], ex["torso"]
    g, dt, mask = ex["gains"], ex["dt"], ex["pose_error_mask"]
    raw_error = ctl.torso_pose_error(ex["reference_pose"], torso)
    error = raw_error * mask
    v, w = ctl.desired_torso_twist(error, g.K)
    foot = kinematics.foot_position(q, PAPER_LENGTHS)
    jac = kinematics.foot_jacobian(q, PAPER_LENGTHS)
    point = ctl.contact_point_from_com(torso, ex["hip_in_com"], foot)
    target = ctl.desired_foot_velocity(v, w, torso.rotation, point)
    velocity_error = target - jac @ qd
    new_integral = integral + velocity_error * dt
    force = ctl.impedance_force(velocity_error, new_integral, g.Kd, g.Kk)
    c = count_operations
    return [
        Stage("eq. 6: dP = P_d - P (torso_pose_error)", "(6)", c(ctl.torso_pose_error, ex["reference_pose"], torso)),
        Stage("pose-error mask dP * m (our extension; m = 1 in the tripod)", None, c(jnp.multiply, raw_error, mask)),
        Stage("eq. 7: V = K * dP (desired_torso_twist)", "(7)", c(ctl.desired_torso_twist, error, g.K)),
        Stage("foot position P_Hf (kinematics.foot_position; paper: input)", None, c(lambda qq: kinematics.foot_position(qq, PAPER_LENGTHS), q)),
        Stage("foot Jacobian J (kinematics.foot_jacobian; paper: input)", None, c(lambda qq: kinematics.foot_jacobian(qq, PAPER_LENGTHS), q)),
        Stage("P_cf = R (P_ch + P_hf) (contact_point_from_com; paper: input)", None,
              c(ctl.contact_point_from_com, torso, ex["hip_in_com"], foot)),
        Stage("eq. 8: V_fd = -R^T (v + w x P_cf) (desired_foot_velocity)", "(8)",
              c(ctl.desired_foot_velocity, v, w, torso.rotation, point)),
        Stage("eq. 9: dV = V_fd - J qdot (Jacobian product and difference)", "(9)",
              c(lambda t, j, r: t - j @ r, target, jac, qd)),
        Stage("integral of dV: I + dV dt (paper: not counted)", None,
              c(lambda i, e, h: i + e * h, integral, velocity_error, dt)),
        Stage("eq. 10: F = Kd dV + Kk I (impedance_force)", "(10)",
              c(ctl.impedance_force, velocity_error, new_integral, g.Kd, g.Kk)),
        Stage("eq. 11: tau = J^T F (joint_torques)", "(11)", c(ctl.joint_torques, jac, force)),
    ]


def observation_stages() -> list[Stage]:
    """What the paper takes as measured inputs and ``rollout.observation_from_state`` computes (whole robot,
    once per step, outside ``stance_torques``)."""
    quat = jnp.asarray([1.0, 0.0, 0.0, 0.0])
    rotation = jnp.eye(3)
    return [
        Stage("rotation R_WC from the quaternion (kinematics.rotation_matrix_from_quat)", None,
              count_operations(kinematics.rotation_matrix_from_quat, quat)),
        Stage("roll and pitch from R (kinematics.roll_pitch_from_rotation)", None,
              count_operations(kinematics.roll_pitch_from_rotation, rotation)),
    ]


def vmc_stages() -> list[Stage]:
    """``vmc_support_torques`` (tripod) split into stages that repeat its body line by line."""
    ex = _vmc_example()
    q, torso, gains, mode = ex["joint_angles"], ex["torso"], ex["gains"], ex["leg_mode"]
    c = count_operations

    def wrench_fn(ref, ref_vel, t):
        error = ctl.torso_pose_error(ref, t)
        error_rate = ref_vel - ctl.torso_pose_rate(t)
        return jnp.concatenate([ctl.vmc_torso_wrench(error, error_rate, gains, ex["weight_n"]), jnp.zeros(1)])

    def points_h_fn(angles, leg_mode):
        wheel = leg_mode == ctl.WHEEL
        feet = kinematics.foot_position(angles, PAPER_LENGTHS)
        knees = kinematics.knee_position(angles[:, 0], PAPER_LENGTHS)
        return jnp.where(wheel[:, None], knees, feet)

    hip_in_com = jnp.asarray(robot.paper_robot().hip_in_com_m, jnp.float32)

    def points_w_fn(t, points_h):
        return jax.vmap(lambda hip, p: ctl.contact_point_from_com(t, hip, p))(hip_in_com, points_h)

    def mask_fn(leg_mode):
        stance, wheel = leg_mode == ctl.STANCE, leg_mode == ctl.WHEEL
        return jnp.stack([stance, stance | wheel], axis=-1).reshape(-1).astype(jnp.float32)

    def gram_fn(matrix, column_mask):
        weighted = matrix * column_mask[None, :]
        return weighted, weighted @ matrix.T + 1e-9 * jnp.eye(5)

    def forces_h_fn(weighted, multipliers, t):
        forces_w = (weighted.T @ multipliers).reshape(6, 2)
        forces_w3 = jnp.stack([forces_w[:, 0], jnp.zeros(6), forces_w[:, 1]], axis=-1)
        return (t.rotation.T @ forces_w3.T).T[:, (0, 2)]

    def jacobian_fn(angles, leg_mode):
        wheel = leg_mode == ctl.WHEEL
        return jnp.where(wheel[:, None, None], kinematics.knee_jacobian(angles, PAPER_LENGTHS), kinematics.foot_jacobian(angles, PAPER_LENGTHS))

    wrench = wrench_fn(ex["reference_pose"], ex["reference_velocity"], torso)
    points_h = points_h_fn(q, mode)
    points = points_w_fn(torso, points_h)
    matrix = ctl.force_distribution_matrix(points)
    column_mask = mask_fn(mode)
    weighted, gram = gram_fn(matrix, column_mask)
    lu = jax.scipy.linalg.lu_factor(gram)
    multipliers = jax.scipy.linalg.lu_solve(lu, wrench)
    forces_h = forces_h_fn(weighted, multipliers, torso)
    jac = jacobian_fn(q, mode)
    table = "table2"
    return [
        Stage("eq. 23: dP, d(dP)/dt, F_vmc = Kvmck dP + Kvmcd d(dP)/dt + weight (vmc_torso_wrench)",
              f"{table}:Calculation of CoM desired force",
              c(wrench_fn, ex["reference_pose"], ex["reference_velocity"], torso)),
        Stage("contact points in H: feet and knees of all 6 legs, selected (kinematics)", None,
              c(points_h_fn, q, mode)),
        Stage("contact points from the CoM in W: R (P_ch + p), 6 legs", None, c(points_w_fn, torso, points_h)),
        Stage("eq. 24: T, 5 x 12 (force_distribution_matrix)", None, c(ctl.force_distribution_matrix, points)),
        Stage("column mask from the leg modes", None, c(mask_fn, mode)),
        Stage("W T^T and the gram matrix T W T^T + 1e-9 I (5 x 5)", None, c(gram_fn, matrix, column_mask)),
        Stage("LU factorisation of the 5 x 5 gram matrix (lu_factor)", f"{table}:LU decomposition",
              c(jax.scipy.linalg.lu_factor, gram)),
        Stage("LU solve: two triangular solves (lu_solve)", None, c(jax.scipy.linalg.lu_solve, lu, wrench)),
        Stage("f = W T^T lambda and f_H = R^T f, 6 legs", None, c(forces_h_fn, weighted, multipliers, torso)),
        Stage("Jacobians: foot and knee of all 6 legs, selected", None, c(jacobian_fn, q, mode)),
        Stage("tau = J^T (-f_H), 6 legs (joint_torques)", f"{table}:Calculation of joint torques",
              c(jax.vmap(ctl.joint_torques), jac, -forces_h)),
    ]


# ----------------------------------------------------------------------------------------- report


def _sum(stages) -> OpCount:
    total = ZERO
    for s in stages:
        total = total.plus(s.count)
    return total


def _fmt_other(count: OpCount) -> str:
    arith = count.arithmetic_other()
    return ", ".join(f"{k} {v}" for k, v in arith.items()) or "-"


def _stage_rows(stages, paper_of, residual) -> list[str]:
    """Markdown rows of ``stages`` with the paper's (mult, add) from ``paper_of(stage.paper_key)``."""
    rows = []
    for s in stages:
        pm, pa = paper_of(s.paper_key) if s.paper_key else ("-", "-")
        rows.append(f"| {s.name} | {s.count.multiplications} | {s.count.additions} | {_fmt_other(s.count)} | "
                    f"{pm} | {pa} |")
    if residual.multiplications or residual.additions:
        rows.append(f"| (not attributed to a stage) | {residual.multiplications} | {residual.additions} | | | |")
    return rows


def stance_operation_report() -> dict:
    """Our stance-phase operation counts beside the paper's Tables 1-2, per stage, with the differences.

    Returns:
      ``{"tecvp": {per_leg, three_legs_vmapped, stages, observation_stages, stages_sum_matches}, "vmc":
      {tripod, stages, stages_sum_matches}, "paper": paper_tables(), "markdown": the report to print}``;
      ``stages_sum_matches`` is True when the stages' multiplications and additions add up to the whole.
    """
    paper = paper_tables()
    t1, t2 = paper["table1_tecvp_stance_per_leg"], paper["table2_vmc_main_process"]
    leg = tecvp_stance_leg_count()
    tripod = tecvp_stance_tripod_count()
    stages = tecvp_stance_stages()
    obs = observation_stages()
    vmc = vmc_tripod_count()
    vstages = vmc_stages()
    leg_residual = leg.minus(_sum(stages))
    vmc_residual = vmc.minus(_sum(vstages))
    n_gram = 5
    lu_ours = next(s.count for s in vstages if s.paper_key and s.paper_key.endswith("LU decomposition"))

    lines = ["## Stance-phase operation counts: ours (from the jaxprs) and the paper's Tables 1-2", "",
             "### TeCVP, one stance leg (`controllers.stance_torques`; paper Table 1)", "",
             "| stage | ours: mult | ours: add | other arithmetic | paper: mult | paper: add |",
             "|---|---:|---:|---|---:|---:|"]
    lines += _stage_rows(stages, lambda key: t1[key], leg_residual)
    lines += [f"| **total per leg** | **{leg.multiplications}** | **{leg.additions}** | {_fmt_other(leg)} | "
              f"**{t1['total'][0]}** | **{t1['total'][1]}** |",
              f"| three legs, 3 x per leg | {3 * leg.multiplications} | {3 * leg.additions} | | "
              f"{paper['tecvp_stance_three_legs'][0]} | {paper['tecvp_stance_three_legs'][1]} |",
              f"| three legs under `jax.vmap` (eq. 6-7 once) | {tripod.multiplications} | "
              f"{tripod.additions} | {_fmt_other(tripod)} | | |", "",
              "Inputs the paper takes as given and `rollout.observation_from_state` computes once per step for "
              "the whole robot:", "", "| stage | mult | add | other arithmetic |", "|---|---:|---:|---|"]
    for s in obs:
        lines.append(f"| {s.name} | {s.count.multiplications} | {s.count.additions} | {_fmt_other(s.count)} |")
    lines += ["", "### VMC, tripod stance (`controllers.vmc_support_torques`, 3 STANCE + 3 SWING; paper Table 2)",
              "", "| stage | ours: mult | ours: add | other arithmetic | paper: mult | paper: add |",
              "|---|---:|---:|---|---:|---:|"]
    lines += _stage_rows(vstages, lambda key: t2[key.split(":", 1)[1]], vmc_residual)
    lines += [f"| **total** | **{vmc.multiplications}** | **{vmc.additions}** | {_fmt_other(vmc)} | "
              f"**{t2['total'][0]}** | **{t2['total'][1]}** |", "",
              "### Where and why the counts differ", "",
              "- The paper's Table 1 counts eq. 6-11 with the foot Jacobian, the foot position, the rotation R, "
              "the contact vector P_cf and the measured foot velocity V_f as given inputs. `stance_torques` "
              "computes the foot position and Jacobian (forward kinematics, with sin/cos), P_cf = R (P_ch + "
              "P_hf) and V_f = J qdot itself; the rotation and roll/pitch come from the quaternion in "
              "`observation_from_state` (listed separately above, not in the per-leg total).",
              "- Eq. 8 is evaluated in 3-D: a cross product w x P_cf (6 mult, 3 add), the sum with v and the "
              "product with R^T (3 x 3), of which the x and z rows are kept; the zero entries (v_y, w_z) are "
              "multiplied like any other. The paper lists 2 mult / 3 add for eq. 8.",
              "- The integral of dV is an explicit Euler sum I + dV dt (2 mult, 2 add) that Table 1 does not "
              "count; the pose-error mask (4 mult) is our extension for the switching gait (all ones in the "
              "tripod).",
              "- Table 1's total is per leg, and the paper's 42 / 39 are 3 x 14 / 13. Under `jax.vmap` over "
              "the three stance legs, eq. 6-7 (and the negation of R^T) do not depend on the leg and are "
              f"computed once: {tripod.multiplications} / {tripod.additions} instead of "
              f"{3 * leg.multiplications} / {3 * leg.additions}. (`tecvp_control` maps `stance_torques` over "
              "all six legs and keeps the stance legs' torques by mode.)",
              f"- VMC: the paper inverts T as a 6 x 6 matrix by LU (eq. 25-26: {paper['eq26_lu']['multiplications']}"
              f" / {paper['eq26_lu']['additions']} for n = 6). `distribute_forces` solves the minimum-norm "
              "problem f = W T^T (T W T^T)^-1 F over the 5 rows [F_x, F_z, M_x, M_y, M_z] (planar contact "
              f"forces, so no F_y row): an LU of the {n_gram} x {n_gram} gram matrix "
              f"({lu_ours.multiplications} mult, {lu_ours.additions} add, {lu_ours.other.get('div', 0)} div "
              f"by the textbook count; eq. 26 for n = 5 gives {eq26_lu_operations(n_gram)}, which counts the "
              "n (n - 1) / 2 divisions as multiplications), plus the gram product itself (5 x 12 x 5), two "
              "triangular solves and f = W T^T lambda.",
              "- Eq. 26 gives N_a = N_m; textbook elimination has sum_{j<n} j^2 additions (55 for n = 6) and "
              "sum_{j<n} j (j + 1) multiplications and divisions (70 for n = 6).",
              "- Our VMC works on all 6 legs with masks (12 columns of T, forces, Jacobians and torques for "
              "every leg, foot and knee variants computed and selected by `jnp.where`), where Table 2 counts "
              "the 3 stance legs; eq. 23 here adds the robot's weight to F_z (4 mult, 4 add) and the pose-rate "
              "error d(dP)/dt = dP_d/dt - dP/dt (4 add).",
              "- Divisions, trigonometric functions and negations are not in our multiplication or addition "
              "columns; they are listed under other arithmetic.",
              ]
    return {
        "tecvp": {"per_leg": leg, "three_legs_vmapped": tripod, "stages": stages, "observation_stages": obs,
                  "stages_sum_matches": leg_residual.multiplications == 0 and leg_residual.additions == 0},
        "vmc": {"tripod": vmc, "stages": vstages,
                "stages_sum_matches": vmc_residual.multiplications == 0 and vmc_residual.additions == 0},
        "paper": paper,
        "markdown": "\n".join(lines) + "\n",
    }


def _main():  # python -m tecvp_jax.perf.opcount
    print(stance_operation_report()["markdown"])


if __name__ == "__main__":
    _main()
