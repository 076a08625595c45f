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


def run(cmd, env, check=True, **kwargs):
    return subprocess.run(cmd, env=env, check=check, capture_output=True, text=True, **kwargs)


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
    env = {**os.environ, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    temp = tempfile.mkdtemp(prefix="tecvp-ray-", dir="/tmp")  # short: Ray's socket paths under it (107 bytes at most)
    address = f"127.0.0.1:{PORT}"
    report = {}
    run(["ray", "start", "--head", f"--port={PORT}", "--num-cpus=1", f"--temp-dir={temp}",
         "--include-dashboard=false", "--disable-usage-stats"], env)
    try:
        run(["ray", "start", f"--address={address}", "--num-cpus=1"], env)
        on_ray = ["--executor", "ray", "--ray-address", address, "--quiet"]
        # 1. the same sweep locally and on the cluster, both backends
        for backend in ("mujoco", "mjx"):
            local, remote = (os.path.join(work, f"{backend}_{where}") for where in ("local", "ray"))
            run(tecvp("sweep", TINY_SWEEP, "--backend", backend, "--out", local, "--quiet"), env)
            run(tecvp("sweep", TINY_SWEEP, "--backend", backend, "--out", remote, *on_ray), env)
            with open(os.path.join(remote, "summary.json"), encoding="utf-8") as handle:
                executor = json.load(handle)["provenance"].get("executor", {})
            report[f"sweep_{backend}"] = {
                "identical": filecmp.cmp(os.path.join(local, "results.csv"), os.path.join(remote, "results.csv"),
                                         shallow=False),
                "nodes": len(executor.get("nodes", [])), "workers": len(executor.get("workers", []))}
        # 2. ES (and CMA-ES) populations split into chunks on the cluster
        local, remote = os.path.join(work, "tune_local"), os.path.join(work, "tune_ray")
        run(tecvp("tune", TINY_TUNE, "--backend", "mujoco", "--out", local, "--quiet"), env)
        run(tecvp("tune", TINY_TUNE, "--backend", "mujoco", "--out", remote, *on_ray), env)
        report["tune"] = {name: filecmp.cmp(os.path.join(local, name), os.path.join(remote, name), shallow=False)
                          for name in ("history.csv", "cmaes_history.csv")}
        # 3. a worker killed while it computes a chunk
        config = os.path.join(work, "fault_sweep.yaml")
        with open(config, "w", encoding="utf-8") as handle:
            handle.write(FAULT_CONFIG)
        reference = os.path.join(work, "fault_local")
        run(tecvp("sweep", config, "--out", reference, "--quiet"), env)
        out = os.path.join(work, "fault_worker")
        driver = subprocess.Popen(tecvp("sweep", config, "--out", out, *on_ray), env=env,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        killed, deadline = None, time.time() + 240
        while killed is None and driver.poll() is None and time.time() < deadline:
            pid = busy_worker_pid() if saved_chunks(out) >= 1 else None
            if pid is not None:
                os.kill(pid, signal.SIGKILL)
                killed = pid
            time.sleep(0.05)
        stdout, stderr = driver.communicate(timeout=300)
        entry = {"killed_pid": killed, "exit": driver.returncode, "stderr_tail": stderr[-2000:]}
        if driver.returncode == 0:
            with open(os.path.join(out, "summary.json"), encoding="utf-8") as handle:
                executor = json.load(handle)["provenance"]["executor"]
            entry.update(identical=filecmp.cmp(os.path.join(reference, "results.csv"),
                                               os.path.join(out, "results.csv"), shallow=False),
                         retried_chunks=executor["retried_chunks"], replaced_workers=executor["replaced_workers"])
        report["worker_killed"] = entry
        # 4. the driver killed mid-sweep, then --resume against the same cluster
        out = os.path.join(work, "fault_driver")
        driver = subprocess.Popen(tecvp("sweep", config, "--out", out, *on_ray), env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.time() + 240
        while saved_chunks(out) < 2 and driver.poll() is None and time.time() < deadline:
            time.sleep(0.05)
        saved = saved_chunks(out)
        driver.kill()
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
        run(["ray", "stop", "--force"], env, check=False)
        time.sleep(1.0)
        report["left_running"] = ray_processes()
        shutil.rmtree(temp, ignore_errors=True)
    return report


if __name__ == "__main__":
    print(json.dumps(main(os.path.abspath(sys.argv[1]))))
