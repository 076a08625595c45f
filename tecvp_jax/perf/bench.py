"""``tecvp bench``: speed of every path, measured side by side in one run, on one scenario.

Scenario: the tripod gait on flat ground (``scenarios.make_scenario("tripod", periods=1)``) with the
default (``tuned``) gains, each rollout a slightly different stiffness so no two rows are the same input.
Sections (each a function returning a dict; ``run_bench`` gathers them into one JSON document):

- ``mjx``: closed-loop MJX rollouts (``rollout.make_rollout``, jitted and vmapped) at several batch sizes:
  env-steps per second (control steps of 1 ms), timed after compilation;
- ``startup``: in fresh subprocesses, the default sweep program's cold compile (empty caches) and its warm
  start (the persistent compilation cache and the program cache of ``program_cache`` filled), both measured
  to "program ready, before the first rollout" from the process's start: on the default sweep's own backend
  (``mujoco``: the JAX step functions) and, beside it, the same scenario's MJX program;
- ``mujoco``: the ``mujoco`` backend (``backend_mujoco``: C MuJoCo for the batch, one thread per core, the
  jitted JAX controller between steps) at several batch sizes;
- ``perturbations``: the ``mujoco`` backend's env-steps/s with and without a realistic perturbation set;
- ``peer``: the single-environment NumPy controller driving C MuJoCo ``mj_step`` in a Python loop
  (``peer.run_numpy_peer``), the program a user would otherwise write; every path's ratio to it;
- ``controller``: the jitted, vmapped TeCVP and VMC tripod stance steps alone (``controller_cost``), beside the
  paper's run times (VMC 0.2967 s, TeCVP 0.2216 s per gait period);
- ``operations``: multiplications and additions counted from the jaxprs (``opcount``) beside Tables 1-2;
- ``closed_loop``: the ``mujoco`` backend's closed loop beside the bare stepping of the same motion (its own
  recorded torques): one open-loop ``mujoco.rollout`` call of all the steps, and ``mujoco.batch`` stepped one
  call a step (the limit of a closed loop), interleaved repeats; and the closed loop's time per step split
  into physics, JAX and host at batch 256 and 512;
- ``overlap``: the spare-core proxy of the overlapped loop (physics on one thread, the JAX step of one half
  beside the physics of the other) against the same loop in sequence and the bare open-loop rollout on one
  thread, interleaved repeats, and whether the two loops' metrics are bit-identical;
- ``devices``: the MJX sweep program on one and on two forced host devices
  (``--xla_force_host_platform_device_count``, a subprocess each), the chunk split over the devices;
- ``memory``: peak resident memory of one sweep chunk (in a subprocess each), at one horizon and twice it.

``targets`` states each threshold (``TARGETS``) and whether this run met it. The numbers are this
machine's; the JSON records the machine (CPU model, cores, memory) and the package versions.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

FULL = {"mjx_batches": [1, 64, 256, 1024], "mjx_steps": 500, "mujoco_batches": [1, 64, 512],
        "mujoco_steps": 500, "peer_steps": 1000, "controller_batch": 4096, "memory_batch": 1024,
        "memory_steps": 250, "perturbation_batch": 512, "perturbation_steps": 500, "closed_loop_batch": 512,
        "closed_loop_steps": 500, "closed_loop_repeats": 5, "devices_batch": 64, "devices_steps": 250,
        "ray_batch": 256, "ray_steps": 500, "ray_chunks": 8}
QUICK = {"mjx_batches": [1, 256], "mjx_steps": 100, "mujoco_batches": [64, 512], "mujoco_steps": 200,
         "peer_steps": 300, "controller_batch": 1024, "memory_batch": 256, "memory_steps": 50,
         "perturbation_batch": 256, "perturbation_steps": 200, "closed_loop_batch": 512, "closed_loop_steps": 200,
         "closed_loop_repeats": 3, "devices_batch": 64, "devices_steps": 100, "ray_batch": 128, "ray_steps": 200,
         "ray_chunks": 8}
# issue 4's thresholds, with issue 29's where it raised them: the warm start (5 -> 3 s) and the closed loop
# against the bare open-loop rollout (0.75 -> 0.80), and the overlapped loop in the spare-core proxy (>= 0.90);
# cold compile <= 30 s and perturbed >= 0.80x nominal were both
TARGETS = {"mjx_env_steps_per_s": 8000.0, "mjx_min_batch": 256, "mujoco_env_steps_per_s": 50000.0,
           "mujoco_batch": 512, "mujoco_over_peer": 5.0, "cold_compile_s": 30.0, "warm_start_s": 3.0,
           "memory_horizon_ratio": 0.10, "perturbed_over_nominal": 0.8, "closed_loop_over_open_loop": 0.80,
           "overlap_over_open_loop": 0.90, "ray_over_local": 0.8}


def machine() -> dict:
    """What the benchmark ran on.

    Returns:
      ``{"cpu": model name, "cores": backend_mujoco.thread_count(), "memory_gib": physical memory [GiB] or None,
      "platform": platform.platform(), "jax_backend": jax.default_backend()}``.
    """
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            names = [line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    memory_gib = None
    try:
        memory_gib = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError, AttributeError):
        pass
    from tecvp_jax.sim import backend_mujoco  # lazy: bench's subprocess probes time their own imports

    return {"cpu": cpu, "cores": backend_mujoco.thread_count(), "memory_gib": memory_gib,
            "platform": platform.platform(), "jax_backend": _jax_backend()}


def _jax_backend():
    import jax  # lazy: bench's subprocess probes time their own imports

    return jax.default_backend()


def _tripod(duration_s: float, mj_model=None):
    from tecvp_jax.sim import scenarios  # lazy: bench's subprocess probes time their own imports

    return scenarios.make_scenario("tripod", "tecvp", periods=1, mj_model=mj_model, duration_s=duration_s)


def _gain_batch(batch: int):
    """The tuned gains, with the stance stiffness spread by +-0.5 % over the batch (distinct inputs)."""
    import jax  # lazy: bench's subprocess probes time their own imports
    import jax.numpy as jnp  # lazy: bench's subprocess probes time their own imports

    from tecvp_jax.control import gains  # lazy: bench's subprocess probes time their own imports

    base = gains.tuned_gains()
    scale = jnp.linspace(0.995, 1.005, batch) if batch > 1 else jnp.ones(1)
    return jax.vmap(lambda s: base._replace(stance=base.stance._replace(Kk=base.stance.Kk * s)))(scale)


def _terrain_batch(terrain, batch: int):
    import jax  # lazy: bench's subprocess probes time their own imports

    return jax.tree.map(lambda x: np.stack([np.asarray(x)] * batch), terrain)


def mjx_section(batches, steps: int, progress=print) -> dict:
    """The ``mjx`` section: closed-loop MJX tripod rollouts, ``jax.jit(jax.vmap(...))``, at each batch size.

    Each batch is compiled first (``lower().compile()``, which the persistent compilation cache may answer) and
    then timed over one call.

    Args:
      batches: the batch sizes (rollouts per call).
      steps: control steps per rollout.
      progress: called with each line of progress text (default ``print``).

    Returns:
      ``{"scenario": text, "rows": [{batch, steps, wall_s, env_steps_per_s, compile_s, standing}] per batch}``:
      ``wall_s`` [s] of the timed call, ``compile_s`` [s], ``standing`` the rollouts that did not fall.
    """
    import jax  # lazy: bench's subprocess probes time their own imports

    from tecvp_jax.model import robot  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.sim import rollout  # lazy: bench's subprocess probes time their own imports

    model = robot.load_mj_model()
    sc = _tripod(steps * robot.paper_robot().control_dt_s, model)
    run = rollout.make_rollout(model, sc.setup, sc.duration_s)
    program = jax.jit(jax.vmap(lambda g, t: run.run(g, t)[0]))
    rows = []
    for batch in batches:
        g, t = _gain_batch(batch), _terrain_batch(sc.terrain, batch)
        start = time.perf_counter()
        compiled = program.lower(g, t).compile()
        compiled_s = time.perf_counter() - start
        start = time.perf_counter()
        metrics = jax.block_until_ready(compiled(g, t))
        wall = time.perf_counter() - start
        ok = int(np.sum(~np.asarray(metrics["fell"])))
        rows.append({"batch": batch, "steps": steps, "wall_s": wall, "env_steps_per_s": batch * steps / wall,
                     "compile_s": compiled_s, "standing": ok})
        progress(f"  mjx batch {batch:5d}: {batch * steps / wall:9.0f} env-steps/s ({wall:.1f} s; compile "
                 f"{compiled_s:.1f} s, may be served by the persistent cache)")
    return {"scenario": "tripod, 1 period, flat, tuned gains", "rows": rows}


def mujoco_section(batches, steps: int, progress=print) -> dict:
    """The ``mujoco`` section: the ``mujoco`` backend (``backend_mujoco.MujocoRollout``) at each batch size.

    Args:
      batches: the batch sizes (rollouts per call).
      steps: control steps per rollout.
      progress: called with each line of progress text (default ``print``).

    Returns:
      ``{"threads": C MuJoCo threads, "rows": [{batch, steps, wall_s, env_steps_per_s, compile_s, standing}]
      per batch}``: ``wall_s`` [s] of one run after ``warm_up``, ``compile_s`` [s] the warm-up (the JAX
      controller's compile).
    """
    from tecvp_jax.model import robot  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.sim import backend_mujoco  # lazy: bench's subprocess probes time their own imports

    model = robot.load_mj_model()
    sc = _tripod(steps * robot.paper_robot().control_dt_s, model)
    run = backend_mujoco.MujocoRollout(model, sc.setup, sc.duration_s)
    rows = []
    for batch in batches:
        g, t = _gain_batch(batch), _terrain_batch(sc.terrain, batch)
        start = time.perf_counter()
        run.warm_up(g, t)
        compiled_s = time.perf_counter() - start
        start = time.perf_counter()
        metrics, _ = run.run(g, t)
        wall = time.perf_counter() - start
        rows.append({"batch": batch, "steps": steps, "wall_s": wall, "env_steps_per_s": batch * steps / wall,
                     "compile_s": compiled_s, "standing": int(np.sum(~metrics["fell"].astype(bool)))})
        progress(f"  mujoco batch {batch:5d}: {batch * steps / wall:9.0f} env-steps/s ({wall:.1f} s; JAX "
                 f"controller compile {compiled_s:.1f} s)")
    return {"threads": backend_mujoco.thread_count(), "rows": rows}


def peer_section(steps: int, progress=print) -> dict:
    """The ``peer`` section: the NumPy TeCVP controller on C MuJoCo, one environment (``peer.run_numpy_peer``).

    Args:
      steps: control steps of the run.
      progress: called with each line of progress text (default ``print``).

    Returns:
      ``{"steps", "env_steps_per_s", "wall_s" [s], "note"}`` of the fastest of three runs.
    """
    from tecvp_jax.control import gains  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.model import robot  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.perf import peer  # lazy: bench's subprocess probes time their own imports

    model = robot.load_mj_model()
    sc = _tripod(steps * robot.paper_robot().control_dt_s, model)
    best = None
    for _ in range(3):  # best of three: the loop is short and this machine's load varies
        result = peer.run_numpy_peer(sc, gains.tuned_gains(), mj_model=model, num_steps=steps)
        best = result if best is None or result.env_steps_per_s > best.env_steps_per_s else best
    progress(f"  numpy peer, 1 env: {best.env_steps_per_s:9.0f} env-steps/s (best of 3, {steps} steps)")
    return {"steps": steps, "env_steps_per_s": best.env_steps_per_s, "wall_s": best.wall_s,
            "note": "NumPy TeCVP controller + mujoco.mj_step in a Python loop, one environment; the planner's "
                    "reference precomputed (not timed)"}


def controller_section(batch: int, progress=print) -> dict:
    """The ``controller`` section: TeCVP's and VMC's tripod stance steps alone.

    Args:
      batch: states per vmapped call.
      progress: called with each line of progress text (default ``print``).

    Returns:
      ``controller_cost.controller_eval_rates(batch=batch)``.
    """
    from tecvp_jax.perf import controller_cost  # lazy: bench's subprocess probes time their own imports

    rates = controller_cost.controller_eval_rates(batch=batch)
    progress(f"  controller only, batch {batch}: TeCVP {rates['tecvp_evals_per_s']:.3g} evals/s, VMC "
             f"{rates['vmc_evals_per_s']:.3g} evals/s; time TeCVP/VMC {rates['time_ratio_tecvp_over_vmc']:.3f} "
             f"(paper {rates['paper_time_ratio_tecvp_over_vmc']:.3f})")
    return rates


def operations_section(progress=print) -> dict:
    """The ``operations`` section: multiplications and additions of the stance steps (``opcount``).

    Args:
      progress: called with each line of progress text (default ``print``).

    Returns:
      ``{"tecvp_per_leg": {multiplications, additions}, "vmc_tripod": {multiplications, additions},
      "paper_tecvp_per_leg": [mult, add], "paper_vmc_tripod": [mult, add], "markdown": the per-stage report}``.
    """
    from tecvp_jax.perf import opcount  # lazy: bench's subprocess probes time their own imports

    report = opcount.stance_operation_report()
    leg = opcount.tecvp_stance_leg_count()
    vmc = opcount.vmc_tripod_count()
    paper = opcount.paper_tables()
    out = {"tecvp_per_leg": {"multiplications": leg.multiplications, "additions": leg.additions},
           "vmc_tripod": {"multiplications": vmc.multiplications, "additions": vmc.additions},
           "paper_tecvp_per_leg": list(paper["table1_tecvp_stance_per_leg"]["total"]),
           "paper_vmc_tripod": list(paper["table2_vmc_main_process"]["total"]),
           "markdown": report["markdown"]}
    progress(f"  operations: TeCVP per leg {leg.multiplications} mult / {leg.additions} add (paper "
             f"{out['paper_tecvp_per_leg'][0]}/{out['paper_tecvp_per_leg'][1]}); VMC tripod {vmc.multiplications}"
             f" / {vmc.additions} (paper {out['paper_vmc_tripod'][0]}/{out['paper_vmc_tripod'][1]})")
    return out


# ------------------------------------------------------------------------------- subprocess probes

def _probe(args, env_update=None, timeout=900) -> dict:
    env = dict(os.environ)
    env.update(env_update or {})
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "tecvp_jax.perf.bench", *args], capture_output=True, text=True,
                          env=env, timeout=timeout)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"bench probe {args} failed: {proc.stderr.strip().splitlines()[-1:]}")
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    result["process_wall_s"] = wall
    return result


def _startup_probe(backend: str | None = None) -> dict:
    """In this (fresh) process: build the default sweep's program on ``backend`` (default: the default sweep
    config's own, ``mujoco``) and compile it for the config's batch, timing from start. ``mujoco``: the JAX
    step functions of ``backend_mujoco`` (start, advance, finish) that every sweep chunk calls; ``mjx``: the
    whole-horizon program (``program_cache.CachedProgram``)."""
    started = time.perf_counter()
    import jax  # lazy: bench's subprocess probes time their own imports
    import jax.numpy as jnp  # lazy: bench's subprocess probes time their own imports

    from tecvp_jax.sim import perturbations as pert  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.tuning import evaluate as ev  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.tuning import experiment  # lazy: bench's subprocess probes time their own imports

    imported = time.perf_counter()
    exp, _ = experiment.load_config(None)
    cfg = exp.config
    backend = backend or cfg.backend
    spec = exp.perturbation_spec
    prog = ev.program(ev.scenario_key(cfg.controller, cfg.scenarios[0]), backend, spec)
    flat = np.stack([prog.layout.flatten(exp.reference_gains)] * cfg.batch_size).astype(np.float32)
    terrain = ev.stack_terrains([prog.scenario.terrain] * cfg.batch_size)
    extra = () if spec is None else (pert.draws(spec, [0] * cfg.batch_size, prog.start_contacts_xy),)
    built = time.perf_counter()
    if backend == "mujoco":
        prog.rollout.warm_up(jax.vmap(prog.layout.unflatten)(jnp.asarray(flat)), terrain, *extra)
        from_cache = None  # its steps are plain jax.jit: the compilation cache answers XLA, tracing is redone
    else:
        prog.batched.compiled_for(jnp.asarray(flat), terrain, *extra)
        from_cache = prog.batched.loaded_from_cache > 0
    ready = time.perf_counter()
    return {"backend": backend, "import_s": imported - started, "build_s": built - imported,
            "ready_s": ready - started, "since_import_s": ready - imported, "program_from_cache": from_cache,
            "batch": cfg.batch_size}


def startup_section(progress=print) -> dict:
    """The ``startup`` section: cold compile (empty caches) and warm start (both caches filled by the cold run).

    Each is a fresh subprocess (``--startup-probe``) with its own temporary compilation and program caches.

    Args:
      progress: called with each line of progress text (default ``print``).

    Returns:
      ``{"cold", "warm"}``: the default sweep's own program (its config's backend); ``"mjx": {"cold", "warm"}``:
      the same scenario's MJX program; ``"program"``: what was compiled, in words. Each probe is
      ``{backend, import_s, build_s, ready_s, since_import_s, program_from_cache, batch, process_wall_s}``
      [s] (``ready_s`` from the process's start, ``since_import_s`` from the end of importing).

    Raises:
      RuntimeError: a probe subprocess failed (its last line of stderr).
    """
    out = {}
    for name, backend in (("default", None), ("mjx", "mjx")):
        with tempfile.TemporaryDirectory(prefix="tecvp-bench-cache-") as folder:
            env = {"JAX_COMPILATION_CACHE_DIR": os.path.join(folder, "jax"),
                   "TECVP_PROGRAM_CACHE_DIR": os.path.join(folder, "programs"), "TECVP_COMPILATION_CACHE": "1"}
            args = ["--startup-probe"] + ([backend] if backend else [])
            cold, warm = _probe(args, env), _probe(args, env)
        progress(f"  startup, default sweep program on {cold['backend']}: cold {cold['ready_s']:.1f} s to ready "
                 f"(import {cold['import_s']:.1f} s), warm {warm['ready_s']:.1f} s (import {warm['import_s']:.1f} s)")
        if name == "default":
            out.update(cold=cold, warm=warm)
        else:
            out["mjx"] = {"cold": cold, "warm": warm}
    out["program"] = (f"default sweep (tripod, 1 period, perturbation draws), batch {out['cold']['batch']}, on "
                      f"{out['cold']['backend']} (its config's backend); beside it the same program on MJX")
    return out


def perturbation_section(batch: int, steps: int, progress=print, samples: int = 8, repeats: int = 5) -> dict:
    """The cost of perturbations on the ``mujoco`` backend, as a sweep meets it: one batch of tripod rollouts,
    ``batch / samples`` gain sets (stiffnesses around ``tuned``) on ``samples`` common draws of
    ``defaults.default_robustness_config()``'s realistic set (noise on every sensor, 0-2 ms of latency, payload,
    friction, a push: every path of the perturbed step, and per-simulation model fields per draw), against
    the same number of rollouts of the ideal robot (``batch`` gain sets), timed after compiling. A second ratio,
    ``machinery_ratio``, runs the perturbed program on draws that are all nominal (the same physics as the
    ideal robot): the overhead of the perturbation code itself, apart from what the perturbed physics costs.

    The three runs are interleaved ``repeats`` times and each ratio is the median of the per-repeat ratios, so
    that a load that comes and goes hits every run alike. The rates reported are each run's best.

    Args:
      batch: rollouts per run (a multiple of ``samples``).
      steps: control steps per rollout.
      progress: called with each line of progress text (default ``print``).
      samples: the perturbation draws shared by the gain sets.
      repeats: interleaved repeats of the three runs.

    Returns:
      ``{"nominal", "perturbed", "nominal_draws"}`` (each ``{batch, steps, wall_s, env_steps_per_s, ok,
      walls_s}``, ``wall_s`` [s] the best of ``walls_s``), ``"ratio"`` (perturbed over nominal env-steps/s),
      ``"machinery_ratio"`` (nominal draws over nominal), their per-repeat lists ``"ratios"`` and
      ``"machinery_ratios"``, ``"samples"``, ``"repeats"`` and ``"keys"`` (the perturbation keys drawn).
    """
    from tecvp_jax.control import gains  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.model import robot  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.sim import perturbations as pert  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.tuning import evaluate as ev  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.tuning import robustness  # lazy: bench's subprocess probes time their own imports

    exp, _ = robustness.load_setup(None, samples, "mujoco")
    spec = exp.perturbation_spec
    key = ev.ScenarioKey("tecvp", "tripod", None, 1, steps * robot.paper_robot().control_dt_s)
    runs = {}
    for label, s in (("nominal", None), ("perturbed", spec), ("nominal_draws", spec)):
        prog = ev.program(key, "mujoco", s)
        sets = batch if s is None else batch // samples
        flat = np.tile(prog.layout.flatten(gains.tuned_gains()), (sets, 1))
        flat[:, prog.layout.slices["Kk"]] *= np.linspace(0.995, 1.005, sets)[:, None]  # distinct inputs
        flat = flat if s is None else np.repeat(flat, samples, axis=0)
        if s is None:
            draws = None
        elif label == "perturbed":
            draws = pert.draws(s, [i % samples for i in range(batch)], prog.start_contacts_xy)
        else:
            draws = pert.as_batch([pert.nominal_draw(s)] * batch)
        terrains = [prog.scenario.terrain] * batch
        ev.evaluate_rows(prog, flat, terrains, draws, batch)  # compile once
        runs[label] = (prog, flat, terrains, draws)
    walls = {label: [] for label in runs}
    ok = {}
    for _ in range(repeats):
        for label, (prog, flat, terrains, draws) in runs.items():
            start = time.perf_counter()
            metrics = ev.evaluate_rows(prog, flat, terrains, draws, batch)
            walls[label].append(time.perf_counter() - start)
            ok[label] = int(np.sum(metrics["status"] == 0))
    rows = {label: {"batch": batch, "steps": steps, "wall_s": min(w), "env_steps_per_s": batch * steps / min(w),
                    "ok": ok[label], "walls_s": w} for label, w in walls.items()}
    per_repeat = lambda label: [n / p for n, p in zip(walls["nominal"], walls[label])]  # noqa: E731
    ratio, machinery = float(np.median(per_repeat("perturbed"))), float(np.median(per_repeat("nominal_draws")))
    progress(f"  perturbations, mujoco backend, batch {batch} ({batch // samples} gain sets x {samples} draws), "
             f"median of {repeats} interleaved repeats: {rows['nominal']['env_steps_per_s']:,.0f} env-steps/s "
             f"nominal, {rows['perturbed']['env_steps_per_s']:,.0f} perturbed (ratio {ratio:.3f}); perturbed "
             f"program on nominal draws {rows['nominal_draws']['env_steps_per_s']:,.0f} (ratio {machinery:.3f})")
    return {**rows, "ratio": ratio, "machinery_ratio": machinery, "samples": samples, "repeats": repeats,
            "ratios": per_repeat("perturbed"), "machinery_ratios": per_repeat("nominal_draws"),
            "keys": [k for k, _ in spec.ranges]}


def _rss_mib(field: str) -> float | None:
    try:
        with open("/proc/self/status", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def _reset_peak_rss() -> bool:
    """Reset the kernel's peak-RSS mark (VmHWM) of this process (Linux >= 4.0); False if not possible."""
    try:
        with open("/proc/self/clear_refs", "w", encoding="utf-8") as handle:
            handle.write("5")
        return True
    except OSError:
        return False


def _memory_probe(batch: int, steps: int) -> dict:
    """In this (fresh) process: one sweep chunk of ``batch`` tripod rollouts of ``steps`` steps.

    Reports the process's peak RSS over everything (``peak_rss_mib``: compiling included) and, where the
    kernel lets the peak be reset after compiling, the peak while the chunk runs (``run_peak_rss_mib``)."""
    import jax  # lazy: bench's subprocess probes time their own imports
    import jax.numpy as jnp  # lazy: bench's subprocess probes time their own imports

    from tecvp_jax.control import gains  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.model import robot  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.tuning import evaluate as ev  # lazy: bench's subprocess probes time their own imports

    key = ev.ScenarioKey("tecvp", "tripod", None, 1, steps * robot.paper_robot().control_dt_s)
    prog = ev.program(key)
    flat = jnp.asarray(np.stack([prog.layout.flatten(gains.tuned_gains())] * batch).astype(np.float32))
    terrain = ev.stack_terrains([prog.scenario.terrain] * batch)
    compiled, leaves = prog.batched.compiled_for(flat, terrain)
    after_compile = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    reset = _reset_peak_rss()
    start = time.perf_counter()
    jax.block_until_ready(compiled(*leaves))
    wall = time.perf_counter() - start
    return {"batch": batch, "steps": steps, "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "peak_rss_through_compile_mib": after_compile,
            "run_peak_rss_mib": _rss_mib("VmHWM") if reset else None, "wall_s": wall}


def memory_section(batch: int, steps: int, progress=print) -> dict:
    """The ``memory`` section: peak resident memory of one MJX sweep chunk at ``steps`` and at ``2 * steps``.

    Each chunk runs in a fresh subprocess (``--memory-probe``).

    Args:
      batch: rollouts in the chunk.
      steps: control steps per rollout of the shorter horizon.
      progress: called with each line of progress text (default ``print``).

    Returns:
      ``{"rows": [two probes], "measure": the field compared, "doubled_horizon_ratio": its ratio}``: the peak
      while the chunk runs (``run_peak_rss_mib`` [MiB]) where the kernel lets the peak be reset, else the
      process's whole peak (``peak_rss_mib``).

    Raises:
      RuntimeError: a probe subprocess failed (its last line of stderr).
    """
    rows = [_probe(["--memory-probe", str(batch), str(s)]) for s in (steps, 2 * steps)]
    field = "run_peak_rss_mib" if all(r["run_peak_rss_mib"] for r in rows) else "peak_rss_mib"
    ratio = rows[1][field] / rows[0][field]
    progress(f"  memory, one chunk of {batch}: peak RSS while running {rows[0][field]:.0f} MiB at {steps} steps, "
             f"{rows[1][field]:.0f} MiB at {2 * steps} steps (ratio {ratio:.3f}); with compiling "
             f"{rows[0]['peak_rss_mib']:.0f} and {rows[1]['peak_rss_mib']:.0f} MiB")
    return {"rows": rows, "measure": field, "doubled_horizon_ratio": ratio}


# ------------------------------------------------------------------------------ closed loop, devices

def _initial_state(run, batch: int) -> np.ndarray:
    """(batch, mjSTATE_FULLPHYSICS) start states of ``run``'s closed loop (its models' rest pose at t = 0)."""
    import mujoco  # lazy: bench's subprocess probes time their own imports

    data = mujoco.MjData(run.model)
    mujoco.mj_resetData(run.model, data)
    data.qpos[:] = run.qpos0
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(run.model, spec))
    mujoco.mj_getState(run.model, data, state, spec)
    return np.tile(state, (batch, 1))


def open_loop_rate(run, controls: np.ndarray) -> float:
    """Env-steps/s of one bare ``mujoco.rollout`` call replaying ``controls`` open loop.

    Args:
      run: a ``backend_mujoco.MujocoRollout``; its model and start state (``qpos0``) are used.
      controls: (B, T, nu) torques [N m] for B environments and T steps, all replayed in one call on
        ``backend_mujoco.thread_count()`` threads.

    Returns:
      B T over the call's wall time [env-steps/s].
    """
    import mujoco  # lazy: bench's subprocess probes time their own imports
    import mujoco.rollout  # lazy: bench's subprocess probes time their own imports

    from tecvp_jax.sim import backend_mujoco  # lazy: bench's subprocess probes time their own imports

    batch, steps, _ = controls.shape
    threads = backend_mujoco.thread_count()
    pool = mujoco.rollout.Rollout(nthread=threads)
    datas = [mujoco.MjData(run.model) for _ in range(threads)]
    state = _initial_state(run, batch)
    start = time.perf_counter()
    pool.rollout([run.model] * batch, datas, state, controls, nstep=steps, skip_checks=True)
    return batch * steps / (time.perf_counter() - start)


def batch_step_rate(run, gains, terrains, controls: np.ndarray) -> float:
    """Env-steps/s of bare ``mujoco.batch.Batch`` stepping, no controller in between.

    Args:
      run: a ``backend_mujoco.MujocoRollout``; its ``new_batch`` (models and start state) is stepped.
      gains: the gain pytree batch the batch is made for (leading axis B).
      terrains: the ``Terrain`` batch (leading axis B).
      controls: (B, T, nu) torques [N m], written into ``bind('ctrl')`` before each of the T ``step()`` calls.

    Returns:
      B T over the stepping's wall time [env-steps/s].
    """
    batch = run.new_batch(gains, terrains)
    ctrl = batch.bind("ctrl")
    steps = controls.shape[1]
    start = time.perf_counter()
    for k in range(steps):
        ctrl[:] = controls[:, k]
        batch.step()
    return controls.shape[0] * steps / (time.perf_counter() - start)


def closed_loop_rate(run, gains, terrains) -> float:
    """Env-steps/s of the closed loop: one ``run.run(gains, terrains)``.

    Args:
      run: a ``backend_mujoco.MujocoRollout``, already warmed up for this batch.
      gains: the gain pytree batch (leading axis B).
      terrains: the ``Terrain`` batch (leading axis B).

    Returns:
      B ``run.num_steps`` over the run's wall time [env-steps/s].
    """
    import jax  # lazy: bench's subprocess probes time their own imports

    batch = int(np.shape(jax.tree.leaves(gains)[0])[0])
    start = time.perf_counter()
    run.run(gains, terrains)
    return batch * run.num_steps / (time.perf_counter() - start)


def _profile_ms(profile: dict) -> dict:
    """A run's ``MujocoRollout.profile`` as milliseconds per control step."""
    return {k: profile[k] / profile["steps"] * 1e3 for k in ("physics_s", "jax_s", "host_s")}


def closed_loop_section(batch: int, steps: int, progress=print, repeats: int = 5,
                        profile_batches=(256, 512)) -> dict:
    """The ``mujoco`` backend's closed loop beside the bare stepping of the same motion: its own recorded
    torques replayed open loop by one ``mujoco.rollout`` call (all steps at once) and by ``Batch.step()``
    (one call a step: the closed loop's limit). The three are interleaved ``repeats`` times; each ratio is
    the median of the per-repeat ratios. Then the closed loop's time per step split into physics (the
    ``Batch.step`` call), JAX (its step, dispatch to output) and host (numpy copies between them), at each
    of ``profile_batches`` (medians of ``repeats`` runs).

    Args:
      batch: environments of the rate comparison.
      steps: control steps per rollout.
      progress: called with each line of progress text (default ``print``).
      repeats: interleaved repeats (and profiled runs per batch).
      profile_batches: the batch sizes of the time split.

    Returns:
      ``{batch, steps, threads, repeats, standing, "env_steps_per_s": {open_loop, batch_step, closed_loop}
      (medians), "tries": the per-repeat rates, closed_loop_over_open_loop, batch_step_over_open_loop,
      closed_loop_over_batch_step, "profile": [{batch, physics_ms, jax_ms, host_ms, total_ms}]}`` (ms per
      control step).
    """
    from tecvp_jax.model import robot  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.sim import backend_mujoco  # lazy: bench's subprocess probes time their own imports

    model = robot.load_mj_model()
    sc = _tripod(steps * robot.paper_robot().control_dt_s, model)
    run = backend_mujoco.MujocoRollout(model, sc.setup, sc.duration_s)
    g, t = _gain_batch(batch), _terrain_batch(sc.terrain, batch)
    run.warm_up(g, t)
    controls = np.empty((batch, run.num_steps, model.nu))
    metrics, _ = run.run(g, t, controls_out=controls)
    rates = {"open_loop": [], "batch_step": [], "closed_loop": []}
    for _ in range(repeats):  # interleaved, so that a change of the machine's load hits every row alike
        rates["open_loop"].append(open_loop_rate(run, controls))
        rates["batch_step"].append(batch_step_rate(run, g, t, controls))
        rates["closed_loop"].append(closed_loop_rate(run, g, t))
    ratio = lambda a, b: float(np.median(np.divide(rates[a], rates[b])))  # noqa: E731
    out = {"batch": batch, "steps": steps, "threads": backend_mujoco.thread_count(), "repeats": repeats,
           "standing": int(np.sum(metrics["status"] == 0)),
           "env_steps_per_s": {k: float(np.median(v)) for k, v in rates.items()}, "tries": rates,
           "closed_loop_over_open_loop": ratio("closed_loop", "open_loop"),
           "batch_step_over_open_loop": ratio("batch_step", "open_loop"),
           "closed_loop_over_batch_step": ratio("closed_loop", "batch_step")}
    med = out["env_steps_per_s"]
    progress(f"  mujoco batch {batch} ({out['threads']} threads, its own torques replayed; medians of {repeats}): "
             f"open-loop rollout {med['open_loop']:,.0f}, Batch.step {med['batch_step']:,.0f} "
             f"({out['batch_step_over_open_loop']:.2f} x), closed loop {med['closed_loop']:,.0f} "
             f"({out['closed_loop_over_open_loop']:.2f} x) env-steps/s")
    out["profile"] = []
    for size in profile_batches:
        g, t = _gain_batch(size), _terrain_batch(sc.terrain, size)
        run.warm_up(g, t)
        runs = []
        for _ in range(repeats):
            run.run(g, t)
            runs.append(_profile_ms(run.profile))
        row = {"batch": size, **{k.replace("_s", "_ms"): float(np.median([r[k] for r in runs])) for k in runs[0]}}
        row["total_ms"] = row["physics_ms"] + row["jax_ms"] + row["host_ms"]
        out["profile"].append(row)
        progress(f"  closed loop, batch {size}: {row['total_ms']:.2f} ms a step = physics {row['physics_ms']:.2f} "
                 f"+ JAX {row['jax_ms']:.2f} + host {row['host_ms']:.2f}")
    return out


def _rows_differing(a: np.ndarray, b: np.ndarray) -> int:
    """How many entries of two same-shaped arrays differ (two NaN count as equal)."""
    same = a == b
    if a.dtype.kind == "f":
        same |= np.isnan(a) & np.isnan(b)
    return int(np.sum(~same))


def overlap_section(batch: int, steps: int, progress=print, repeats: int = 5) -> dict:
    """The spare-core proxy of the overlapped closed loop (``backend_mujoco.MujocoRollout.run``): the physics
    on one thread (``TECVP_THREADS=1``), the JAX step of one half of the batch beside the physics of the
    other on a core of its own, against the same loop in sequence and the bare open-loop ``mujoco.rollout`` of
    its own torques on one thread; interleaved ``repeats`` times, each ratio the median of the per-repeat ratios.

    Args:
      batch: environments.
      steps: control steps per rollout.
      progress: called with each line of progress text (default ``print``).
      repeats: interleaved repeats.

    Returns:
      ``{batch, steps, repeats, cores, "env_steps_per_s": {open_loop, sequential, overlapped} (medians),
      "tries", sequential_over_open_loop, overlapped_over_open_loop, overlapped_over_sequential,
      "profile": {sequential, overlapped} (ms a step: physics, JAX wait, host), identical, differing}``;
      ``identical``: whether both loops' metrics were bit-identical, ``differing``: the metrics that were not,
      with how many rollouts differ.
    """
    from tecvp_jax.model import robot  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.sim import backend_mujoco  # lazy: bench's subprocess probes time their own imports

    model = robot.load_mj_model()
    sc = _tripod(steps * robot.paper_robot().control_dt_s, model)
    run = backend_mujoco.MujocoRollout(model, sc.setup, sc.duration_s)
    g, t = _gain_batch(batch), _terrain_batch(sc.terrain, batch)
    saved = os.environ.get("TECVP_THREADS")
    os.environ["TECVP_THREADS"] = "1"
    try:
        for overlap in (False, True):
            run.overlap = overlap
            run.warm_up(g, t)
        controls = np.empty((batch, run.num_steps, model.nu))
        run.overlap = False
        sequential_metrics, _ = run.run(g, t, controls_out=controls)
        run.overlap = True
        overlapped_metrics, _ = run.run(g, t)
        differing = {k: _rows_differing(sequential_metrics[k], overlapped_metrics[k]) for k in sequential_metrics}
        differing = {k: n for k, n in differing.items() if n}
        identical = not differing
        rates = {"open_loop": [], "sequential": [], "overlapped": []}
        profiles = {"sequential": [], "overlapped": []}
        for _ in range(repeats):
            rates["open_loop"].append(open_loop_rate(run, controls))
            for name, overlap in (("sequential", False), ("overlapped", True)):
                run.overlap = overlap
                rates[name].append(closed_loop_rate(run, g, t))
                profiles[name].append(_profile_ms(run.profile))
    finally:
        if saved is None:
            os.environ.pop("TECVP_THREADS", None)
        else:
            os.environ["TECVP_THREADS"] = saved
    ratio = lambda a, b: float(np.median(np.divide(rates[a], rates[b])))  # noqa: E731
    out = {"batch": batch, "steps": steps, "repeats": repeats, "cores": backend_mujoco.core_count(),
           "env_steps_per_s": {k: float(np.median(v)) for k, v in rates.items()}, "tries": rates,
           "sequential_over_open_loop": ratio("sequential", "open_loop"),
           "overlapped_over_open_loop": ratio("overlapped", "open_loop"),
           "overlapped_over_sequential": ratio("overlapped", "sequential"), "identical": identical,
           "differing": differing,
           "profile": {name: {k.replace("_s", "_ms"): float(np.median([r[k] for r in rows])) for k in rows[0]}
                       for name, rows in profiles.items()}}
    progress(f"  overlap proxy, batch {batch}, physics on 1 thread (medians of {repeats}): open-loop rollout "
             f"{out['env_steps_per_s']['open_loop']:,.0f}, closed loop in sequence "
             f"{out['env_steps_per_s']['sequential']:,.0f} ({out['sequential_over_open_loop']:.2f} x), overlapped "
             f"{out['env_steps_per_s']['overlapped']:,.0f} ({out['overlapped_over_open_loop']:.2f} x); "
             f"bit-identical: {identical or differing}")
    return out


def overlap_markdown(o: dict) -> list:
    """The markdown table of an ``overlap_section`` result ``o`` (lines)."""
    rate, prof = o["env_steps_per_s"], o["profile"]
    row = lambda name, label, ratio: (  # noqa: E731
        f"| {label} | {rate[name]:,.0f} | {ratio:.2f} | {prof[name]['physics_ms']:.2f} / {prof[name]['jax_ms']:.2f} / "
        f"{prof[name]['host_ms']:.2f} |")
    return ["", f"| spare-core proxy, batch {o['batch']}: physics on 1 thread of {o['cores']} cores | env-steps/s | "
                "x open loop | ms a step: physics / JAX wait / host |", "|---|---:|---:|---|",
            f"| bare open-loop `mujoco.rollout`, 1 thread | {rate['open_loop']:,.0f} | 1.00 | |",
            row("sequential", "closed loop, JAX step after the physics", o["sequential_over_open_loop"]),
            row("overlapped", "closed loop, two halves overlapped", o["overlapped_over_open_loop"]),
            "", "The two loops' metrics bit-identical: " + ("yes." if o["identical"] else "no: " + ", ".join(
                f"{k} in {n} of {o['batch']} rollouts" for k, n in o["differing"].items()) + ".")]


def _devices_probe(batch: int, steps: int) -> dict:
    """In this process (its device count forced by XLA_FLAGS): the MJX sweep program on a tripod chunk of
    ``batch`` rollouts of ``steps`` steps, split over every device, timed after compiling."""
    import jax  # lazy: bench's subprocess probes time their own imports
    import jax.numpy as jnp  # lazy: bench's subprocess probes time their own imports

    from tecvp_jax.control import gains  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.model import robot  # lazy: bench's subprocess probes time their own imports
    from tecvp_jax.tuning import evaluate as ev  # lazy: bench's subprocess probes time their own imports

    prog = ev.program(ev.ScenarioKey("tecvp", "tripod", None, 1, steps * robot.paper_robot().control_dt_s))
    flat = jnp.asarray(np.stack([prog.layout.flatten(gains.tuned_gains())] * batch).astype(np.float32))
    compiled, leaves = prog.batched.compiled_for(flat, ev.stack_terrains([prog.scenario.terrain] * batch))
    start = time.perf_counter()
    out = jax.block_until_ready(compiled(*leaves))
    wall = time.perf_counter() - start
    return {"devices": jax.device_count(), "batch": batch, "steps": steps, "wall_s": wall,
            "env_steps_per_s": batch * steps / wall, "output_devices": len(out["x_rmse_m"].sharding.device_set)}


def devices_section(batch: int, steps: int, progress=print) -> dict:
    """The ``devices`` section: the MJX sweep program on one and on two forced host devices.

    Each count runs in a fresh subprocess (``--devices-probe``, ``--xla_force_host_platform_device_count``
    appended to ``XLA_FLAGS``), the chunk split over the devices. ``FULL`` and ``QUICK`` both use a batch of 64
    (docs/cluster.md).

    Args:
      batch: rollouts in the chunk (a multiple of 2).
      steps: control steps per rollout.
      progress: called with each line of progress text (default ``print``).

    Returns:
      ``{"rows": [the probe on 1 device, on 2], "two_over_one": the ratio of their env-steps/s}``; each probe is
      ``{devices, batch, steps, wall_s, env_steps_per_s, output_devices, process_wall_s}``.

    Raises:
      RuntimeError: a probe subprocess failed (its last line of stderr).
    """
    rows = []
    for count in (1, 2):
        flags = (os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={count}").strip()
        rows.append(_probe(["--devices-probe", str(batch), str(steps)], {"XLA_FLAGS": flags}))
    ratio = rows[1]["env_steps_per_s"] / rows[0]["env_steps_per_s"]
    progress(f"  mjx batch {batch} on 1 / 2 forced host devices: {rows[0]['env_steps_per_s']:.0f} / "
             f"{rows[1]['env_steps_per_s']:.0f} env-steps/s (2/1: {ratio:.2f}; output on "
             f"{rows[1]['output_devices']} devices)")
    return {"rows": rows, "two_over_one": ratio}


def closed_loop_markdown(p: dict) -> list:
    """The markdown tables of a ``closed_loop_section`` result ``p``: rates, then the time split (lines)."""
    rate = p["env_steps_per_s"]
    lines = ["", f"| `mujoco` backend, batch {p['batch']} ({p['threads']} threads), the closed loop's own torques "
             f"| env-steps/s | x open loop |", "|---|---:|---:|",
             f"| bare open-loop `mujoco.rollout`, one call | {rate['open_loop']:,.0f} | 1.00 |",
             f"| bare `mujoco.batch` stepping, one call a step (the limit) | {rate['batch_step']:,.0f} | "
             f"{p['batch_step_over_open_loop']:.2f} |",
             f"| closed loop (`Batch.step` + JAX step) | {rate['closed_loop']:,.0f} | "
             f"{p['closed_loop_over_open_loop']:.2f} |", "", "| closed loop, batch | ms a step | physics | JAX | host |",
             "|---:|---:|---:|---:|---:|"]
    for r in p["profile"]:
        lines.append(f"| {r['batch']} | {r['total_ms']:.2f} | {r['physics_ms']:.2f} | {r['jax_ms']:.2f} | "
                     f"{r['host_ms']:.2f} |")
    return lines


def devices_markdown(d: dict) -> list:
    """The markdown lines of a ``devices_section`` result ``d``."""
    one, two = d["rows"]
    return ["", f"MJX sweep program, batch {one['batch']}, {one['steps']} steps: 1 device {one['env_steps_per_s']:,.0f}"
            f" env-steps/s, 2 forced host devices {two['env_steps_per_s']:,.0f} (ratio {d['two_over_one']:.2f})."]


# ------------------------------------------------------------------------------------------ report

def _best(rows, min_batch=1, batch=None):
    chosen = [r for r in rows if r["batch"] >= min_batch and (batch is None or r["batch"] == batch)]
    return max(chosen, key=lambda r: r["env_steps_per_s"]) if chosen else None


def targets(result: dict) -> dict:
    """Each threshold of ``TARGETS`` against a ``run_bench`` document.

    Args:
      result: the document; ``mjx``, ``mujoco`` and ``peer`` are required, the other sections are judged where
        present (``ray`` unless skipped).

    Returns:
      ``{target name: {"value", "target", "met"}}`` (the MJX entry also names its ``batch``); the memory
      target is ``"1 +- tolerance"``.
    """
    t = TARGETS
    out = {}
    mjx = _best(result["mjx"]["rows"], t["mjx_min_batch"])
    if mjx:
        out["mjx_env_steps_per_s_at_batch_ge_256"] = {"value": mjx["env_steps_per_s"], "batch": mjx["batch"],
                                                     "target": t["mjx_env_steps_per_s"],
                                                     "met": mjx["env_steps_per_s"] >= t["mjx_env_steps_per_s"]}
    mj = _best(result["mujoco"]["rows"], batch=t["mujoco_batch"])
    if mj:
        out["mujoco_env_steps_per_s_at_batch_512"] = {"value": mj["env_steps_per_s"],
                                                     "target": t["mujoco_env_steps_per_s"],
                                                     "met": mj["env_steps_per_s"] >= t["mujoco_env_steps_per_s"]}
        ratio = mj["env_steps_per_s"] / result["peer"]["env_steps_per_s"]
        out["mujoco_over_numpy_peer"] = {"value": ratio, "target": t["mujoco_over_peer"],
                                         "met": ratio >= t["mujoco_over_peer"]}
    if "startup" in result:
        # compile: from the end of importing to the program being ready (model, trace, lower, XLA compile);
        # warm start: the whole process, from its start to the program being ready
        cold, warm = result["startup"]["cold"]["since_import_s"], result["startup"]["warm"]["ready_s"]
        out["cold_compile_s"] = {"value": cold, "target": t["cold_compile_s"], "met": cold <= t["cold_compile_s"]}
        out["warm_start_s"] = {"value": warm, "target": t["warm_start_s"], "met": warm <= t["warm_start_s"]}
    if "perturbations" in result:
        ratio = result["perturbations"]["ratio"]
        out["perturbed_over_nominal_mujoco"] = {"value": ratio, "target": t["perturbed_over_nominal"],
                                                "met": ratio >= t["perturbed_over_nominal"]}
    if "closed_loop" in result:
        ratio = result["closed_loop"]["closed_loop_over_open_loop"]
        out["closed_loop_over_open_loop_mujoco"] = {"value": ratio, "target": t["closed_loop_over_open_loop"],
                                                    "met": ratio >= t["closed_loop_over_open_loop"]}
    if "overlap" in result:
        ratio = result["overlap"]["overlapped_over_open_loop"]
        out["overlapped_over_open_loop_spare_core_proxy"] = {"value": ratio, "target": t["overlap_over_open_loop"],
                                                             "met": ratio >= t["overlap_over_open_loop"]}
    if "skipped" not in result.get("ray", {"skipped": True}):
        ratio = result["ray"]["ray_over_local"]
        out["ray_over_local_same_cores"] = {"value": ratio, "target": t["ray_over_local"],
                                            "met": ratio >= t["ray_over_local"]}
    if "memory" in result:
        ratio = result["memory"]["doubled_horizon_ratio"]
        out["memory_doubled_horizon"] = {"value": ratio, "target": f"1 +- {t['memory_horizon_ratio']}",
                                         "met": abs(ratio - 1.0) <= t["memory_horizon_ratio"]}
    return out


def markdown_table(result: dict) -> str:
    """A ``run_bench`` document as markdown: the env-steps/s table, then a paragraph or table per section.

    Args:
      result: the document; ``peer``, ``mjx``, ``mujoco``, ``controller`` and ``operations`` are required, the
        other sections are written where present.

    Returns:
      The markdown text (no final newline).
    """
    peer = result["peer"]["env_steps_per_s"]
    lines = ["| path | batch | env-steps/s | x NumPy peer |", "|---|---:|---:|---:|",
             f"| NumPy controller + `mj_step` loop (peer) | 1 | {peer:,.0f} | 1.0 |"]
    for r in result["mjx"]["rows"]:
        lines.append(f"| MJX, jit(vmap(scan)) | {r['batch']} | {r['env_steps_per_s']:,.0f} | "
                     f"{r['env_steps_per_s'] / peer:.2f} |")
    for r in result["mujoco"]["rows"]:
        lines.append(f"| `mujoco` backend ({result['mujoco']['threads']} threads) | {r['batch']} | "
                     f"{r['env_steps_per_s']:,.0f} | {r['env_steps_per_s'] / peer:.2f} |")
    c = result["controller"]
    lines += ["", f"Controller only (batch {c['batch']}): TeCVP stance {c['tecvp_evals_per_s']:,.0f} evals/s, VMC "
              f"stance {c['vmc_evals_per_s']:,.0f} evals/s; time ratio TeCVP/VMC "
              f"{c['time_ratio_tecvp_over_vmc']:.3f} (paper: {c['paper_time_ratio_tecvp_over_vmc']:.3f})."]
    o = result["operations"]
    lines.append(f"Operations per stance step: TeCVP {o['tecvp_per_leg']['multiplications']} mult / "
                 f"{o['tecvp_per_leg']['additions']} add per leg (paper Table 1: {o['paper_tecvp_per_leg'][0]} / "
                 f"{o['paper_tecvp_per_leg'][1]}); VMC tripod {o['vmc_tripod']['multiplications']} / "
                 f"{o['vmc_tripod']['additions']} (Table 2: {o['paper_vmc_tripod'][0]} / {o['paper_vmc_tripod'][1]}).")
    if "startup" in result:
        s = result["startup"]
        for label, part in ((f"Default sweep program ({s['cold'].get('backend', 'mjx')})", s),
                            ("The same on MJX", s.get("mjx"))):
            if part is None:
                continue
            lines.append(f"{label}, cold: compiled {part['cold']['since_import_s']:.1f} s after importing "
                         f"({part['cold']['ready_s']:.1f} s after the process started); warm start from the caches: "
                         f"ready {part['warm']['ready_s']:.1f} s after the process started (importing "
                         f"{part['warm']['import_s']:.1f} s of it).")
    if "perturbations" in result:
        p = result["perturbations"]
        lines.append(f"Perturbations on the `mujoco` backend (batch {p['nominal']['batch']}, {p['nominal']['steps']} "
                     f"steps, the realistic set of `tecvp robustness`, ratios: medians of {p['repeats']} interleaved "
                     f"repeats): {p['nominal']['env_steps_per_s']:,.0f} "
                     f"env-steps/s nominal, {p['perturbed']['env_steps_per_s']:,.0f} perturbed, ratio "
                     f"{p['ratio']:.3f}; the perturbed program on nominal draws (its code alone) "
                     f"{p['nominal_draws']['env_steps_per_s']:,.0f}, ratio {p['machinery_ratio']:.3f}.")
    if "memory" in result:
        m = result["memory"]["rows"]
        f = result["memory"]["measure"]
        lines.append(f"Peak RSS of one {m[0]['batch']}-rollout MJX chunk while it runs: {m[0][f]:.0f} MiB at "
                     f"{m[0]['steps']} steps, {m[1][f]:.0f} MiB at {m[1]['steps']} steps (the process's peak, "
                     f"compiling included: {m[0]['peak_rss_mib']:.0f} and {m[1]['peak_rss_mib']:.0f} MiB).")
    if "closed_loop" in result:
        lines += closed_loop_markdown(result["closed_loop"])
    if "overlap" in result:
        lines += overlap_markdown(result["overlap"])
    if "devices" in result:
        lines += devices_markdown(result["devices"])
    if "ray" in result:
        from tecvp_jax.perf import cluster_bench  # lazy: bench's subprocess probes time their own imports

        lines += cluster_bench.ray_markdown(result["ray"])
    return "\n".join(lines)


def run_bench(quick: bool = False, progress=print) -> dict:
    """Every section, in one run (``tecvp bench``): the subprocess probes first, then the in-process sections.

    Args:
      quick: use the ``QUICK`` plan (smaller batches, shorter horizons) instead of ``FULL``.
      progress: called with each line of progress text (default ``print``).

    Returns:
      The ``tecvp-bench/1`` document: ``schema``, ``quick``, ``plan``, ``machine``, one entry per section
      (``startup``, ``memory``, ``devices``, ``peer``, ``mujoco``, ``perturbations``, ``closed_loop``,
      ``overlap``, ``ray``, ``mjx``, ``controller``, ``operations``), ``targets``, ``wall_s`` [s], ``provenance`` and ``markdown``.

    Raises:
      RuntimeError: a subprocess probe failed.
    """
    from tecvp_jax.store import provenance  # lazy: bench's subprocess probes time their own imports

    plan = QUICK if quick else FULL
    started = time.perf_counter()
    result = {"schema": "tecvp-bench/1", "quick": quick, "plan": plan, "machine": machine()}
    progress(f"tecvp bench ({'quick' if quick else 'full'}) on {result['machine']['cpu']}, "
             f"{result['machine']['cores']} cores")
    # the subprocess probes first, while this process holds no compiled program and no large buffer
    result["startup"] = startup_section(progress)
    result["memory"] = memory_section(plan["memory_batch"], plan["memory_steps"], progress)
    result["devices"] = devices_section(plan["devices_batch"], plan["devices_steps"], progress)
    result["peer"] = peer_section(plan["peer_steps"], progress)
    result["mujoco"] = mujoco_section(plan["mujoco_batches"], plan["mujoco_steps"], progress)
    result["perturbations"] = perturbation_section(plan["perturbation_batch"], plan["perturbation_steps"], progress)
    result["closed_loop"] = closed_loop_section(plan["closed_loop_batch"], plan["closed_loop_steps"], progress,
                                                plan["closed_loop_repeats"])
    result["overlap"] = overlap_section(plan["closed_loop_batch"], plan["closed_loop_steps"], progress,
                                        plan["closed_loop_repeats"])
    # Ray runs in a child process of its own, in a loopback-only namespace
    from tecvp_jax.perf import cluster_bench  # lazy: bench's subprocess probes time their own imports

    result["ray"] = cluster_bench.ray_section(plan["ray_batch"], plan["ray_steps"], plan["ray_chunks"], progress)
    result["mjx"] = mjx_section(plan["mjx_batches"], plan["mjx_steps"], progress)
    result["controller"] = controller_section(plan["controller_batch"], progress)
    result["operations"] = operations_section(progress)
    result["targets"] = targets(result)
    result["wall_s"] = time.perf_counter() - started
    result["provenance"] = provenance.record(provenance.digest(plan), None, backend="mjx+mujoco")
    result["markdown"] = markdown_table(result)
    return result


def _main(argv):
    if argv[:1] == ["--startup-probe"]:
        print(json.dumps(_startup_probe(argv[1] if len(argv) > 1 else None)))
    elif argv[:1] == ["--memory-probe"]:
        print(json.dumps(_memory_probe(int(argv[1]), int(argv[2]))))
    elif argv[:1] == ["--devices-probe"]:
        print(json.dumps(_devices_probe(int(argv[1]), int(argv[2]))))
    else:
        raise SystemExit("usage: python -m tecvp_jax.perf.bench --startup-probe [mjx|mujoco] | --memory-probe BATCH STEPS | "
                         "--devices-probe BATCH STEPS")


if __name__ == "__main__":
    from tecvp_jax import _xla

    _xla.configure()  # before any JAX computation, as the command line does

    _main(sys.argv[1:])
