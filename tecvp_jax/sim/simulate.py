"""Run one scenario (one rollout, one compilation) and return plain-Python metrics, a trajectory and the
events of the rollout (``sim/events.py``).

``perturbations`` (a spec) and ``draw_index`` replay draw ``d`` of a perturbed sweep or robustness run: the
same closed loop, on the same path as ``tuning/evaluate.program`` (the model with the spec's heightfield,
the rough ground flat at the start pose's contacts, ``pert.draws`` of that draw, ``MujocoRollout(...,
perturbations=spec)`` on the mujoco backend, ``jax.vmap`` of ``rollout.make_rollout(..., perturbations=spec)``
on MJX, as a batch of one), so its metrics are that rollout's. The loop records every control step; the
returned trajectory keeps every ``record_every``-th, the events are found on all of them.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import jax
import numpy as np

from tecvp_jax.model import robot
from tecvp_jax.sim import backend_mujoco, rollout
from tecvp_jax.sim import events as events_lib
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.sim.metrics import STATUSES
from tecvp_jax.sim.scenarios import Scenario


class SimulationResult(NamedTuple):
    """One rollout's results (``simulate``).

    Attributes:
      metrics: name -> Python value (``metrics.finalize_metrics``'s names; ``status`` a ``STATUSES`` name,
        ``fell`` and ``nonfinite`` bool, a non-finite value None).
      trajectory: ``rollout.StepRecord`` of numpy arrays (T, ...), every ``record_every``-th control step.
      wall_time_s: the rollout's run time after compilation [s].
      compile_time_s: the time to the compiled program [s] (mujoco: to the warmed-up JAX controller).
      events: ``events.find_events`` of the rollout (found on every control step).
      draw: the perturbation draw it ran (numpy, unbatched), None for the ideal robot.
      run_model: the C MuJoCo model of the rollout (terrain and draw applied; for video and events).
    """
    metrics: dict
    trajectory: rollout.StepRecord  # numpy arrays, every record_every-th control step
    wall_time_s: float
    compile_time_s: float
    events: dict | None = None  # events.find_events of the rollout (every control step)
    draw: pert.Perturbation | None = None  # the perturbation draw it ran (numpy, unbatched), None: the ideal robot
    run_model: object = None  # the C MuJoCo model of the rollout (terrain and draw applied; video, events)


def to_python(value):
    """A scalar (numpy or JAX) as a Python value; a non-finite float as None (JSON has no NaN: a criterion that did
    not apply is null).
    """
    value = np.asarray(value).item()
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no NaN: a criterion that did not apply is null
    return value


def replay_model(perturbations: pert.PerturbationSpec | None = None, robot_value=None):
    """The MjModel a rollout under ``perturbations`` runs on; build the scenario on it too (its model index).

    Args:
      perturbations: the ``PerturbationSpec``, or None.
      robot_value: the ``Robot`` (default: the paper's).

    Returns:
      ``robot.load_mj_model`` of ``robot_value``, with the spec's heightfield when it has one (as
      ``evaluate.mj_model``).
    """
    heightfield = None if perturbations is None else pert.heightfield_kwargs(perturbations)
    return robot.load_mj_model(robot_value, heightfield=heightfield)


def replay_draw(mj_model, scenario: Scenario, spec: pert.PerturbationSpec, draw_index: int) -> pert.Perturbation:
    """One draw of ``spec`` for ``scenario``, as ``evaluate.program`` computes it.

    Args:
      mj_model: the model the scenario was built on (``replay_model``).
      scenario: the ``Scenario``.
      spec: the ``PerturbationSpec``.
      draw_index: the draw (0 or more).

    Returns:
      A batched ``Perturbation`` (leading axis 1) with the programs' dtypes, its rough ground flat at the start
      pose's contacts (``perturbations.start_contacts_xy``).
    """
    spots = pert.start_contacts_xy(robot.contact_model(mj_model, scenario.setup.ramp_contacts),
                                   rollout.initial_qpos(mj_model, scenario.setup.plan, scenario.setup.robot))
    return pert.draws(spec, [draw_index], spots)


def decimate(traj: rollout.StepRecord, every: int) -> rollout.StepRecord:
    """Every ``every``-th step of a trajectory recorded every step: the samples ``record_every=every`` keeps.

    Args:
      traj: a ``rollout.StepRecord``, leaves (T, ...).
      every: the decimation (1 or more).

    Returns:
      The ``rollout.StepRecord`` of steps every - 1, 2 every - 1, ..., leaves (T // every, ...).
    """
    return rollout.StepRecord(*[np.asarray(x)[every - 1::every] for x in traj])


def simulate(scenario: Scenario, gains, record_every: int = 10, mj_model=None, backend: str = "mjx",
             perturbations: pert.PerturbationSpec | None = None, draw_index: int = 0) -> SimulationResult:
    """One rollout of ``scenario``, of the ideal robot or, with ``perturbations``, of its draw ``draw_index``.

    Args:
      scenario: the ``Scenario``.
      gains: the unbatched gain pytree of ``scenario.setup.controller``.
      record_every: the returned trajectory keeps every this many control steps (1 or more).
      mj_model: the model the scenario was built on (default: ``replay_model(perturbations)`` of its robot).
      backend: "mujoco" (C MuJoCo, ``MujocoRollout``) or "mjx" (any other value runs MJX).
      perturbations: the ``PerturbationSpec``, or None for the ideal robot.
      draw_index: the draw to run under ``perturbations``.

    Returns:
      A ``SimulationResult``. For mujoco, ``compile_time_s`` is the time to the first control step (compiling
      the JAX controller) and ``wall_time_s`` the rest.
    """
    mj_model = replay_model(perturbations, scenario.setup.robot) if mj_model is None else mj_model
    draws = None if perturbations is None else replay_draw(mj_model, scenario, perturbations, draw_index)
    extra = () if draws is None else (draws,)
    start = time.perf_counter()
    if backend == "mujoco":
        run = backend_mujoco.MujocoRollout(mj_model, scenario.setup, scenario.duration_s, record_every=1,
                                           perturbations=perturbations)
        one = jax.tree.map(lambda x: np.asarray(x)[None], (gains, scenario.terrain))
        run.warm_up(*one, *extra)
        compiled_at = time.perf_counter()
        metrics, trajectory = run.run(*one, *extra)
        metrics = {k: v[0] for k, v in metrics.items()}
        trajectory = rollout.StepRecord(*[x[0] for x in trajectory])
    elif perturbations is None:
        run = rollout.make_rollout(mj_model, scenario.setup, scenario.duration_s, record_every=1)
        compiled = jax.jit(run.run).lower(gains, scenario.terrain).compile()
        compiled_at = time.perf_counter()
        metrics, trajectory = compiled(gains, scenario.terrain)
        metrics = jax.block_until_ready(metrics)
    else:  # batched like the sweep's program (jax.vmap), one row
        run = rollout.make_rollout(mj_model, scenario.setup, scenario.duration_s, record_every=1,
                                   perturbations=perturbations)
        one = jax.tree.map(lambda x: np.asarray(x)[None], (gains, scenario.terrain))
        compiled = jax.jit(jax.vmap(run.run)).lower(*one, draws).compile()
        compiled_at = time.perf_counter()
        metrics, trajectory = compiled(*one, draws)
        metrics = {k: v[0] for k, v in jax.block_until_ready(metrics).items()}
        trajectory = jax.tree.map(lambda x: x[0], trajectory)
    done = time.perf_counter()
    py = {k: to_python(v) for k, v in metrics.items()}
    py["fell"] = bool(py["fell"])
    py["nonfinite"] = bool(py["nonfinite"])
    py["status"] = STATUSES[int(py["status"])]
    full = rollout.StepRecord(*[np.asarray(x) for x in trajectory])
    draw = None if draws is None else pert.Perturbation(*[np.asarray(x)[0] for x in draws])
    model = events_lib.run_model(mj_model, scenario, perturbations, draw)
    events = events_lib.find_events(model, full, draw, scenario.setup.robot)
    return SimulationResult(py, decimate(full, record_every), wall_time_s=done - compiled_at,
                            compile_time_s=compiled_at - start, events=events, draw=draw, run_model=model)
