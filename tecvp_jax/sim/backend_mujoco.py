"""The ``mujoco`` backend: C MuJoCo steps the whole batch, the same jitted JAX controller drives it.

Each control step is two calls:
1. ``mujoco.rollout`` advances every environment by one 1 ms step (a persistent pool of one thread per
   core; the state is MuJoCo's ``mjSTATE_FULLPHYSICS`` vector, float64);
2. one jitted, vmapped JAX function takes the new states and touch-sensor readings of all environments,
   updates the metrics of the step just taken (``metrics.update_metrics``, as the MJX scan does) and
   computes the next controls (``rollout.control_step``: the same planner and controller functions).

So controllers, planners and metrics are the MJX path's own code; only the physics engine differs
(float64 C MuJoCo instead of float32 MJX, same model and solver options). Terrains are per-environment
``MjModel`` copies with the ramp planes posed by ``terrain.ramp_geom_poses``.

Details that keep the two backends equal:
- the solver's warm start: ``mujoco.rollout`` starts each call from ``initial_warmstart`` (zeros if not
  given), while a continuing simulation warm-starts from the previous step's acceleration. With the Euler
  integrator (eulerdamp off) that acceleration is exactly (qvel_new - qvel_old) / dt, which is passed on.
- divergence: C MuJoCo resets an environment whose state turns non-finite or huge (its time drops to 0),
  and zeroes non-finite controls. MJX instead carries the NaN on. So an environment whose controls turn
  non-finite, or that MuJoCo reset, is marked dead: its controls are zeroed from then on and its state
  reaches the metrics as NaN, so it is flagged non-finite exactly as on MJX. Finite controls are clipped to
  the actuators' ranges here (MuJoCo would zero a huge one; both engines clamp to the range otherwise).
  MuJoCo's warnings are counted (``MujocoRollout.warnings``), not printed or written to MUJOCO_LOG.TXT.

Pipelining (``pipeline``; by default on from ``PIPELINE_MIN_BATCH`` environments when JAX runs on an
accelerator, off on a CPU-only JAX, where the JAX step competes with C MuJoCo for the same cores and
``tecvp bench`` measured no gain on 2 cores): the batch is stepped as
two halves ("lanes") in turn. JAX dispatches asynchronously and ``mujoco.rollout`` releases the GIL, so while
C MuJoCo steps one half in its thread pool, the jitted JAX step of the other half runs. Every environment is
independent and each half's JAX call is the whole-batch function on fewer rows, so the results are those of
the unpipelined loop (tested bit for bit, with and without perturbations).

Not differentiable: ``autodiff`` tuning is MJX-only.
"""

from __future__ import annotations

import os
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from tecvp_jax.control import controllers as ctl
from tecvp_jax.model import robot
from tecvp_jax.model import terrain as terrain_lib
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.sim import rollout
from tecvp_jax.sim.metrics import MetricAccumulator, finalize_metrics, initial_metrics, update_metrics

BACKENDS = ("mjx", "mujoco")
PIPELINE_MIN_BATCH = 64  # from this many environments the halves are pipelined by default (JAX off the CPU)
PUSH_AHEAD_STEPS = 25  # control steps whose push forces one call computes and brings to the host at once
_POOL: dict = {}


def thread_count() -> int:
    """One thread per core this process may run on, or ``TECVP_THREADS`` where it is set (a Ray worker
    sets its share of the node's cores)."""
    if os.environ.get("TECVP_THREADS", "").isdigit() and int(os.environ["TECVP_THREADS"]) > 0:
        return int(os.environ["TECVP_THREADS"])
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _pool():
    import mujoco.rollout

    if "pool" not in _POOL:
        _POOL["threads"] = thread_count()
        _POOL["pool"] = mujoco.rollout.Rollout(nthread=_POOL["threads"])
    return _POOL["pool"]


def lane_rows(batch: int, pipelined: bool) -> list[slice]:
    """The parts of a batch of ``batch`` environments stepped as units: the whole batch, or two halves."""
    if not pipelined or batch < 2:
        return [slice(0, batch)]
    half = (batch + 1) // 2
    return [slice(0, half), slice(half, batch)]


def rows_of(tree, rows: slice, batch: int):
    """The rows ``rows`` of every leaf of ``tree`` (``tree`` itself when they are all of its ``batch`` rows)."""
    if rows.start == 0 and rows.stop == batch:
        return tree
    return jax.tree.map(lambda x: x[rows], tree)


class Lane:
    """One part of the batch stepped as a unit: its C MuJoCo buffers and its JAX inputs and carry."""

    def __init__(self, models, state, control_width: int, nv: int, nsensordata: int, inputs):
        count, size = state.shape
        self.models, self.state, self.inputs = models, state, inputs  # inputs: (gains, terrains, *extra)
        self.next_state = np.empty((count, 1, size))
        self.sensordata = np.empty((count, 1, nsensordata))
        self.control = np.zeros((count, 1, control_width))
        self.warmstart = np.zeros((count, nv))
        self.dead = np.zeros(count, bool)
        self.carry = None
        self.records: list = []
        self.push = None  # (count, PUSH_AHEAD_STEPS, 3) float64 [N]: the push forces of the coming steps


class HostCarry(NamedTuple):
    """What the JAX side keeps between two C steps (per environment)."""

    controller: ctl.ControllerState
    metrics: MetricAccumulator
    step: jnp.ndarray  # int32: the control step whose controls ``ctrl`` are
    observation: ctl.Observation  # measured before that step
    reference: ctl.Reference
    ctrl: jnp.ndarray  # (nu,)
    qpos: jnp.ndarray  # (nq,) at that step's start
    qvel: jnp.ndarray  # (nv,) at that step's start


class PerturbedHostCarry(NamedTuple):
    """``HostCarry`` of a perturbed batch: ``controller`` is a ``rollout.PerturbedController``, ``ctrl`` the
    torques the motors get next, ``issued`` the controller's command. (The push on the torso depends on the
    draw and the time alone: the host gets it ``PUSH_AHEAD_STEPS`` steps at a time, ``_push_ahead``.)"""

    controller: rollout.PerturbedController
    metrics: MetricAccumulator
    step: jnp.ndarray
    observation: ctl.Observation
    reference: ctl.Reference
    ctrl: jnp.ndarray
    qpos: jnp.ndarray
    issued: jnp.ndarray  # (nu,)
    qvel: jnp.ndarray  # (nv,) at that step's start


def account_step(index, carry, qpos, qvel, sensordata, issued):
    """The metrics and the record of the step just taken (the state after it: ``qpos``, ``qvel``, ``sensordata``;
    ``carry`` as it was before it; ``issued``: the controller's command, ``carry.ctrl`` what the motors got)."""
    time = carry.step * robot.CONTROL_DT
    forces = rollout.contact_forces(sensordata, index)
    metrics = update_metrics(carry.metrics, time, carry.observation, carry.reference, forces, carry.ctrl, qpos, qvel)
    record = rollout.StepRecord(time, ctl.torso_pose(carry.observation.torso), carry.reference.torso_pose,
                                forces.foot, forces.knee_wheel, forces.active_wheel, carry.reference.leg_mode,
                                carry.observation.joint_angles, issued, carry.qpos, carry.ctrl, carry.qvel)
    return metrics, record


def state_layout(mj_model):
    """Offsets of time, qpos and qvel in a ``mjSTATE_FULLPHYSICS`` vector, and its length."""
    import mujoco

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    time_size = mujoco.mj_stateSize(mj_model, mujoco.mjtState.mjSTATE_TIME)
    return {"size": mujoco.mj_stateSize(mj_model, spec), "time": 0, "qpos": time_size,
            "qvel": time_size + mj_model.nq, "spec": spec}


def terrain_model(mj_model, terrain: terrain_lib.Terrain, ramp_geom_ids):
    """A copy of ``mj_model`` with the ramps of one (unbatched) ``terrain``."""
    import copy

    pos, quat = terrain_lib.ramp_geom_poses(terrain)
    model = copy.copy(mj_model)
    model.geom_pos[np.asarray(ramp_geom_ids)] = np.asarray(pos, np.float64)
    model.geom_quat[np.asarray(ramp_geom_ids)] = np.asarray(quat, np.float64)
    return model


class MujocoRollout:
    """The closed loop of ``setup`` on C MuJoCo, for a batch (``run(gains, terrains)`` with leading axes).

    ``run`` returns (metrics: name -> (B,) numpy, trajectory ``StepRecord`` of (B, T, ...) numpy or None),
    the same as ``jax.vmap(rollout.make_rollout(...).run)`` does on MJX.
    """

    def __init__(self, mj_model, setup: rollout.Setup, duration_s: float | None = None, record_every: int = 0,
                 perturbations: pert.PerturbationSpec | None = None, pipeline: bool | None = None):
        """``pipeline``: step the batch as two pipelined halves (``None``: when it has at least
        ``PIPELINE_MIN_BATCH`` environments and JAX runs on an accelerator; ``True`` / ``False`` force it)."""
        import mujoco

        duration = setup.plan.total_time if duration_s is None else duration_s
        self.num_steps = int(round(duration / robot.CONTROL_DT))
        if record_every and self.num_steps % record_every:
            raise ValueError(f"record_every: {record_every} must divide the number of steps {self.num_steps}")
        self.setup, self.record_every, self.pipeline = setup, record_every, pipeline
        self.model = robot.contact_model(mj_model, setup.ramp_contacts)
        self.layout = state_layout(self.model)
        self._qpos_at = slice(self.layout["qpos"], self.layout["qpos"] + self.model.nq)
        self._qvel_at = slice(self.layout["qvel"], self.layout["qvel"] + self.model.nv)
        self.qpos0 = rollout.initial_qpos(self.model, setup.plan)
        self._models: dict = {}
        self.warnings = 0
        self._ctrl_low = self.model.actuator_ctrlrange[:, 0].copy()
        self._ctrl_high = self.model.actuator_ctrlrange[:, 1].copy()
        self._datas: list = []
        self._mujoco = mujoco
        index, dt = setup.index, robot.CONTROL_DT
        planned_x_end = float(setup.plan.torso_end[-1][0] - setup.plan.torso_start[0][0])
        start_x = float(setup.plan.torso_start[0][0])

        def start(qpos, qvel, gains, terrain):
            controller = rollout.initial_controller_state(setup, qpos, qvel, gains)
            step = jnp.zeros((), jnp.int32)
            ctrl, controller, obs, ref = rollout.control_step(setup, qpos, qvel, controller, step * dt, gains,
                                                              terrain)
            return HostCarry(controller, initial_metrics(), step, obs, ref, ctrl, qpos, qvel)

        def advance(carry: HostCarry, qpos, qvel, sensordata, gains, terrain):
            metrics, record = account_step(index, carry, qpos, qvel, sensordata, carry.ctrl)
            step = carry.step + 1
            ctrl, controller, obs, ref = rollout.control_step(setup, qpos, qvel, carry.controller, step * dt, gains,
                                                              terrain)
            return HostCarry(controller, metrics, step, obs, ref, ctrl, qpos, qvel), record

        def finish(carry: HostCarry, qpos, qvel):
            final = rollout.observation_from_state(qpos, qvel, index)
            return finalize_metrics(carry.metrics, final, planned_x_end, start_x)

        self.spec = perturbations
        if perturbations is not None:
            start, advance = self._perturbed_functions(perturbations)
            self._addresses = pert.model_addresses(self.model)
            self._push_forces = jax.jit(jax.vmap(lambda p, first: pert.push_forces(p, first, PUSH_AHEAD_STEPS),
                                                 in_axes=(0, None)))
        self._start = jax.jit(jax.vmap(start))
        self._advance = jax.jit(jax.vmap(advance))
        self._finish = jax.jit(jax.vmap(finish))

    def _perturbed_functions(self, spec: pert.PerturbationSpec):
        """``start`` and ``advance`` of a perturbed batch: the same ``rollout.perturbed_control_step`` as MJX."""
        setup, index, nu = self.setup, self.setup.index, self.model.nu

        def start(qpos, qvel, gains, terrain, p):
            controller = rollout.initial_perturbed_controller(setup, spec, qpos, qvel, gains, nu)
            step = jnp.zeros((), jnp.int32)
            ctrl, issued, _, controller, obs, ref = rollout.perturbed_control_step(
                setup, spec, qpos, qvel, controller, step, gains, terrain, p)
            return PerturbedHostCarry(controller, initial_metrics(), step, obs, ref, ctrl, qpos, issued, qvel)

        def advance(carry: PerturbedHostCarry, qpos, qvel, sensordata, gains, terrain, p):
            metrics, record = account_step(index, carry, qpos, qvel, sensordata, carry.issued)
            step = carry.step + 1
            ctrl, issued, _, controller, obs, ref = rollout.perturbed_control_step(
                setup, spec, qpos, qvel, carry.controller, step, gains, terrain, p)
            return PerturbedHostCarry(controller, metrics, step, obs, ref, ctrl, qpos, issued, qvel), record

        return start, advance

    def compilations(self) -> int:
        """Batch shapes the step function has been compiled for."""
        return self._advance._cache_size()

    def _terrain_models(self, terrains: terrain_lib.Terrain, batch: int, perturbation=None):
        """One MjModel per environment (shared between environments with the same terrain and, when
        perturbed, the same model draw: with common random numbers a draw recurs for every gain set)."""
        leaves = [np.asarray(x).reshape(batch, -1) for x in terrains]
        model_draw = None
        if perturbation is not None and (self.spec.model_on or self.spec.terrain_on):
            model_draw = [np.asarray(getattr(perturbation, f)).reshape(batch, -1) for f in pert.MODEL_DRAW_FIELDS]
        models = []
        for b in range(batch):
            key = tuple(float(v) for leaf in leaves for v in leaf[b])
            if model_draw is not None:
                key += (b"".join(x[b].tobytes() for x in model_draw),)
            if key not in self._models:
                one = terrain_lib.Terrain(*[np.asarray(x)[b] for x in terrains])
                model = terrain_model(self.model, one, self.setup.index.ramp_geoms)
                if model_draw is not None:
                    draw_b = pert.Perturbation(*[np.asarray(x)[b] for x in perturbation])
                    model = pert.perturbed_mj_model(model, draw_b, self._addresses)
                self._models[key] = model
            models.append(self._models[key])
        return models

    def _initial_state(self, models):
        mujoco = self._mujoco
        state = np.empty((len(models), self.layout["size"]))
        data = mujoco.MjData(self.model)
        done = {}
        for b, model in enumerate(models):
            if id(model) not in done:
                mujoco.mj_resetData(model, data)
                data.qpos[:] = self.qpos0
                mujoco.mj_forward(model, data)
                mujoco.mj_getState(model, data, done.setdefault(id(model), np.empty(self.layout["size"])),
                                   self.layout["spec"])
            state[b] = done[id(model)]
        return state

    def _extra(self, perturbation):
        """The draw as the JAX functions' last argument (none without perturbations)."""
        if self.spec is None:
            return ()
        if perturbation is None:
            raise ValueError("perturbation: this rollout was built with perturbations; pass a batch of draws")
        return (jax.tree.map(jnp.asarray, perturbation),)

    def pipelined(self, batch: int) -> bool:
        """Whether a batch of ``batch`` environments is stepped as two pipelined halves."""
        if self.pipeline is not None:
            return bool(self.pipeline)
        return batch >= PIPELINE_MIN_BATCH and jax.default_backend() != "cpu"

    def _lanes(self, gains, terrains: terrain_lib.Terrain, perturbation) -> list[Lane]:
        batch = int(np.shape(jax.tree.leaves(gains)[0])[0])
        models = self._terrain_models(terrains, batch, perturbation)
        state = self._initial_state(models)
        push = self.spec is not None and self.spec.push_on
        width = self.model.nu + (6 * self.model.nbody if push else 0)
        inputs = (jax.tree.map(jnp.asarray, gains), jax.tree.map(jnp.asarray, terrains), *self._extra(perturbation))
        return [Lane(models[rows], state[rows], width, self.model.nv, self.model.nsensordata,
                     rows_of(inputs, rows, batch)) for rows in lane_rows(batch, self.pipelined(batch))]

    def warm_up(self, gains, terrains: terrain_lib.Terrain, perturbation=None):
        """Compile the JAX step functions for this batch's lane shapes without stepping any physics."""
        for lane in self._lanes(gains, terrains, perturbation):
            qpos, qvel = self._jax_state(lane.state, lane.dead)
            carry = self._start(qpos, qvel, *lane.inputs)
            sensordata = jnp.zeros((len(lane.models), self.model.nsensordata), jnp.float32)
            carry, _ = self._advance(carry, qpos, qvel, sensordata, *lane.inputs)
            if self.spec is not None and self.spec.push_on:
                self._push_ahead(lane, 0)
            jax.block_until_ready(self._finish(carry, qpos, qvel))

    def run(self, gains, terrains: terrain_lib.Terrain, perturbation=None):
        mujoco = self._mujoco
        lanes = self._lanes(gains, terrains, perturbation)
        pool = _pool()
        while len(self._datas) < _POOL["threads"]:
            self._datas.append(mujoco.MjData(self.model))
        for lane in lanes:
            lane.carry = self._start(*self._jax_state(lane.state, lane.dead), *lane.inputs)
        previous_handler = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(self._count_warning)
        try:
            for k in range(self.num_steps):
                for lane in lanes:  # the JAX step of one lane runs while C MuJoCo steps the next
                    self._step_physics(pool, lane, k)
                    lane.carry, record = self._after_step(k, lane.carry, lane.state, lane.next_state,
                                                          lane.sensordata, lane.warmstart, lane.dead, *lane.inputs)
                    if self.record_every and (k + 1) % self.record_every == 0:
                        lane.records.append(jax.tree.map(np.asarray, record))
        finally:
            mujoco.set_mju_user_warning(previous_handler)
        parts = [jax.device_get(self._finish(lane.carry, *self._jax_state(lane.state, lane.dead))) for lane in lanes]
        metrics = {k: np.concatenate([np.asarray(p[k]) for p in parts]) for k in parts[0]}
        trajectory = None
        if self.record_every:
            trajectory = rollout.StepRecord(*[np.concatenate([np.stack(x, axis=1) for x in fields])
                                              for fields in zip(*[zip(*lane.records) for lane in lanes])])
        return metrics, trajectory

    def _push_ahead(self, lane: Lane, first_step: int):
        """Bring ``lane``'s push forces of the ``PUSH_AHEAD_STEPS`` control steps from ``first_step`` to the
        host, computed in one call by the JAX step's own ``perturbations.push_force``."""
        lane.push = np.asarray(self._push_forces(lane.inputs[2], np.int32(first_step)), np.float64)

    def _step_physics(self, pool, lane: Lane, k: int):
        """C MuJoCo step ``k`` of ``lane`` with the controls of its carry (waits for its JAX step)."""
        mujoco, nu = self._mujoco, self.model.nu
        ctrl = np.asarray(lane.carry.ctrl, np.float64)
        lane.dead |= ~np.all(np.isfinite(ctrl), axis=1)
        np.clip(ctrl, self._ctrl_low, self._ctrl_high, out=lane.control[:, 0, :nu])
        control_spec = mujoco.mjtState.mjSTATE_CTRL
        if self.spec is not None and self.spec.push_on:
            # the push enters as xfrc_applied on the torso body, after the controls in the control vector
            control_spec |= mujoco.mjtState.mjSTATE_XFRC_APPLIED
            push_at = nu + 6 * self.setup.index.torso_body
            if k % PUSH_AHEAD_STEPS == 0:
                self._push_ahead(lane, k)
            lane.control[:, 0, push_at:push_at + 3] = lane.push[:, k % PUSH_AHEAD_STEPS]
        lane.control[lane.dead] = 0.0
        pool.rollout(lane.models, self._datas, lane.state, lane.control, control_spec=control_spec,
                     skip_checks=True, nstep=1, initial_warmstart=lane.warmstart, state=lane.next_state,
                     sensordata=lane.sensordata)

    def _count_warning(self, message):
        self.warnings += 1

    def _jax_state(self, state, dead):
        """qpos, qvel of every environment as float32 JAX arrays; a dead environment's qpos is NaN."""
        qpos = state[:, self._qpos_at].astype(np.float32)
        qpos[dead] = np.nan
        return jnp.asarray(qpos), jnp.asarray(state[:, self._qvel_at], jnp.float32)

    def _after_step(self, k, carry, state, next_state, sensordata, warmstart, dead, *inputs):
        """Take in the states after step ``k``; return the JAX side's carry for step k + 1 and k's record."""
        dt = robot.CONTROL_DT
        new = next_state[:, 0, :]
        dead |= ~(np.abs(new[:, 0] - (k + 1) * dt) < 0.5 * dt)  # MuJoCo reset a diverged environment
        np.divide(new[:, self._qvel_at] - state[:, self._qvel_at], dt, out=warmstart)  # qacc of the step just taken
        state[:] = new
        return self._advance(carry, *self._jax_state(state, dead), jnp.asarray(sensordata[:, 0, :], jnp.float32),
                             *inputs)
