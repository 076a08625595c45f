"""Batched evaluation of gain sets: every (gain set, scenario, slope) is one rollout, run in chunks of
``batch_size`` through one compiled, vmapped program per scenario.

A chunk's gain sets are one array ``(batch, n)`` (``gain_space.GainLayout``) and its terrains one
``Terrain`` with a leading axis, so chunks of the same size reuse the compiled program; the last chunk is
padded (with copies of its last rollout) to the same size instead of compiling a second program, and so is
a run with fewer rollouts than ``batch_size``. Built programs and loaded models are kept in a ``ProgramCache``;
every function that reads one takes ``cache=`` and uses ``DEFAULT_CACHE`` (the process's) without it, so a
tuner's iterations and a test session's sweeps share their programs; ``compilations()`` reports how many
distinct shapes each program compiled for.

Every local device: on MJX a chunk is split over ``jax.devices()`` (``batch_sharding``: a 1-D mesh, a
``NamedSharding`` over the batch axis), so a node with N GPUs runs one chunk on all N; the chunk size is the
configured ``batch_size`` padded up to a multiple of the device count (``padded_batch_size``), still one
compiled shape. With one device nothing is placed: the program runs unsharded (``batch_sharding`` is
``None``).
"""

from __future__ import annotations

import functools
import sys
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from tecvp_jax.model import robot
from tecvp_jax.model import terrain as terrain_lib
from tecvp_jax.sim import backend_mujoco, rollout, scenarios
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.store import program_cache
from tecvp_jax.tuning import executor as executor_lib
from tecvp_jax.tuning import gain_space as gs

_COMPILE_CLOCK = {"seconds": 0.0, "listening": False}
_COMPILE_EVENTS = ("/jax/core/compile/jaxpr_trace_duration", "/jax/core/compile/jaxpr_to_mlir_module_duration",
                   "/jax/core/compile/backend_compile_duration")


def _on_event(name, seconds, **_):
    if name in _COMPILE_EVENTS:
        _COMPILE_CLOCK["seconds"] += seconds


def _start_compile_clock() -> None:
    """Count JAX's compile events from now on (once per process: a ``jax.monitoring`` listener)."""
    if not _COMPILE_CLOCK["listening"]:
        jax.monitoring.register_event_duration_secs_listener(_on_event)
        _COMPILE_CLOCK["listening"] = True


def compile_seconds() -> float:
    """Seconds this process has spent tracing, lowering and compiling JAX programs since its first call of
    ``program`` or of this function."""
    _start_compile_clock()
    return _COMPILE_CLOCK["seconds"]


def model_key(perturbations=None, robot_value=None) -> tuple:
    """The name of a robot's model with or without rough ground, as ``ProgramCache`` keys it.

    Args:
      perturbations: a ``PerturbationSpec`` (the model has its heightfield when it perturbs the terrain), or None.
      robot_value: a ``Robot`` (default: the paper's).

    Returns:
      ``(robot sha256, heightfield)``: the heightfield's sorted settings as text, or None without rough ground.
    """
    heightfield = None if perturbations is None else pert.heightfield_kwargs(perturbations)
    return robot.resolve(robot_value).sha256, None if heightfield is None else repr(sorted(heightfield.items()))


def load_model(perturbations=None, robot_value=None):
    """A new MjModel of a robot, with its rough ground (a heightfield) when ``perturbations`` perturbs the terrain.

    Args:
      perturbations: a ``PerturbationSpec``, or None (no rough ground).
      robot_value: a ``Robot`` (default: the paper's).

    Returns:
      A ``mujoco.MjModel`` of its own.
    """
    heightfield = None if perturbations is None else pert.heightfield_kwargs(perturbations)
    return robot.load_mj_model(robot.resolve(robot_value), heightfield=heightfield)


def mj_model(perturbations=None, robot_value=None, cache=None):
    """The MjModel of a robot, one per cache, robot and heightfield (shared: do not modify it).

    Args:
      perturbations: a ``PerturbationSpec``; the model has its rough ground (a heightfield) when the spec
        perturbs the terrain. ``None``: no rough ground.
      robot_value: a ``Robot`` (default: the paper's).
      cache: the ``ProgramCache`` that holds it (default ``DEFAULT_CACHE``).

    Returns:
      The cached ``mujoco.MjModel``.
    """
    return _cache(cache).model(perturbations, robot_value)


class ScenarioKey(NamedTuple):
    """The hashable name of one scenario's program: a config scenario entry's fields and the robot
    (``robot`` ``None``: the paper's robot)."""

    controller: str
    name: str
    variant: str | None
    periods: int | None
    duration_s: float | None
    robot: robot.Robot | None = None  # None: the paper's robot

    @property
    def robot_value(self) -> robot.Robot:
        """The key's robot (the paper's when ``robot`` is ``None``)."""
        return robot.resolve(self.robot)

    def cache_name(self) -> str:
        """The key as the program cache names it: the scenario's fields and the robot's digest."""
        return f"{self._replace(robot=None)!r}/robot={self.robot_value.sha256}"


class Program(NamedTuple):
    """One scenario's batch program (``program``) and what it was built from.

    ``batched(flat_gains, terrains[, draws])`` takes (B, n) flat gains, a ``Terrain`` and (with
    ``perturbations``) a ``Perturbation`` with leading axis B, and returns metric name -> (B,).
    """

    key: ScenarioKey
    scenario: scenarios.Scenario
    rollout: object  # rollout.Rollout (mjx) or backend_mujoco.MujocoRollout
    batched: object  # (flat gains (B, n), terrains[, draws]) -> metrics; mjx: a CachedProgram of jax.vmap(run)
    layout: gs.GainLayout
    backend: str = "mjx"
    perturbations: object = None  # the PerturbationSpec the program takes draws of (None: the ideal robot)
    start_contacts_xy: object = None  # (k, 2) where the rough ground stays flat (the start pose's contacts)


def scenario_key(controller: str, spec: dict, robot_value=None) -> ScenarioKey:
    """The key of a config's scenario entry for a robot.

    Args:
      controller: the controller's name (``tecvp`` or ``vmc``).
      spec: a config scenario entry (``config.Scenario``: ``name``, ``variant``, ``periods``,
        ``duration_s`` [s]).
      robot_value: a ``Robot`` (None: the paper's robot).

    Returns:
      The ``ScenarioKey``; its ``robot`` is ``None`` for the paper's robot, however it was given.
    """
    paper = robot_value is None or robot_value == robot.paper_robot()
    return ScenarioKey(controller, spec.name, spec.variant, spec.periods, spec.duration_s,
                       None if paper else robot_value)


def build_scenario(key: ScenarioKey, model) -> scenarios.Scenario:
    """The scenario that ``key`` names, on ``model``.

    Args:
      key: the scenario's key (``periods`` ``None``: the scenario's default periods).
      model: a ``mujoco.MjModel`` of the key's robot (``mj_model``).

    Returns:
      The ``scenarios.Scenario`` (setup, terrain, horizon ``duration_s`` [s]).
    """
    periods = scenarios.default_config(key.name).config_periods if key.periods is None else key.periods
    return scenarios.make_scenario(key.name, key.controller, variant=key.variant, periods=periods, mj_model=model,
                                   duration_s=key.duration_s, robot=key.robot)


def batch_sharding(devices=None):
    """A sharding that splits the leading (batch) axis over devices.

    Args:
      devices: the JAX devices (default: ``jax.devices()``).

    Returns:
      A ``NamedSharding`` over a 1-D mesh with axis ``"batch"``, or ``None`` with fewer than two devices
      (nothing to split).
    """
    devices = jax.devices() if devices is None else list(devices)
    if len(devices) < 2:
        return None
    mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))


def padded_batch_size(batch_size: int, device_count: int | None = None) -> int:
    """``batch_size`` rounded up to a multiple of ``device_count``, so that a chunk splits evenly over the devices.

    Args:
      batch_size: rollouts per chunk (>= 1).
      device_count: the devices (default: ``jax.device_count()``).

    Returns:
      The smallest multiple of ``device_count`` >= ``batch_size``.
    """
    count = jax.device_count() if device_count is None else device_count
    return -(-batch_size // count) * count


PADDINGS = ("batch", "power_of_two")


def _padded_size(rows: int, batch_size: int, pad: str) -> int:
    """The rows a chunk of ``rows`` runs: ``batch_size`` (pad ``batch``: one compiled shape) or the next power
    of two up to it (``power_of_two``: at most log2(batch_size) + 1 shapes, little padding)."""
    if pad not in PADDINGS:
        raise ValueError(f"pad: one of {', '.join(PADDINGS)}, got {pad!r}")
    return batch_size if pad == "batch" else min(batch_size, 1 << max(rows - 1, 0).bit_length())


def _pad_rows(rows: list, size: int) -> list:
    """``rows`` padded to ``size`` with copies of its last row."""
    return list(rows) + [rows[-1]] * (size - len(rows))


def stack_terrains(terrains) -> terrain_lib.Terrain:
    """One ``Terrain`` with a leading batch axis from a list of them.

    Args:
      terrains: B ``Terrain`` values of one structure and shapes.

    Returns:
      A ``Terrain`` whose leaves are numpy arrays with leading axis B.
    """
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *terrains)


def build_program(key: ScenarioKey, model, backend: str = "mjx", perturbations=None) -> Program:
    """A new batch program of one scenario on ``backend``, not yet compiled (``program`` keeps one per cache).

    Building it builds the scenario; compiling waits for the first call of ``Program.batched`` (one
    compilation per batch shape).

    Args:
      key: the scenario's key.
      model: the key's robot's ``mujoco.MjModel``, with the rough ground of ``perturbations`` (``mj_model``).
      backend: ``mjx`` (one jitted, vmapped ``lax.scan`` over the whole horizon, its batch split over the
        local devices by ``batch_sharding``) or ``mujoco`` (C MuJoCo stepping the batch with the same JAX
        controller between steps, ``backend_mujoco``).
      perturbations: a ``perturbations.PerturbationSpec``: the program takes a batch of draws as its third
        argument. ``None``: the ideal robot.

    Returns:
      The ``Program`` for ``(key, backend, perturbations)``.
    """
    sc = build_scenario(key, model)
    layout = gs.GainLayout(key.controller)
    spots = None
    if perturbations is not None:
        spots = pert.start_contacts_xy(robot.contact_model(model, sc.setup.ramp_contacts),
                                       rollout.initial_qpos(model, sc.setup.plan, sc.setup.robot))
    name = f"evaluate/{backend}/{key.cache_name()}" + ("" if perturbations is None else f"/{perturbations!r}")
    if backend == "mujoco":
        def compile_step(step_name, fn, before_trace):
            return program_cache.CachedProgram(fn, f"{name}/{step_name}", before_trace=before_trace)

        run = backend_mujoco.MujocoRollout(model, sc.setup, sc.duration_s, perturbations=perturbations,
                                           compile_step=compile_step)
        unflatten = jax.jit(jax.vmap(layout.unflatten))

        def batched(flat_gains, terrain, *draws, stop_fallen=False):
            return run.run(unflatten(flat_gains), terrain, *draws, stop_fallen=stop_fallen)[0]
    else:
        run = rollout.make_rollout(model, sc.setup, sc.duration_s, perturbations=perturbations)

        def run_flat(flat_gains, terrain, *draws):
            metrics, _ = run.run(layout.unflatten(flat_gains), terrain, *draws)
            return metrics

        batched = program_cache.CachedProgram(jax.vmap(run_flat), name, batch_sharding())
    return Program(key, sc, run, batched, layout, backend, perturbations, spots)


def program_compilations(prog: Program | None) -> int:
    """How many shapes a batch program has been compiled for (0 for ``None``: never built)."""
    if prog is None:
        return 0
    return prog.rollout.compilations() if prog.backend == "mujoco" else prog.batched.compilations()


class ProgramCache:
    """The batch programs and MjModels built in one process, each once: a tuner's iterations, a sweep's chunks
    and a test session share them through one cache (``DEFAULT_CACHE`` unless a caller passes its own).

    Programs hold compiled code and MjModels, so they do not travel: a cache pickled to another process (a Ray
    worker, ``executor.RayExecutor``) arrives as that process's ``DEFAULT_CACHE``.
    """

    def __init__(self):
        self._programs: dict = {}  # (ScenarioKey, backend, PerturbationSpec or None) -> Program
        self._models: dict = {}  # model_key -> mujoco.MjModel

    def __reduce__(self):
        return _default_cache, ()

    def model(self, perturbations=None, robot_value=None):
        """The MjModel of a robot with the rough ground of ``perturbations`` (``load_model``), loaded on first use.

        Args:
          perturbations: a ``PerturbationSpec``, or None (no rough ground).
          robot_value: a ``Robot`` (default: the paper's).

        Returns:
          The cache's ``mujoco.MjModel`` (shared: do not modify it).
        """
        key = model_key(perturbations, robot_value)
        if key not in self._models:
            self._models[key] = load_model(perturbations, robot_value)
        return self._models[key]

    def program(self, key: ScenarioKey, backend: str = "mjx", perturbations=None) -> Program:
        """The batch program of one scenario on ``backend`` (``build_program``), built on first use.

        Args:
          key, backend, perturbations: the program, as for ``build_program``.

        Returns:
          The cache's ``Program`` for ``(key, backend, perturbations)``.
        """
        _start_compile_clock()
        cache_key = (key, backend, perturbations)
        if cache_key not in self._programs:
            self._programs[cache_key] = build_program(key, self.model(perturbations, key.robot), backend,
                                                      perturbations)
        return self._programs[cache_key]

    def get(self, key: ScenarioKey, backend: str = "mjx", perturbations=None) -> Program | None:
        """The cache's program for ``(key, backend, perturbations)``, or None where it was never built."""
        return self._programs.get((key, backend, perturbations))

    def clear(self) -> None:
        """Forget every program and model (later calls build them again)."""
        self._programs.clear()
        self._models.clear()


DEFAULT_CACHE = ProgramCache()


def _default_cache() -> ProgramCache:
    """``DEFAULT_CACHE`` of the process that calls it (what a pickled ``ProgramCache`` becomes)."""
    return DEFAULT_CACHE


def _cache(cache: ProgramCache | None) -> ProgramCache:
    return DEFAULT_CACHE if cache is None else cache


def program(key: ScenarioKey, backend: str = "mjx", perturbations=None, cache=None) -> Program:
    """The compiled-on-first-use batch program of one scenario on ``backend``, shared through ``cache``.

    Building it builds the model and scenario; compiling waits for the first call of ``Program.batched``
    (one compilation per batch shape).

    Args:
      key, backend, perturbations: the program, as for ``build_program``.
      cache: the ``ProgramCache`` that keeps it (default ``DEFAULT_CACHE``: the process's).

    Returns:
      The cache's ``Program`` for ``(key, backend, perturbations)``.
    """
    return _cache(cache).program(key, backend, perturbations)


def compilations_of_executor(key: ScenarioKey, backend: str = "mjx", perturbations=None, executor=None,
                             cache=None) -> int:
    """How many shapes the scenario's batch program was compiled for where the chunks ran: in this process,
    or the most any worker of a Ray executor compiled (each builds its own programs).

    Args:
      key, backend, perturbations: the program, as for ``program``.
      executor: the executor the chunks ran on (default: a ``LocalExecutor``).
      cache: this process's ``ProgramCache`` (default ``DEFAULT_CACHE``); a Ray worker reads its own default.

    Returns:
      The count (0 where the program was never built).
    """
    executor = executor_lib.or_local(executor)
    return max(executor.on_every_worker(compilations, key, backend, perturbations, cache), default=0)


def compilations(key: ScenarioKey, backend: str = "mjx", perturbations=None, cache=None) -> int:
    """How many shapes the scenario's batch program has been compiled for in ``cache`` (default
    ``DEFAULT_CACHE``: this process's)."""
    return program_compilations(_cache(cache).get(key, backend, perturbations))


def uses_slopes(spec: dict) -> bool:
    """Whether a config scenario entry runs on every configured slope (only ``wheeled_slope`` does)."""
    return spec.name == "wheeled_slope"


def terrain_for(prog: Program, slope_deg: float) -> terrain_lib.Terrain:
    """The terrain of one rollout of ``prog`` on slope ``slope_deg`` [deg].

    Args:
      prog: the scenario's program.
      slope_deg: the ramps' slope [deg] (``wheeled_slope`` only; ignored by other scenarios).

    Returns:
      The scenario's own terrain, or for ``wheeled_slope`` its variant's ramps at ``slope_deg``, starting at
      ``scenarios.ramp_start_for_wheeled`` of the key's robot [m].
    """
    if prog.key.name != "wheeled_slope":
        return prog.scenario.terrain
    return terrain_lib.make_terrain(prog.key.variant, slope_deg, scenarios.ramp_start_for_wheeled(robot=prog.key.robot))


class Progress:
    """One status line on stderr: rollouts done, rollouts per second, time left.

    Args:
      total: the rollouts of the whole run.
      label: what the line starts with.
      enabled: ``False``: count, but write nothing.
      stream: where the line goes (default ``sys.stderr``); on a terminal it is rewritten in place, otherwise
        one line per update.
    """

    def __init__(self, total: int, label: str, enabled: bool = True, stream=None):
        self.total, self.label, self.enabled = total, label, enabled
        self.stream = stream or sys.stderr
        self.done = 0
        self.resumed = 0  # rollouts read back from a previous run (not counted in the rate)
        self.start = time.perf_counter()
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def update(self, count: int, resumed: bool = False):
        """Count ``count`` more rollouts done and write the line.

        Args:
          count: rollouts just finished.
          resumed: they were read back from a previous run: counted as done, not in the rate, and no line is
            written.
        """
        self.done += count
        if resumed:
            self.resumed += count
            return
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        rate = (self.done - self.resumed) / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        width = 24
        filled = int(width * self.done / max(self.total, 1))
        line = (f"{self.label} [{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} rollouts | "
                f"{rate:.2f} rollouts/s | elapsed {_clock(elapsed)} | left {_clock(left)}")
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        if self.tty and self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def _clock(seconds):
    if not np.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


class Evaluation(NamedTuple):
    """Per-rollout results, rows in the order gain set, scenario, slope (then draw; ``rollout_rows``).

    Attributes:
      gain_set: (R,) int64 index into the evaluated gain sets.
      scenario: (R,) int64 index into the scenario specs.
      slope_deg: (R,) float64 slope [deg] (0 for an entry without slopes).
      metrics: metric name -> (R,) numpy array (``sim/metrics.py``).
      env_steps: environment steps of every rollout, run or read back (``num_steps`` per rollout).
      chunks: chunks run or read back.
      computed_rollouts: rollouts run by this call (the rest were read back from a chunk store).
      computed_env_steps: environment steps run by this call.
      resumed_chunks: chunks read back from the chunk store instead of run.
      draw: (R,) int64 perturbation draw index of each rollout (None: no perturbations).
    """

    gain_set: np.ndarray  # (R,) index into the evaluated gain sets
    scenario: np.ndarray  # (R,) index into the scenario specs
    slope_deg: np.ndarray  # (R,)
    metrics: dict  # name -> (R,) numpy
    env_steps: int
    chunks: int
    computed_rollouts: int  # rollouts run by this call (the rest were read back from a chunk store)
    computed_env_steps: int
    resumed_chunks: int  # chunks read back from the chunk store instead of run
    draw: np.ndarray | None = None  # (R,) perturbation draw index of each rollout (None: no perturbations)


def rollout_rows(num_gain_sets: int, scenario_specs: list, slopes: list, samples: int = 0):
    """Every rollout of an evaluation, in row order.

    Args:
      num_gain_sets: G.
      scenario_specs: the config's scenario entries.
      slopes: the slopes [deg] of a ``wheeled_slope`` entry (other entries run once, at slope 0).
      samples: perturbation draws per (gain set, scenario, slope), the same draws for every gain set
        (0: no perturbations).

    Returns:
      A list of ``(gain set, scenario index, slope [deg])``, or with ``samples`` ``(gain set, scenario index,
      slope [deg], draw)``, ordered by gain set, scenario, slope, draw.
    """
    rows = []
    for g in range(num_gain_sets):
        for s, spec in enumerate(scenario_specs):
            for slope in (slopes if uses_slopes(spec) else [0.0]):
                if samples:
                    rows.extend((g, s, float(slope), d) for d in range(samples))
                else:
                    rows.append((g, s, float(slope)))
    return rows


def chunk_plan(num_gain_sets: int, scenario_specs: list, slopes: list, batch_size: int, samples: int = 0) -> list:
    """The fixed order of chunks: ``[(scenario index, chunk index, row indices)]``.

    Args:
      num_gain_sets, scenario_specs, slopes, samples: the rollouts, as for ``rollout_rows``.
      batch_size: the most rows of a chunk.

    Returns:
      The chunks, scenario by scenario, each at most ``batch_size`` rows of one scenario: its index, its
      index within the scenario, and its (rows,) int64 indices into ``rollout_rows``.
    """
    rows = rollout_rows(num_gain_sets, scenario_specs, slopes, samples)
    plan = []
    for s in range(len(scenario_specs)):
        mine = [i for i, r in enumerate(rows) if r[1] == s]
        for c, start in enumerate(range(0, len(mine), batch_size)):
            plan.append((s, c, np.array(mine[start:start + batch_size], np.int64)))
    return plan


class ChunkTask(NamedTuple):
    """Everything one chunk's rollouts need, ready to run anywhere (``run_chunk``): the scenario's program by
    name and the chunk's inputs as NumPy arrays, padded to the chunk size with copies of the last row."""

    key: ScenarioKey
    backend: str
    perturbations: object  # PerturbationSpec or None
    gains: np.ndarray  # (B, n) float32 flat gains
    terrain: terrain_lib.Terrain  # leading axis B
    draws: object  # batched Perturbation (leading axis B) or None
    rows: int  # how many of the B rows are the chunk's own (the rest is padding)
    stop_fallen: bool = False  # mujoco backend: fallen rollouts stop being stepped (backend_mujoco.run)


def run_chunk(task: ChunkTask, cache=None) -> dict:
    """The metrics of one chunk, computed by its scenario's program in this process (built on first use).

    On MJX the rows are padded further to a multiple of this process's devices (``padded_batch_size``).

    Args:
      task: the chunk (its inputs already padded to the chunk size).
      cache: the ``ProgramCache`` of the program (default ``DEFAULT_CACHE``: this process's).

    Returns:
      metric name -> (task.rows,) NumPy array: the chunk's own rows, padding dropped.
    """
    prog = program(task.key, task.backend, task.perturbations, cache=cache)
    gains, terrain, draws = task.gains, task.terrain, task.draws
    size = padded_batch_size(len(gains)) if task.backend == "mjx" else len(gains)
    if size != len(gains):
        pad = _pad_rows(list(range(len(gains))), size)
        gains, terrain = gains[pad], jax.tree.map(lambda x: np.asarray(x)[pad], terrain)
        draws = None if draws is None else jax.tree.map(lambda x: np.asarray(x)[pad], draws)
    extra = () if draws is None else (draws,)
    if task.backend == "mujoco" and task.stop_fallen:
        metrics = prog.batched(jnp.asarray(gains), terrain, *extra, stop_fallen=True)
    else:
        metrics = jax.device_get(prog.batched(jnp.asarray(gains), terrain, *extra))
    return {k: np.asarray(v)[:task.rows] for k, v in metrics.items()}


def _chunk_runner(cache):
    """``run_chunk`` on ``cache`` (itself where ``cache`` is None: the default cache of whichever process runs it)."""
    return run_chunk if cache is None else functools.partial(run_chunk, cache=cache)


def evaluate(controller: str, scenario_specs: list, slopes: list, flat_gains: np.ndarray, batch_size: int,
             progress: Progress | None = None, backend: str = "mjx", store=None, perturbations=None,
             executor=None, draw_spec=None, draw_offset: int = 0, robot_value=None, stop_fallen: bool = False,
             pad: str = "batch", cache=None) -> Evaluation:
    """Run every gain set on every scenario and (for wheeled_slope) slope, and on each perturbation draw.

    Rollouts are in ``rollout_rows`` order and run in the chunks of ``chunk_plan``; the results are the same on
    any executor.

    Args:
      controller: the gains' controller (``tecvp`` or ``vmc``).
      scenario_specs: the config's scenario entries (``config.Scenario``).
      slopes: the slopes of a ``wheeled_slope`` entry [deg].
      flat_gains: (G, n) flat gain sets (``gain_space.GainLayout``), run as float32.
      batch_size: the most rollouts of a chunk.
      progress: updated after each chunk (None: nothing reported).
      backend: ``mjx`` or ``mujoco`` (``program``).
      store: a ``chunk_store.ChunkFolder``: each chunk it already holds is read back instead of run, and each
        chunk run is saved to it as soon as it is done (a resumable sweep). None: nothing stored.
      perturbations: a ``PerturbationSpec``: each (gain set, scenario, slope) runs on ``samples`` draws.
        None: the ideal robot, one rollout each.
      executor: where the chunks run (an ``executor.LocalExecutor`` or ``RayExecutor``; default: a
        ``LocalExecutor``, this process).
      draw_spec: other draws through the same compiled program (the same ranges, its own ``samples`` and
        ``seed``: a tuner's validation and test draws); default ``perturbations``.
      draw_offset: the draws are ``draw_offset .. draw_offset + samples - 1`` of ``draw_spec``'s seed
        (``Evaluation.draw`` records them); default 0.
      robot_value: the robot (a ``Robot``; default: the paper's).
      stop_fallen: mujoco backend: fallen rollouts stop costing physics (``backend_mujoco`` run; their metrics
        are the full run's).
      pad: how a chunk shorter than ``batch_size`` is padded: to ``batch_size`` (``batch``: one compiled shape
        per scenario) or to the next power of two (``power_of_two``: at most ceil(log2(batch_size)) + 1
        shapes, for runs of chunks of many sizes: a race's rungs).
      cache: the ``ProgramCache`` of the programs (default ``DEFAULT_CACHE``); chunks that run in another process
        (a Ray worker) use that process's default.

    Returns:
      The ``Evaluation`` of every rollout.

    Raises:
      ExecutorError: on a Ray executor, a chunk or the cluster failed (``RayExecutor.map``).
    """
    executor = executor_lib.or_local(executor)
    flat_gains = np.asarray(flat_gains, np.float32)
    draw_spec = perturbations if draw_spec is None else draw_spec
    samples = 0 if perturbations is None else draw_spec.samples
    rows = rollout_rows(len(flat_gains), scenario_specs, slopes, samples)
    results = [None] * len(rows)
    env_steps, chunks, terrains = 0, 0, {}
    computed_rollouts, computed_env_steps, resumed_chunks = 0, 0, 0
    todo = []

    def place(chunk, metrics, steps, resumed):
        nonlocal env_steps, chunks
        for j, i in enumerate(chunk):
            results[i] = {k: v[j] for k, v in metrics.items()}
        env_steps += steps
        chunks += 1
        if progress is not None:
            progress.update(len(chunk), resumed=resumed)

    for s, c, chunk in chunk_plan(len(flat_gains), scenario_specs, slopes, batch_size, samples):
        done = None if store is None else store.load(s, c, chunk)
        if done is None:
            todo.append((s, c, chunk))
        else:
            resumed_chunks += 1
            place(chunk, *done, resumed=True)

    def tasks():
        for s, c, chunk in todo:
            prog = program(scenario_key(controller, scenario_specs[s], robot_value), backend,
                           perturbations, cache=cache)  # built, not compiled
            padded = _pad_rows(chunk, _padded_size(len(chunk), batch_size, pad))  # one shape per scenario, or a few
            for i in padded:
                if (s, rows[i][2]) not in terrains:
                    terrains[(s, rows[i][2])] = terrain_for(prog, rows[i][2])
            draws = None
            if perturbations is not None:
                draws = pert.draws(draw_spec, [rows[i][3] + draw_offset for i in padded], prog.start_contacts_xy)
            yield (s, c, chunk, prog.rollout.num_steps), ChunkTask(
                prog.key, backend, perturbations, flat_gains[[rows[i][0] for i in padded]],
                stack_terrains([terrains[(s, rows[i][2])] for i in padded]), draws, len(chunk), stop_fallen)

    for (s, c, chunk, num_steps), metrics in executor.map(_chunk_runner(cache), tasks()):
        steps = len(chunk) * num_steps
        computed_rollouts += len(chunk)
        computed_env_steps += steps
        if store is not None:
            store.save(s, c, chunk, metrics, steps)
        place(chunk, metrics, steps, resumed=False)
    names = list(results[0]) if results else []
    return Evaluation(
        gain_set=np.array([r[0] for r in rows], np.int64),
        scenario=np.array([r[1] for r in rows], np.int64),
        slope_deg=np.array([r[2] for r in rows], np.float64),
        metrics={k: np.array([res[k] for res in results]) for k in names},
        env_steps=env_steps, chunks=chunks, computed_rollouts=computed_rollouts,
        computed_env_steps=computed_env_steps, resumed_chunks=resumed_chunks,
        draw=np.array([r[3] + draw_offset for r in rows], np.int64) if samples else None)


def evaluate_rows(prog: Program, flat_gains: np.ndarray, terrains: list, draws, batch_size: int,
                  executor=None, stop_fallen: bool = False, pad: str = "batch", cache=None) -> dict:
    """Run arbitrary rollouts through one scenario's program.

    Row i has gains ``flat_gains[i]``, terrain ``terrains[i]`` and, for a perturbed program, draw i of
    ``draws``. They run in chunks of ``batch_size`` (the last padded), so one compiled shape serves them all.

    Args:
      prog: the scenario's program (``program``, from ``cache``).
      flat_gains: (R, n) flat gain sets, run as float32.
      terrains: R ``Terrain`` values, one per row.
      draws: a batched ``Perturbation`` with leading axis R, for a perturbed program; ``None`` otherwise.
      batch_size: the most rows of a chunk.
      executor: where the chunks run (default: a ``LocalExecutor``, this process).
      stop_fallen: mujoco backend: fallen rollouts stop being stepped.
      pad: ``batch`` or ``power_of_two``, as for ``evaluate``.
      cache: the ``ProgramCache`` that holds ``prog`` (default ``DEFAULT_CACHE``), as for ``evaluate``.

    Returns:
      metric name -> (R,) NumPy array, rows in order.

    Raises:
      ExecutorError: on a Ray executor, a chunk or the cluster failed (``RayExecutor.map``).
    """
    executor = executor_lib.or_local(executor)
    flat_gains = np.asarray(flat_gains, np.float32)
    total = len(flat_gains)

    def tasks():
        for start in range(0, total, batch_size):
            rows = list(range(start, min(start + batch_size, total)))
            padded = _pad_rows(rows, _padded_size(len(rows), batch_size, pad))
            chunk_draws = None if draws is None else jax.tree.map(lambda x: np.asarray(x)[padded], draws)
            yield start, ChunkTask(prog.key, prog.backend, prog.perturbations, flat_gains[padded],
                                   stack_terrains([terrains[i] for i in padded]), chunk_draws, len(rows),
                                   stop_fallen)

    parts = dict(executor.map(_chunk_runner(cache), tasks()))
    out: dict = {}
    for start in sorted(parts):
        for k, v in parts[start].items():
            out.setdefault(k, []).append(v)
    return {k: np.concatenate(v) for k, v in out.items()}


def repeated(evaluation: Evaluation, sources) -> Evaluation:
    """The evaluation of gain sets picked from another, repeats allowed.

    Args:
      evaluation: an evaluation of some gain sets.
      sources: (G',) int indices into ``evaluation``'s gain sets.

    Returns:
      An ``Evaluation`` whose gain set g is a copy of the rows of ``sources[g]`` (counts unchanged).
    """
    picks = [np.flatnonzero(evaluation.gain_set == src) for src in sources]
    rows = np.concatenate(picks)
    gain = np.concatenate([np.full(len(p), g, np.int64) for g, p in enumerate(picks)])
    return evaluation._replace(gain_set=gain, scenario=evaluation.scenario[rows], slope_deg=evaluation.slope_deg[rows],
                               metrics={k: np.asarray(v)[rows] for k, v in evaluation.metrics.items()},
                               draw=None if evaluation.draw is None else evaluation.draw[rows])


def per_gain_set(evaluation: Evaluation, values: np.ndarray, num_gain_sets: int, reduce) -> np.ndarray:
    """Reduce per-rollout ``values`` to one value per gain set with ``reduce`` (np.mean, np.max, ...).

    Args:
      evaluation: the evaluation whose ``gain_set`` (R,) groups the rows.
      values: (R,) per-rollout values.
      num_gain_sets: G.
      reduce: function of a 1-D array -> scalar.

    Returns:
      (G,) array of the reduced values.
    """
    return np.array([reduce(values[evaluation.gain_set == g]) for g in range(num_gain_sets)])
