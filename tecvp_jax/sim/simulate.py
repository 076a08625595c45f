"""Run one scenario (one rollout, one compilation) and return plain-Python metrics and a trajectory."""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import jax
import numpy as np

from tecvp_jax.model import robot
from tecvp_jax.sim import rollout
from tecvp_jax.sim.scenarios import Scenario


class SimulationResult(NamedTuple):
    metrics: dict
    trajectory: rollout.StepRecord  # numpy arrays
    wall_time_s: float
    compile_time_s: float


def to_python(value):
    value = np.asarray(value).item()
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no NaN: a criterion that did not apply is null
    return value


def simulate(scenario: Scenario, gains, record_every: int = 10, mj_model=None, backend: str = "mjx") -> SimulationResult:
    """One rollout of ``scenario`` on ``backend`` (mjx or mujoco). For mujoco, ``compile_time_s`` is the time
    to the first control step (compiling the JAX controller) and ``wall_time_s`` the rest."""
    mj_model = robot.load_mj_model() if mj_model is None else mj_model
    start = time.perf_counter()
    if backend == "mujoco":
        from tecvp_jax.sim import backend_mujoco

        run = backend_mujoco.MujocoRollout(mj_model, scenario.setup, scenario.duration_s, record_every=record_every)
        one = jax.tree.map(lambda x: np.asarray(x)[None], (gains, scenario.terrain))
        run.warm_up(*one)
        compiled_at = time.perf_counter()
        metrics, trajectory = run.run(*one)
        metrics = {k: v[0] for k, v in metrics.items()}
        trajectory = rollout.StepRecord(*[x[0] for x in trajectory])
    else:
        run = rollout.make_rollout(mj_model, scenario.setup, scenario.duration_s, record_every=record_every)
        compiled = jax.jit(run.run).lower(gains, scenario.terrain).compile()
        compiled_at = time.perf_counter()
        metrics, trajectory = compiled(gains, scenario.terrain)
        metrics = jax.block_until_ready(metrics)
    done = time.perf_counter()
    py = {k: to_python(v) for k, v in metrics.items()}
    py["fell"] = bool(py["fell"])
    py["nonfinite"] = bool(py["nonfinite"])
    from tecvp_jax.sim.metrics import STATUSES

    py["status"] = STATUSES[int(py["status"])]
    traj = rollout.StepRecord(*[np.asarray(x) for x in trajectory])
    return SimulationResult(py, traj, wall_time_s=done - compiled_at, compile_time_s=compiled_at - start)
