"""A local two-node Ray cluster put through the executor's promises; run by ``tests/test_cluster.py``.

Run it only inside a network namespace of its own with loopback alone (Ray otherwise swaps 127.0.0.1 for the
machine's outward address), and a PID namespace, so that nothing it starts can outlive it::

    unshare --net --pid --fork --mount-proc python tests/ray_cluster_check.py WORK_DIR

It brings loopback up, starts a head and a second node (one CPU each, a temp dir of its own under /tmp: Ray's
Unix sockets live there and a socket path may not exceed 107 bytes, which a pytest-xdist WORK_DIR does; token
authentication with a token of its own), and checks, each against a local run of the same config:
1. a sweep's results.csv on the cluster, on both backends, byte for byte;
2. an ES tuning's history (and its CMA-ES comparison's) on the cluster;
3. a worker's process killed (SIGKILL, by its pid) while it evaluates a chunk: the chunk is sent again and
   the sweep's results are the local run's;
4. the driver killed mid-sweep: ``--resume`` against the same cluster finishes it with the local results.
Then it stops the cluster and lists any Ray process left. It prints one JSON document on its last line.

It has no total time limit: it says on stderr what it does, step by step, with each command's own progress
lines (each chunk of a sweep, each iteration of a tuning) passed through, and every wait is guarded only
against a hang, no output for ``_progress.IDLE_S`` (``tests/_progress.py``), however long the machine takes.
"""

from __future__ import annotations

import filecmp
import glob
import json
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from _progress import IDLE_S, Child, Finished, echo_lines

HERE = os.path.dirname(os.path.abspath(__file__))
TINY_SWEEP = os.path.join(HERE, "data", "tiny_sweep.yaml")
TINY_TUNE = os.path.join(HERE, "data", "tiny_tune.yaml")
# chunks of about 1.5 s each on one core: long enough to kill a worker while it computes one
FAULT_CONFIG = """name: fault_sweep
backend: mujoco
scenarios:
  - {name: tripod, periods: 1}
gain_space:
  base: tuned
  parameters:
    - {gain: K, low: 20, high: 200}
sampler: {type: grid, points: 6}
perturbations: {samples: 2, seed: 3, joint_angle_noise_rad: [0, 1.0e-4], payload_kg: [0, 2]}
batch_size: 2
"""
PORT = 6390
# ``ray stop --force`` SIGKILLs the cluster's processes and the workers end once their raylet is gone: a process
# that none of them saw end for this long [s] is left running (the wait prints each one that ends)
LINGER_S = IDLE_S / 4
_echo = echo_lines(sys.stderr, "    ")


def pass_up(line: str) -> None:
    """Each command's lines, passed up to the test as they come (cut at 300 characters: ``ray stop`` writes
    whole command lines)."""
    _echo(line if len(line) <= 300 else line[:300] + " ...")


def say(text: str) -> None:
    """One line of progress for the test that runs this script (stderr, flushed)."""
    print(f"cluster check: {text}", file=sys.stderr, flush=True)


def run(cmd, env, check=True) -> Finished:
    """``cmd`` to its end, its output passed through; ``check``: a failure raises with its last lines."""
    say(" ".join(os.path.basename(part) if i == 0 else part for i, part in enumerate(cmd[:6])))
    with Child(cmd, echo=pass_up, env=env) as child:
        done = child.wait()
    if check and done.returncode != 0:
        raise RuntimeError(f"{cmd[:4]} ended with exit status {done.returncode}: {done.stderr[-2000:]}")
    return done


def ray(*args):
    """The ``ray`` command of this Python's environment (found beside it when the environment is not activated)."""
    beside = os.path.join(os.path.dirname(sys.executable), "ray")
    return [beside if os.path.exists(beside) else "ray", *args]


def tecvp(*args):
    return [sys.executable, "-m", "tecvp_jax.cli", *args]


def ray_processes() -> list[str]:
    """Command lines of the Ray processes alive in this PID namespace (workers, raylets, GCS)."""
    found = []
    for cmdline in glob.glob("/proc/[0-9]*/cmdline"):
        try:
            with open(cmdline, "rb") as handle:
                text = handle.read().replace(b"\0", b" ").decode(errors="replace").strip()
        except OSError:
            continue
        if text.startswith("ray::") or any(name in text for name in ("raylet", "gcs_server", "ray/_private")):
            found.append(text)
    return found


def busy_worker_pid():
    """The pid of a worker actor that is evaluating a chunk (Ray titles it ``ray::ChunkWorker.run``)."""
    for cmdline in glob.glob("/proc/[0-9]*/cmdline"):
        try:
            with open(cmdline, "rb") as handle:
                if handle.read().startswith(b"ray::ChunkWorker.run"):
                    return int(cmdline.split("/")[2])
        except OSError:
            continue
    return None


def saved_chunks(out: str) -> int:
    return len(glob.glob(out + ".partial/chunks/*.npz"))


def main(work: str) -> dict:
    subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
    # Ray's own limit on a worker process's start (60 s by default) as generous as a hang guard: on a loaded
    # machine a worker's Python start is slow, not hung. Its other limits (GCS health checks, 10 s per check)
    # watch processes that answer in milliseconds however busy the host is.
    env = {**os.environ, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32),
           "RAY_worker_register_timeout_seconds": str(int(IDLE_S))}
    temp = tempfile.mkdtemp(prefix="tecvp-ray-", dir="/tmp")  # short: Ray's socket paths under it (107 bytes at most)
    address = f"127.0.0.1:{PORT}"
    report = {}
    run(ray("start", "--head", f"--port={PORT}", "--num-cpus=1", f"--temp-dir={temp}",
         "--include-dashboard=false", "--disable-usage-stats"), env)
    try:
        run(ray("start", f"--address={address}", "--num-cpus=1"), env)
        on_ray = ["--executor", "ray", "--ray-address", address]  # not --quiet: a line per chunk is progress
        # 1. the same sweep locally and on the cluster, both backends
        for backend in ("mujoco", "mjx"):
            local, remote = (os.path.join(work, f"{backend}_{where}") for where in ("local", "ray"))
            run(tecvp("sweep", TINY_SWEEP, "--backend", backend, "--out", local), env)
            run(tecvp("sweep", TINY_SWEEP, "--backend", backend, "--out", remote, *on_ray), env)
            with open(os.path.join(remote, "summary.json"), encoding="utf-8") as handle:
                executor = json.load(handle)["provenance"].get("executor", {})
            report[f"sweep_{backend}"] = {
                "identical": filecmp.cmp(os.path.join(local, "results.csv"), os.path.join(remote, "results.csv"),
                                         shallow=False),
                "nodes": len(executor.get("nodes", [])), "workers": len(executor.get("workers", []))}
        # 2. ES (and CMA-ES) populations split into chunks on the cluster
        local, remote = os.path.join(work, "tune_local"), os.path.join(work, "tune_ray")
        run(tecvp("tune", TINY_TUNE, "--backend", "mujoco", "--out", local), env)
        run(tecvp("tune", TINY_TUNE, "--backend", "mujoco", "--out", remote, *on_ray), env)
        report["tune"] = {name: filecmp.cmp(os.path.join(local, name), os.path.join(remote, name), shallow=False)
                          for name in ("history.csv", "cmaes_history.csv")}
        # 3. a worker killed while it computes a chunk
        config = os.path.join(work, "fault_sweep.yaml")
        with open(config, "w", encoding="utf-8") as handle:
            handle.write(FAULT_CONFIG)
        reference = os.path.join(work, "fault_local")
        run(tecvp("sweep", config, "--out", reference), env)
        out = os.path.join(work, "fault_worker")
        killed = []

        def kill_a_busy_worker() -> bool:
            pid = busy_worker_pid() if saved_chunks(out) >= 1 else None
            if pid is not None:
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                say(f"killed worker process {pid} in the middle of a chunk")
            return bool(killed)

        say("a sweep on the cluster whose worker is killed mid-chunk")
        with Child(tecvp("sweep", config, "--out", out, *on_ray), echo=pass_up, env=env) as driver:
            driver.until(kill_a_busy_worker, "waiting for a worker busy with a chunk after the first")
            done = driver.wait()
        entry = {"killed_pid": killed[0] if killed else None, "exit": done.returncode,
                 "stderr_tail": done.stderr[-2000:]}
        if done.returncode == 0:
            with open(os.path.join(out, "summary.json"), encoding="utf-8") as handle:
                executor = json.load(handle)["provenance"]["executor"]
            entry.update(identical=filecmp.cmp(os.path.join(reference, "results.csv"),
                                               os.path.join(out, "results.csv"), shallow=False),
                         retried_chunks=executor["retried_chunks"], replaced_workers=executor["replaced_workers"])
        report["worker_killed"] = entry
        # 4. the driver killed mid-sweep, then --resume against the same cluster
        out = os.path.join(work, "fault_driver")
        say("a sweep on the cluster whose driver is killed after two chunks")
        with Child(tecvp("sweep", config, "--out", out, *on_ray), echo=pass_up, env=env) as driver:
            driver.until(lambda: saved_chunks(out) >= 2, "waiting for two saved chunks")
            saved = saved_chunks(out)
            driver.send_signal(signal.SIGKILL)
            driver.wait()
        resumed = run(tecvp("sweep", config, "--out", out, "--resume", *on_ray), env, check=False)
        entry = {"saved_before_kill": saved, "exit": resumed.returncode, "stderr_tail": resumed.stderr[-2000:]}
        if resumed.returncode == 0:
            with open(os.path.join(out, "summary.json"), encoding="utf-8") as handle:
                summary = json.load(handle)
            entry.update(identical=filecmp.cmp(os.path.join(reference, "results.csv"),
                                               os.path.join(out, "results.csv"), shallow=False),
                         resumed_chunks=summary["resumed_chunks"], chunks=summary["chunks"])
        report["driver_killed"] = entry
    finally:
        run(ray("stop", "--force"), env, check=False)
        report["left_running"] = wait_for_ray_to_end()
        shutil.rmtree(temp, ignore_errors=True)
    say("done")
    return report


def wait_for_ray_to_end() -> list[str]:
    """Wait while Ray's processes end (a line for each one that does); returns those still running once none
    has ended for ``LINGER_S`` (``[]``: all ended). No total limit: a slow host ends them slowly, one by one."""
    left = ray_processes()
    last_change = time.monotonic()
    while left and time.monotonic() - last_change < LINGER_S:
        time.sleep(0.1)
        now = ray_processes()
        if len(now) < len(left):
            last_change = time.monotonic()
            say(f"{len(now)} Ray processes still running")
        left = now
    return left


if __name__ == "__main__":
    print(json.dumps(main(os.path.abspath(sys.argv[1]))))
