"""The ``mujoco`` backend: C MuJoCo steps the whole batch (``mujoco.batch.Batch``), the same jitted JAX
controller drives it.

Each control step is two calls:
1. ``Batch.step()`` advances every environment by one 1 ms step on the batch's thread pool (one thread per
   core; float64; bit-identical to one ``MjData`` per environment at any thread count);
2. one jitted, vmapped JAX function takes one float32 block ``(B, 1 + nq + nv + nsensordata)`` (time, qpos,
   qvel and the touch sensors, copied in one numpy call from the batch's live state rows and sensor
   output), updates the metrics of the step just taken (``metrics.update_metrics``, as the MJX scan does),
   computes the next controls (``rollout.control_step`` / ``rollout.perturbed_control_step``: the MJX
   path's own planner and controller functions) and returns one block ``(B, nu [+ 3])``: the motors'
   torques and, when the draws push, the push force on the torso. The host clips the torques into the
   batch's ``ctrl`` and copies the force into ``xfrc_applied`` (both views of the state rows).

Per-environment models (``models_for``):
- per-simulation fields (``Batch.expand``) carry the ramp poses of each terrain and a draw's payload,
  friction, damping, armature, motor strength and link lengths (``perturbations.model_fields``); then
  ``Batch.set_const()`` recomputes the constants derived from them (``mj_setConst``: subtree masses, the
  inverse weights that set the constraints' softness, bounding boxes);
- a rough-ground draw changes ``hfield_data``, which is not a per-simulation field: such a batch runs each
  environment on a model of its own (``Batch.set_models``, one ``environment_model`` per distinct terrain
  and draw, shared between the environments that have both in common), ``mj_setConst`` applied alike.

Details that keep the two backends equal:
- the solver's warm start: each step starts from the acceleration of the step before, which MuJoCo's own step
  leaves in ``qacc_warmstart`` and MJX carries alike (zero at the start); the loop writes nothing there.
- divergence: C MuJoCo resets an environment whose state turns non-finite or huge (its time drops to 0),
  and zeroes non-finite controls. MJX instead carries the NaN on. So an environment whose controls turn
  non-finite, or that MuJoCo reset, is marked dead (in the JAX carry): its controls are zeroed from then on
  and its state reaches the metrics as NaN, so it is flagged non-finite exactly as on MJX. Finite controls
  are clipped to the actuators' ranges here (MuJoCo would zero a huge one; both engines clamp otherwise).
  MuJoCo's warnings are counted (``MujocoRollout.warnings``), not printed or written to MUJOCO_LOG.TXT.

``MujocoRollout.profile`` holds the last run's seconds spent in the physics call, in the JAX step (dispatch
and compute: the host waits for its output) and in the host's numpy copies between them.

Not differentiable: ``autodiff`` tuning is MJX-only.
"""

from __future__ import annotations

import copy
import os
import time as clock
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import mujoco.batch
import numpy as np

from tecvp_jax.control import controllers as ctl
from tecvp_jax.model import robot
from tecvp_jax.model import terrain as terrain_lib
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.sim import rollout
from tecvp_jax.sim.metrics import MetricAccumulator, finalize_metrics, initial_metrics, update_metrics

BACKENDS = ("mjx", "mujoco")
RAMP_FIELDS = ("geom_pos", "geom_quat")  # the per-simulation fields of a terrain's ramps
STOP_CHECK_STEPS = 20  # run(stop_fallen=True): how often the fallen environments are looked for


def core_count() -> int:
    """The cores this process may run on (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


OVERLAP_MIN_CORES = 4  # from this many cores on, one is left to the JAX step, which overlaps the physics


def thread_count() -> int:
    """The number of threads a batch steps on.

    Returns:
      ``TECVP_THREADS`` where it is a positive integer (a Ray worker sets its share of the node's cores); else one
      thread per core this process may run on (``core_count``), less the one left to the JAX step from
      ``OVERLAP_MIN_CORES`` cores on (unless ``TECVP_OVERLAP=0``); at least 1.
    """
    if os.environ.get("TECVP_THREADS", "").isdigit() and int(os.environ["TECVP_THREADS"]) > 0:
        return int(os.environ["TECVP_THREADS"])
    cores = core_count()
    return cores - 1 if cores >= OVERLAP_MIN_CORES and os.environ.get("TECVP_OVERLAP") != "0" else cores


def overlap_on() -> bool:
    """Whether a batch's JAX step overlaps its physics (two halves, ``MujocoRollout.run``); bit-identical either way.

    Returns:
      ``TECVP_OVERLAP`` where it is ``1`` or ``0``; else whether this process may run on more cores than the
      physics threads take (``thread_count`` below ``core_count``), so that the JAX step has a core of its own.
    """
    if os.environ.get("TECVP_OVERLAP") in ("0", "1"):
        return os.environ["TECVP_OVERLAP"] == "1"
    return thread_count() < core_count()


class HostCarry(NamedTuple):
    """What the JAX side keeps between two C steps (per environment)."""

    controller: object  # ctl.ControllerState, or rollout.PerturbedController for a perturbed batch
    metrics: MetricAccumulator
    step: jnp.ndarray  # int32: the control step whose controls ``ctrl`` are
    observation: ctl.Observation  # measured before that step
    reference: ctl.Reference
    ctrl: jnp.ndarray  # (nu,) the torques the motors get at that step
    issued: jnp.ndarray  # (nu,) the controller's command (``ctrl`` itself for the ideal robot)
    qpos: jnp.ndarray  # (nq,) at that step's start (NaN once dead)
    qvel: jnp.ndarray  # (nv,) at that step's start
    dead: jnp.ndarray  # bool: MuJoCo reset this environment, or its controls turned non-finite, before that step


def account_step(index, carry, qpos, qvel, sensordata, robot_value=None):
    """The metrics and the record of the step just taken, for ``robot_value`` (a ``Robot``; default the paper's).

    Args:
      index: the model's ``ModelIndex``.
      carry: the environment's ``HostCarry`` as it was before the step.
      qpos: (nq,) generalised coordinates after the step.
      qvel: (nv,) generalised velocities after the step.
      sensordata: (nsensordata,) sensor output after the step.
      robot_value: the robot (its control period, joint ranges, torque limits and fall heights).

    Returns:
      (the ``MetricAccumulator`` after the step (``metrics.update_metrics``), the step's ``rollout.StepRecord``).
    """
    robot_value = robot.resolve(robot_value)
    time = carry.step * robot_value.control_dt_s
    forces = rollout.contact_forces(sensordata, index)
    metrics = update_metrics(carry.metrics, time, carry.observation, carry.reference, forces, carry.ctrl, qpos, qvel,
                             robot_value)
    record = rollout.StepRecord(time, ctl.torso_pose(carry.observation.torso), carry.reference.torso_pose,
                                forces.foot, forces.knee_wheel, forces.active_wheel, carry.reference.leg_mode,
                                carry.observation.joint_angles, carry.issued, carry.qpos, carry.ctrl, carry.qvel)
    return metrics, record


def motor_block(ctrl, force, dead):
    """The JAX step's output row for one environment.

    Args:
      ctrl: (nu,) the torques the motors get [N m].
      force: (3,) the push on the torso [N], or None when the draws do not push.
      dead: bool, whether the environment is already dead.

    Returns:
      (the row (nu,) or (nu + 3,): the torques, then the push; zeros for a dead environment or non-finite
      torques, ``dead`` or'ed with "``ctrl`` is not finite").
    """
    dead = dead | ~jnp.all(jnp.isfinite(ctrl))
    row = ctrl if force is None else jnp.concatenate([ctrl, force.astype(ctrl.dtype)])
    return jnp.where(dead, 0.0, row), dead


class WordLayout(NamedTuple):
    """Where each leaf of one environment's pytree lies in its row of 32-bit words (``to_words``)."""

    treedef: object  # jax.tree_util.PyTreeDef of the per-environment tree
    shapes: tuple  # per-environment shape of each leaf
    dtypes: tuple  # dtype name of each leaf: float32, int32, uint32 or bool
    offsets: tuple  # first word of each leaf in the row
    width: int  # words in a row


PACKED_DTYPES = ("float32", "int32", "uint32", "bool")


def word_layout(tree) -> WordLayout:
    """The ``WordLayout`` of one environment's ``tree`` (arrays, tracers or ``ShapeDtypeStruct``s, no batch axis).

    Raises:
      TypeError: a leaf's dtype is not one of ``PACKED_DTYPES``.
    """
    leaves, treedef = jax.tree.flatten(tree)
    shapes = tuple(tuple(np.shape(x)) for x in leaves)
    dtypes = tuple(np.dtype(x.dtype).name for x in leaves)
    for name in dtypes:
        if name not in PACKED_DTYPES:
            raise TypeError(f"word_layout: a leaf of dtype {name}; only {', '.join(PACKED_DTYPES)} are packed")
    sizes = [int(np.prod(shape, dtype=int)) for shape in shapes]
    offsets = tuple(int(x) for x in np.cumsum([0] + sizes[:-1])) if sizes else ()
    return WordLayout(treedef, shapes, dtypes, offsets, int(sum(sizes)))


def to_words(tree, layout: WordLayout):
    """One environment's ``tree`` as a (layout.width,) uint32 row: each value's bits unchanged (bool as 0 / 1)."""
    words = [jnp.ravel(leaf).astype(jnp.uint32) if name in ("bool", "uint32")
             else jax.lax.bitcast_convert_type(jnp.ravel(leaf), jnp.uint32)
             for leaf, name in zip(jax.tree.leaves(tree), layout.dtypes)]
    return jnp.concatenate(words) if words else jnp.zeros((0,), jnp.uint32)


def from_words(words, layout: WordLayout):
    """The pytree that ``to_words`` packed into the (layout.width,) uint32 row ``words``."""
    leaves = []
    for shape, name, offset in zip(layout.shapes, layout.dtypes, layout.offsets):
        row = words[offset:offset + int(np.prod(shape, dtype=int))]
        if name == "bool":
            leaf = row != 0
        elif name == "uint32":
            leaf = row
        else:
            leaf = jax.lax.bitcast_convert_type(row, jnp.dtype(name))
        leaves.append(leaf.reshape(shape))
    return jax.tree.unflatten(layout.treedef, leaves)


def terrain_model(mj_model, terrain: terrain_lib.Terrain, ramp_geom_ids):
    """A copy of ``mj_model`` with the ramps of one terrain.

    Args:
      mj_model: the C MjModel.
      terrain: one (unbatched) ``Terrain``.
      ramp_geom_ids: (3,) geom ids of the left, centre and right ramps (``ModelIndex.ramp_geoms``).

    Returns:
      The copy, ``geom_pos`` and ``geom_quat`` of the ramps set (``terrain.ramp_geom_poses``); its derived
      constants are not recomputed.
    """
    pos, quat = terrain_lib.ramp_geom_poses(terrain)
    model = copy.copy(mj_model)
    model.geom_pos[np.asarray(ramp_geom_ids)] = np.asarray(pos, np.float64)
    model.geom_quat[np.asarray(ramp_geom_ids)] = np.asarray(quat, np.float64)
    return model


def environment_model(mj_model, terrain: terrain_lib.Terrain, ramp_geom_ids, draw=None, addresses=None):
    """The model one environment runs on.

    Args:
      mj_model: the C MjModel.
      terrain: one (unbatched) ``Terrain``.
      ramp_geom_ids: (3,) geom ids of the ramps.
      draw: one unbatched ``Perturbation`` whose physics (``perturbations.model_fields``, the heightfield
        included) the copy takes, or None.
      addresses: the model's ``ModelAddresses`` (needed with ``draw``).

    Returns:
      A copy of ``mj_model`` with the terrain's ramps and the draw's physics, its derived constants recomputed
      (``mj_setConst``: subtree masses, the inverse weights that scale the constraints' softness, bounding boxes,
      ...).
    """
    model = terrain_model(mj_model, terrain, ramp_geom_ids)
    if draw is not None:
        model = pert.perturbed_mj_model(model, draw, addresses)
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


def _rows(tree, batch: int) -> list[tuple]:
    """Each environment's leaves of ``tree`` as one hashable key (float64 bytes)."""
    leaves = [np.ascontiguousarray(np.asarray(x)).reshape(batch, -1) for x in jax.tree.leaves(tree)]
    return [tuple(leaf[b].tobytes() for leaf in leaves) for b in range(batch)]


def _groups(keys: list) -> dict:
    """Distinct key -> the environments (an index array) that have it, in order of first appearance."""
    out: dict = {}
    for b, key in enumerate(keys):
        out.setdefault(key, []).append(b)
    return {key: np.asarray(rows) for key, rows in out.items()}


def _one(tree, b: int):
    return jax.tree.map(lambda x: np.asarray(x)[b], tree)


def _flat_callable(program, *args):
    """``program`` (a jitted function, or an object with ``compiled_for`` such as a ``CachedProgram``) for
    arguments shaped like ``args``, as a callable of their flat leaves: the call of every control step then
    skips the pytree and signature checks (0.6 ms a call for a ``CachedProgram`` at batch 512)."""
    if hasattr(program, "compiled_for"):
        return program.compiled_for(*args)[0]
    treedef = jax.tree.structure(args)
    return lambda *leaves: program(*jax.tree.unflatten(treedef, leaves))


def _join(parts):
    """The groups' arrays along the batch axis (the one array itself, not a copy, for a whole batch)."""
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


class _Group:
    """The environments ``rows`` (a slice of the batch) that ``MujocoRollout.run`` steps and controls together."""

    def __init__(self, rows: slice, inputs, block):
        self.rows, self.inputs, self.block = rows, inputs, block
        self.ids = np.arange(rows.start, rows.stop)  # for Batch.step(ids=...)
        self.input_leaves = jax.tree.leaves(inputs)
        self.advance = None  # the advance step for this group's shapes (``_flat_callable``)
        self.carry = self.out = None  # the packed HostCarry (``to_words``), the last JAX step's output block
        self.stepped = None  # the batch indices still stepped (stop_fallen); None: every row
        self.frozen = None  # indices within rows no longer stepped
        self.records: list = []


class MujocoRollout:
    """The closed loop of ``setup`` on C MuJoCo, for a batch (``run(gains, terrains)`` with leading axes).

    ``run`` returns (metrics: name -> (B,) numpy, trajectory ``StepRecord`` of (B, T, ...) numpy or None),
    the same as ``jax.vmap(rollout.make_rollout(...).run)`` does on MJX.

    Attributes:
      dt: the control period, also the physics step [s].
      num_steps: control steps of the horizon.
      model: the C MjModel the batch is built from (ramp contacts cut to ``setup.ramp_contacts``).
      warnings: MuJoCo warnings counted over the runs.
      profile: the last run's ``steps``, ``batch``, ``threads`` and seconds: ``physics_s`` (the physics call),
        ``jax_s`` (the JAX step, dispatch and compute) and ``host_s`` (the host's numpy copies).
    """

    def __init__(self, mj_model, setup: rollout.Setup, duration_s: float | None = None, record_every: int = 0,
                 perturbations: pert.PerturbationSpec | None = None, overlap: bool | None = None,
                 compile_step=None):
        """Build the loop and jit its JAX step functions (compiled on the first batch shape).

        Args:
          mj_model: the C MjModel of ``setup.robot`` (with the spec's heightfield when it has one).
          setup: the loop's ``rollout.Setup``.
          duration_s: the horizon [s] (default: the plan's length); num_steps = round(duration_s / dt).
          record_every: record a ``StepRecord`` every this many control steps (0: no trajectory).
          perturbations: the ``PerturbationSpec``, or None for the ideal robot; with it, ``run`` and ``warm_up``
            need a batch of draws.
          overlap: run the JAX step of one half of the batch beside the physics of the other (``run``); None:
            ``overlap_on()`` at each run. Bit-identical either way.
          compile_step: ``compile_step(name, fn, before_trace)`` returns the compiled callable of the vmapped
            step function ``fn`` (``name``: start, advance, record, finish or fallen; ``before_trace``: to be
            called before ``fn`` is traced), e.g. a ``store.program_cache.CachedProgram`` that a later process
            reads instead of tracing. None: ``jax.jit``.

        Raises:
          ValueError: ``record_every`` does not divide the number of steps.
        """
        duration = setup.plan.total_time if duration_s is None else duration_s
        self.dt = setup.robot_value.control_dt_s
        self.num_steps = int(round(duration / self.dt))
        if record_every and self.num_steps % record_every:
            raise ValueError(f"record_every: {record_every} must divide the number of steps {self.num_steps}")
        self.setup, self.record_every, self.spec, self.overlap = setup, record_every, perturbations, overlap
        self.model = robot.contact_model(mj_model, setup.ramp_contacts)
        self.qpos0 = rollout.initial_qpos(self.model, setup.plan, setup.robot_value)
        self.warnings = 0
        self.profile = {"steps": 0, "physics_s": 0.0, "jax_s": 0.0, "host_s": 0.0}
        self._ctrl_low = self.model.actuator_ctrlrange[:, 0].copy()
        self._ctrl_high = self.model.actuator_ctrlrange[:, 1].copy()
        self._push = perturbations is not None and perturbations.push_on
        self._addresses = pert.model_addresses(self.model) if perturbations is not None else None
        self._env_models: dict = {}  # (terrain, draw) -> environment_model, for heightfield batches
        nq, nv, nu = self.model.nq, self.model.nv, self.model.nu
        index, dt = setup.index, self.dt
        planned_x_end = float(setup.plan.torso_end[-1][0] - setup.plan.torso_start[0][0])
        start_x = float(setup.plan.torso_start[0][0])

        def split(block):
            """time [s], qpos, qvel, sensordata of one environment's input block."""
            return block[0], block[1:1 + nq], block[1 + nq:1 + nq + nv], block[1 + nq + nv:]

        if perturbations is None:
            def control(qpos, qvel, controller, step, gains, terrain):
                ctrl, controller, obs, ref = rollout.control_step(setup, qpos, qvel, controller, step * dt, gains,
                                                                  terrain)
                return ctrl, ctrl, None, controller, obs, ref

            def initial_controller(qpos, qvel, gains):
                return rollout.initial_controller_state(setup, qpos, qvel, gains)
        else:
            def control(qpos, qvel, controller, step, gains, terrain, p):
                ctrl, issued, force, controller, obs, ref = rollout.perturbed_control_step(
                    setup, perturbations, qpos, qvel, controller, step, gains, terrain, p)
                return ctrl, issued, force if self._push else None, controller, obs, ref

            def initial_controller(qpos, qvel, gains):
                return rollout.initial_perturbed_controller(setup, perturbations, qpos, qvel, gains, nu)

        def start(block, gains, terrain, *draw):
            _, qpos, qvel, _ = split(block)
            step = jnp.zeros((), jnp.int32)
            ctrl, issued, force, controller, obs, ref = control(
                qpos, qvel, initial_controller(qpos, qvel, gains), step, gains, terrain, *draw)
            out, dead = motor_block(ctrl, force, jnp.zeros((), bool))
            return HostCarry(controller, initial_metrics(), step, obs, ref, ctrl, issued, qpos, qvel,
                             jnp.zeros((), bool)), out

        def advance(carry: HostCarry, block, gains, terrain, *draw):
            time, qpos, qvel, sensordata = split(block)
            reset = ~(jnp.abs(time - (carry.step + 1) * dt) < 0.5 * dt)  # MuJoCo reset a diverged environment
            dead = carry.dead | ~jnp.all(jnp.isfinite(carry.ctrl)) | reset
            qpos = jnp.where(dead, jnp.nan, qpos)
            metrics, _ = account_step(index, carry, qpos, qvel, sensordata, setup.robot_value)
            step = carry.step + 1
            ctrl, issued, force, controller, obs, ref = control(qpos, qvel, carry.controller, step, gains, terrain,
                                                                *draw)
            out, _ = motor_block(ctrl, force, dead)
            return HostCarry(controller, metrics, step, obs, ref, ctrl, issued, qpos, qvel, dead), out

        def record(carry: HostCarry, block):
            _, qpos, qvel, sensordata = split(block)
            return tuple(account_step(index, carry, qpos, qvel, sensordata, setup.robot_value)[1])

        def finish(carry: HostCarry, skipped_steps):
            final = rollout.observation_from_state(carry.qpos, carry.qvel, index, setup.robot_value)
            metrics = carry.metrics._replace(steps=carry.metrics.steps + skipped_steps)
            return finalize_metrics(metrics, final, planned_x_end, start_x)

        def fallen(carry: HostCarry):
            return carry.metrics.fell | carry.dead

        # Between steps the carry is one (B, width) uint32 block (``to_words``): the runtime's cost for a call
        # grows with the number of output arrays, and a HostCarry has about 40 (issue 29: 0.95 -> 0.78 ms a step
        # at batch 512).
        self._layout = None  # the WordLayout of one environment's HostCarry, known once start is traced

        def start_words(block, gains, terrain, *draw):
            carry, out = start(block, gains, terrain, *draw)
            self._layout = word_layout(carry)  # at trace time: shapes and dtypes only
            return to_words(carry, self._layout), out

        def on_words(fn, returns_carry=False):
            def wrapped(words, *args):
                if self._layout is None:
                    raise RuntimeError("MujocoRollout: the start step must run before the others")
                result = fn(from_words(words, self._layout), *args)
                return (to_words(result[0], self._layout), *result[1:]) if returns_carry else result
            return wrapped

        self._start_structs = None  # the shapes of the last start call's arguments

        def ensure_layout():  # before a step function that reads the carry is traced
            if self._layout is None and self._start_structs is not None:
                jax.eval_shape(jax.vmap(start_words), *self._start_structs)

        functions = {"start": start_words, "advance": on_words(advance, returns_carry=True),
                     "record": on_words(record), "finish": on_words(finish), "fallen": on_words(fallen)}
        for name, fn in functions.items():
            setattr(self, "_" + name, jax.jit(jax.vmap(fn)) if compile_step is None else
                    compile_step(name, jax.vmap(fn), ensure_layout))

    def compilations(self) -> int:
        """The number of batch shapes the step function has been compiled for."""
        return self._advance.compilations() if hasattr(self._advance, "compilations") else self._advance._cache_size()

    def _begin(self, block, inputs):
        """The start step of one group of environments (``_start``), its argument shapes noted first."""
        self._start_structs = jax.tree.map(lambda x: jax.ShapeDtypeStruct(np.shape(x), x.dtype), (block, *inputs))
        return self._start(block, *inputs)

    # ---------------------------------------------------------------------------------- the batch's models

    def models_for(self, batch, terrains: terrain_lib.Terrain, perturbation=None):
        """Give every simulation of a batch its terrain's ramps and, when perturbed, its draw's physics.

        Per-simulation fields and ``set_const`` (module docstring), or models of its own (cached per distinct
        terrain and draw) where the draws carry heightfields. Changes ``batch`` in place.

        Args:
          batch: a ``mujoco.batch.Batch`` of this rollout's model.
          terrains: ``Terrain`` with a leading axis ``batch.nsim``.
          perturbation: a batched ``Perturbation`` (leading axis ``batch.nsim``), or None.
        """
        n = batch.nsim
        draw_on = perturbation is not None and (self.spec.model_on or self.spec.terrain_on)
        terrain_keys = _rows(terrains, n)
        draw_keys = _rows([getattr(perturbation, f) for f in pert.MODEL_DRAW_FIELDS], n) if draw_on else [()] * n
        ramps = np.asarray(self.setup.index.ramp_geoms)
        if draw_on and self.spec.terrain_on:
            models = []
            for b, key in enumerate(zip(terrain_keys, draw_keys)):
                if key not in self._env_models:
                    self._env_models[key] = environment_model(self.model, _one(terrains, b), ramps,
                                                              pert.Perturbation(*_one(perturbation, b)),
                                                              self._addresses)
                models.append(self._env_models[key])
            batch.set_models(models)
            return
        if draw_on:
            fields = {name: batch.expand(name) for name in pert.MODEL_FIELDS}
            nominal = pert.nominal_fields(self.model)
            for rows in _groups(draw_keys).values():
                draw = pert.Perturbation(*[np.asarray(x, np.float64) if np.asarray(x).dtype.kind == "f"
                                           else np.asarray(x) for x in _one(perturbation, rows[0])])
                for name, value in pert.model_fields(nominal, draw, self._addresses, np).items():
                    fields[name][rows] = np.asarray(value).reshape(fields[name].shape[1:])
        geom_pos, geom_quat = (batch.expand(name) for name in RAMP_FIELDS)
        for rows in _groups(terrain_keys).values():
            pos, quat = terrain_lib.ramp_geom_poses(_one(terrains, rows[0]))
            geom_pos[rows[:, None], ramps] = np.asarray(pos, np.float64)
            geom_quat[rows[:, None], ramps] = np.asarray(quat, np.float64)
        batch.set_const()

    def new_batch(self, gains, terrains: terrain_lib.Terrain, perturbation=None):
        """A ``mujoco.batch.Batch`` of one simulation per row of ``gains``, on ``thread_count()`` threads.

        Args:
          gains: the gain pytree, leaves (B, ...).
          terrains: ``Terrain`` with a leading axis B.
          perturbation: a batched ``Perturbation`` (B, ...), or None.

        Returns:
          The batch, with its models (``models_for``), at the start pose (``rollout.initial_qpos``), the solver's warm
          start zeroed.
        """
        n = int(np.shape(jax.tree.leaves(gains)[0])[0])
        batch = mujoco.batch.Batch(self.model, n, thread_count())
        self.models_for(batch, terrains, perturbation)
        batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        batch.bind("qpos")[:] = self.qpos0
        batch.bind("qacc_warmstart")[:] = 0.0
        return batch

    # ------------------------------------------------------------------------------------------- the loop

    def _inputs(self, gains, terrains, perturbation):
        """The JAX step's per-environment arguments after the block: gains, terrains[, draws], as numpy."""
        extra = ()
        if self.spec is not None:
            if perturbation is None:
                raise ValueError("perturbation: this rollout was built with perturbations; pass a batch of draws")
            extra = (perturbation,)
        return jax.tree.map(np.asarray, (gains, terrains, *extra))

    @staticmethod
    def _rows_of(inputs, rows: slice):
        """``inputs`` of the environments ``rows``, on the device (sliced in numpy: no program compiled)."""
        return jax.device_put(jax.tree.map(lambda x: x[rows], inputs))

    def _views(self, batch):
        """The batch's live arrays the loop reads and writes."""
        state_width = 1 + self.model.nq + self.model.nv  # time, qpos, qvel lead an mjSTATE_INTEGRATION row
        views = {"state": batch.state[:, :state_width], "sensordata": batch.bind("sensordata"),
                 "ctrl": batch.bind("ctrl")}
        if self._push:
            views["push"] = batch.bind("xfrc_applied")[:, self.setup.index.torso_body, :3]
        return views

    def _read(self, views, rows: slice, block, frozen=None, time_s: float = 0.0):
        """The JAX step's input block of the environments ``rows``: time, qpos, qvel and the sensors, as
        float32, in one copy into ``block``. ``frozen`` (indices within ``rows``): environments no longer
        stepped, whose time reads as ``time_s`` (so the step does not take them for environments MuJoCo reset)."""
        np.concatenate((views["state"][rows], views["sensordata"][rows]), axis=1, out=block, casting="same_kind")
        if frozen is not None and len(frozen):
            block[frozen, 0] = time_s
        return block  # the jitted step takes it as it is (a jnp.asarray first costs 0.3 ms at batch 512)

    def _write(self, views, rows: slice, out):
        """The JAX step's output block of the environments ``rows`` into the batch: clipped torques, and the
        push on the torso."""
        out = np.asarray(out)
        nu = self.model.nu
        np.clip(out[:, :nu], self._ctrl_low, self._ctrl_high, out=views["ctrl"][rows])
        if self._push:
            views["push"][rows] = out[:, nu:nu + 3]

    def _groups(self, n: int) -> list:
        """The row slices of a batch of ``n`` that the loop steps and controls together: the whole batch, or
        its two halves where the JAX step of one overlaps the physics of the other (``overlap_on``)."""
        overlap = overlap_on() if self.overlap is None else self.overlap
        if not overlap or n < 2:
            return [slice(0, n)]
        half = (n + 1) // 2
        return [slice(0, half), slice(half, n)]

    def warm_up(self, gains, terrains: terrain_lib.Terrain, perturbation=None):
        """Compile the JAX step functions for this batch's shape without stepping any physics.

        Args:
          gains: the gain pytree, leaves (B, ...).
          terrains: ``Terrain`` with a leading axis B.
          perturbation: a batched ``Perturbation`` (B, ...); required when built with perturbations.

        Raises:
          ValueError: the rollout was built with perturbations and ``perturbation`` is None.
        """
        inputs = self._inputs(gains, terrains, perturbation)
        n = int(np.shape(jax.tree.leaves(gains)[0])[0])
        width = 1 + self.model.nq + self.model.nv + self.model.nsensordata
        for rows in {(r.stop - r.start): r for r in self._groups(n)}.values():
            block = np.zeros((rows.stop - rows.start, width), np.float32)
            group_inputs = self._rows_of(inputs, rows)
            carry, _ = self._begin(block, group_inputs)
            carry, _ = self._advance(carry, block, *group_inputs)
            jax.block_until_ready(self._finish(carry, np.zeros((block.shape[0],), np.float32)))
            if self.record_every:
                jax.block_until_ready(self._record(carry, block))

    def run(self, gains, terrains: terrain_lib.Terrain, perturbation=None, controls_out=None,
            stop_fallen: bool = False):
        """The batch's closed loop over ``num_steps`` control steps; sets ``profile``.

        ``stop_fallen``: every ``STOP_CHECK_STEPS`` steps, the environments that have fallen (or turned
        non-finite) stop being stepped: from the fall on every criterion but ``steps`` and ``nonfinite`` stops
        accumulating (``metrics.update_metrics``), so their metrics are those of the full run, except that a
        fallen robot that would have turned non-finite later reports ``fell``. When none is left standing,
        the loop ends and the remaining steps are counted.

        With ``overlap`` (``overlap_on``) the batch runs as two halves, a control step at a time: the physics
        of one half steps while the JAX step of the other computes its next torques. Each environment sees
        the same sequence of calls as without, and the step's arithmetic does not depend on the batch's size
        (``metrics.mean_in_order``), so the results are bit-identical.

        Args:
          gains: the gain pytree, leaves (B, ...).
          terrains: ``Terrain`` with a leading axis B.
          perturbation: a batched ``Perturbation`` (B, ...); required when built with perturbations.
          controls_out: a (B, num_steps, nu) float64 array that receives the torques every environment's motors got
            at each step [N m] (for replaying them open loop), or None.
          stop_fallen: stop stepping fallen environments (above).

        Returns:
          (metrics: name -> (B,) numpy (``metrics.finalize_metrics``), trajectory: ``rollout.StepRecord`` of
          (B, T, ...) numpy with T = num_steps // record_every (fewer when ``stop_fallen`` ends the loop early), or
          None without ``record_every``).

        Raises:
          ValueError: the rollout was built with perturbations and ``perturbation`` is None.
        """
        inputs = self._inputs(gains, terrains, perturbation)
        batch = self.new_batch(gains, terrains, perturbation)
        views = self._views(batch)
        width = views["state"].shape[1] + views["sensordata"].shape[1]
        groups = [_Group(rows, self._rows_of(inputs, rows), np.empty((rows.stop - rows.start, width),
                                                                                  np.float32))
                  for rows in self._groups(batch.nsim)]
        whole = len(groups) == 1
        spent = {"physics_s": 0.0, "jax_s": 0.0, "host_s": 0.0}
        previous_handler = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(self._count_warning)
        skipped = 0  # steps not taken because every environment had fallen (stop_fallen)
        try:
            for g in groups:
                g.carry, g.out = self._begin(self._read(views, g.rows, g.block), g.inputs)
                g.out = np.asarray(g.out)
                g.advance = _flat_callable(self._advance, g.carry, g.block, *g.inputs)
            for k in range(self.num_steps):
                if stop_fallen and k and k % STOP_CHECK_STEPS == 0:
                    fallen = [np.asarray(self._fallen(g.carry)) for g in groups]
                    if all(f.all() for f in fallen):
                        skipped = self.num_steps - k
                        break
                    for g, f in zip(groups, fallen):
                        if f.any():
                            g.stepped, g.frozen = g.rows.start + np.flatnonzero(~f), np.flatnonzero(f)
                for i, g in enumerate(groups):
                    # this group's physics, then its JAX step (asynchronous); then the torques of the group
                    # before it, whose JAX step ran beside this physics (itself when the batch is whole)
                    t0 = clock.perf_counter()
                    self._write(views, g.rows, g.out)
                    if controls_out is not None:
                        controls_out[g.rows, k] = views["ctrl"][g.rows]
                    t1 = clock.perf_counter()
                    if g.stepped is None:
                        batch.step() if whole else batch.step(ids=g.ids)
                    elif len(g.stepped):
                        batch.step(ids=g.stepped)
                    t2 = clock.perf_counter()
                    block = self._read(views, g.rows, g.block, g.frozen, (k + 1) * self.dt)
                    t3 = clock.perf_counter()
                    if self.record_every and (k + 1) % self.record_every == 0:
                        g.records.append([np.asarray(x) for x in self._record(g.carry, block)])
                    g.carry, g.out = g.advance(g.carry, block, *g.input_leaves)
                    before = groups[i - 1]
                    before.out = np.asarray(before.out)  # waits for that JAX step
                    t4 = clock.perf_counter()
                    spent["host_s"] += (t1 - t0) + (t3 - t2)
                    spent["physics_s"] += t2 - t1
                    spent["jax_s"] += t4 - t3
        finally:
            mujoco.set_mju_user_warning(previous_handler)
        self.profile = {"steps": self.num_steps, "batch": batch.nsim, "threads": batch.nthread,
                        "overlap": not whole, **spent}
        parts = [jax.device_get(self._finish(g.carry, np.full((g.block.shape[0],), skipped, np.float32)))
                 for g in groups]
        metrics = {k: _join([np.asarray(part[k]) for part in parts]) for k in parts[0]}
        trajectory = None
        if self.record_every:
            per_group = [[np.stack(x, axis=1) for x in zip(*g.records)] for g in groups]
            trajectory = rollout.StepRecord(*[_join(fields) for fields in zip(*per_group)])
        return metrics, trajectory

    def _count_warning(self, message):
        self.warnings += 1
