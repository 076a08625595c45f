"""``tecvp bench``'s Ray rows: the executor's overhead per chunk and its throughput against one local process
on the same cores (``ray_section``).

Ray must not send traffic off loopback, and outside a sandbox it swaps 127.0.0.1 for the machine's outward
address when it starts a node. So the measurement runs in a child process inside a network namespace of its
own that has only loopback, and a PID namespace that ends every process Ray started with it
(``unshare --net --pid --fork --mount-proc``, root). Where Ray or such a namespace is not available the
rows are skipped and the reason is recorded.

In the child: the same chunks of tripod rollouts on the ``mujoco`` backend (``evaluate.ChunkTask``, distinct
gains per chunk), first by ``LocalExecutor`` in that process (C MuJoCo on every core), then by a local Ray
instance with one single-core worker per core; both after a warm-up that compiles the programs. The results
are compared element for element. The overhead is a map of a function that returns at once over chunks of
the same inputs: the round trip of a chunk's inputs to a worker and back, per chunk of one worker. The
local, Ray and overhead runs are interleaved, twice, and the best of each is kept.
"""

from __future__ import annotations

import importlib.util
import json
import os
import secrets
import shutil
import subprocess
import sys
import time

import numpy as np

from tecvp_jax.control import gains
from tecvp_jax.model import robot
from tecvp_jax.sim import backend_mujoco
from tecvp_jax.tuning import evaluate as ev
from tecvp_jax.tuning import executor as executor_lib

NAMESPACE = ["unshare", "--net", "--pid", "--fork", "--mount-proc"]


def why_not() -> str | None:
    """Why Ray cannot run here in a loopback-only namespace (``None``: it can); the cluster tests ask too."""
    if importlib.util.find_spec("ray") is None:
        return "Ray is not installed (the extra [ray])"
    if shutil.which("unshare") is None or not hasattr(os, "geteuid") or os.geteuid() != 0:
        return "no network namespace (needs root and unshare) to keep Ray on loopback"
    if subprocess.run([*NAMESPACE, "true"], capture_output=True).returncode != 0:
        return f"{' '.join(NAMESPACE)} failed here"
    return None


def ray_section(batch: int, steps: int, chunks: int, progress=print) -> dict:
    """The ``ray`` section of ``tecvp bench``, measured in a child process in a loopback-only namespace.

    Args:
      batch: rollouts per chunk.
      steps: control steps per rollout.
      chunks: chunks mapped by each executor.
      progress: called with each line of progress text (default ``print``).

    Returns:
      ``{"skipped": reason}`` where Ray or the namespace is missing or the child failed; else ``{batch, steps,
      chunks, chunk_input_mib, repeats, "local": {wall_s, env_steps_per_s, threads}, "ray": {wall_s,
      env_steps_per_s, workers}, ray_over_local, identical, overhead_per_chunk_s, chunk_compute_s,
      driver_build_s}`` (times [s]; ``identical``: the two executors' results equal element for element).
    """
    why = why_not()
    if why is not None:
        progress(f"  ray executor: skipped ({why})")
        return {"skipped": why}
    done = subprocess.run([*NAMESPACE, sys.executable, "-m", "tecvp_jax.perf.cluster_bench", str(batch), str(steps),
                           str(chunks)], capture_output=True, text=True, timeout=1800)
    if done.returncode != 0:
        line = (done.stderr.strip().splitlines() or ["no output"])[-1]
        progress(f"  ray executor: failed ({line})")
        return {"skipped": f"the measurement failed: {line}"}
    result = json.loads(done.stdout.strip().splitlines()[-1])
    progress(f"  ray executor, mujoco backend, {chunks} chunks of {batch} x {steps} steps: local "
             f"{result['local']['env_steps_per_s']:,.0f} env-steps/s ({result['local']['threads']} threads), Ray "
             f"{result['ray']['env_steps_per_s']:,.0f} ({result['ray']['workers']} single-core workers), ratio "
             f"{result['ray_over_local']:.3f}; overhead {result['overhead_per_chunk_s'] * 1e3:.1f} ms per chunk; "
             f"identical {result['identical']}")
    return result


def ray_markdown(r: dict) -> list:
    """The markdown lines of a ``ray_section`` result ``r`` (one line saying why where it was skipped)."""
    if "skipped" in r:
        return ["", f"Ray executor: not measured ({r['skipped']})."]
    return ["", f"Ray executor (`mujoco` backend, {r['chunks']} chunks of {r['batch']} rollouts x {r['steps']} steps, "
                f"a local Ray instance in a loopback-only namespace): one local process "
                f"{r['local']['env_steps_per_s']:,.0f} env-steps/s, {r['ray']['workers']} single-core Ray workers "
                f"{r['ray']['env_steps_per_s']:,.0f} (ratio {r['ray_over_local']:.2f}); overhead "
                f"{r['overhead_per_chunk_s'] * 1e3:.1f} ms per chunk (a chunk's inputs, "
                f"{r['chunk_input_mib']:.2f} MiB, to a worker and back, no compute) against "
                f"{r['chunk_compute_s']:.2f} s of compute per chunk per worker; driver time to build a chunk's "
                f"inputs {r['driver_build_s'] * 1e3:.1f} ms."]


def _echo(task) -> dict:
    """The cheapest chunk function: nothing computed, a result of the usual kind returned."""
    return {"rows": task.rows}


def _probe(batch: int, steps: int, chunks: int, repeats: int = 2) -> dict:
    subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
    os.environ.update(RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=secrets.token_hex(32))
    key = ev.ScenarioKey("tecvp", "tripod", None, 1, steps * robot.paper_robot().control_dt_s)
    prog = ev.program(key, "mujoco")
    base = prog.layout.flatten(gains.tuned_gains()).astype(np.float32)
    build_start = time.perf_counter()
    tasks = []
    for c in range(chunks):
        flat = np.tile(base, (batch, 1))
        flat[:, prog.layout.slices["Kk"]] *= np.float32(0.99 + 0.02 * c / max(chunks - 1, 1))
        tasks.append((c, ev.ChunkTask(key, "mujoco", None, flat, ev.stack_terrains([prog.scenario.terrain] * batch),
                                      None, batch)))
    build_s = (time.perf_counter() - build_start) / chunks
    size = sum(np.asarray(x).nbytes for x in (tasks[0][1].gains, *tasks[0][1].terrain)) / 2**20
    local = executor_lib.LocalExecutor()
    ev.run_chunk(tasks[0][1])  # compile
    threads = backend_mujoco.thread_count()
    ray_exec = executor_lib.RayExecutor(None)
    local_wall = ray_wall = echo_wall = float("inf")
    try:
        workers = ray_exec.worker_count
        dict(ray_exec.map(ev.run_chunk, tasks[:workers]))  # every worker compiles its program
        for _ in range(repeats):  # interleaved, best of each: a load that comes and goes hits both alike
            start = time.perf_counter()
            local_out = dict(local.map(ev.run_chunk, tasks))
            local_wall = min(local_wall, time.perf_counter() - start)
            start = time.perf_counter()
            ray_out = dict(ray_exec.map(ev.run_chunk, tasks))
            ray_wall = min(ray_wall, time.perf_counter() - start)
            start = time.perf_counter()
            dict(ray_exec.map(_echo, tasks))
            echo_wall = min(echo_wall, time.perf_counter() - start)
    finally:
        ray_exec.close()
    identical = all(np.array_equal(local_out[c][k], ray_out[c][k], equal_nan=True) for c in local_out
                    for k in local_out[c])
    env_steps = chunks * batch * prog.rollout.num_steps
    return {"batch": batch, "steps": prog.rollout.num_steps, "chunks": chunks, "chunk_input_mib": size,
            "repeats": repeats,
            "local": {"wall_s": local_wall, "env_steps_per_s": env_steps / local_wall, "threads": threads},
            "ray": {"wall_s": ray_wall, "env_steps_per_s": env_steps / ray_wall, "workers": workers},
            "ray_over_local": local_wall / ray_wall, "identical": bool(identical),
            "overhead_per_chunk_s": echo_wall * workers / chunks,
            "chunk_compute_s": ray_wall * workers / chunks, "driver_build_s": build_s}


if __name__ == "__main__":
    from tecvp_jax import _xla

    _xla.configure()  # before any JAX computation, as the command line does

    print(json.dumps(_probe(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]))))
