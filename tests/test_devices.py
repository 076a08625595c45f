"""Every local device for MJX: a chunk split over two forced CPU devices computes what one device does.

Each run is a fresh process (the device count is fixed when JAX starts): the tiny sweep's scenario and grid
(tests/data/tiny_sweep.yaml) with a batch size of 3, which two devices pad to 4."""

from __future__ import annotations

import json
import os
import sys

import numpy as np
import pytest
from _progress import run_with_hang_guard

from tecvp_jax.tuning import evaluate

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY_SWEEP = os.path.join(ROOT, "tests", "data", "tiny_sweep.yaml")

PROBE = """
import json, sys
import tecvp_jax
tecvp_jax.configure()
import jax, jax.numpy as jnp, numpy as np
from tecvp_jax.tuning import config, experiment, evaluate as ev, sweep

say = lambda text: print("probe:", text, file=sys.stderr, flush=True)  # progress for the test's hang guard
say(f"{jax.device_count()} devices")
exp, _ = experiment.load_config(sys.argv[1])
cfg = exp.config
_, flat = sweep.sample_gain_sets(exp)
flat = np.concatenate([flat, exp.space.layout.flatten(exp.reference_gains)[None]])
batch = int(sys.argv[2])
e = ev.evaluate(cfg.controller, cfg.scenarios, cfg.slopes_deg, flat, batch, backend="mjx",
                progress=ev.Progress(len(flat), "probe"))  # a line per chunk on stderr
say("the sweep's chunks evaluated")
prog = ev.program(ev.scenario_key(cfg.controller, cfg.scenarios[0]))
size = ev.padded_batch_size(batch)
out = prog.batched(jnp.asarray(flat[:size].astype(np.float32)), ev.stack_terrains([prog.scenario.terrain] * size))
leaf = out["x_rmse_m"]
print(json.dumps({"devices": jax.device_count(), "padded": size, "compilations": prog.batched.compilations(),
                  "output_devices": len(leaf.sharding.device_set),
                  "shard_rows": sorted(s.data.shape[0] for s in leaf.addressable_shards),
                  "metrics": {k: np.asarray(v, np.float64).tolist() for k, v in e.metrics.items()}}))
"""


def _probe(device_count: int, batch_size: int) -> dict:
    env = dict(os.environ)
    flags = env.get("XLA_FLAGS", "")
    env["XLA_FLAGS"] = (flags + f" --xla_force_host_platform_device_count={device_count}").strip()
    proc = run_with_hang_guard([sys.executable, "-c", PROBE, TINY_SWEEP, str(batch_size)], env=env, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def one_and_two_devices():
    return _probe(1, 3), _probe(2, 3)


def test_two_devices_give_the_one_device_statuses_and_metrics_to_float32_round_off(one_and_two_devices):
    """Not bit for bit: XLA compiles the per-device program (2 rows) differently from the 3-row one, and
    float32 MJX rounds differently (it does so between batch sizes on one device too). Statuses agree on
    every rollout; on the ``ok`` ones the metrics agree to round-off (measured: 1e-8 m, 3e-8 rad, 2e-5 N m on an
    Intel Xeon; 1.3e-4 N m of 11 N m on an AMD EPYC);
    a diverging rollout's numbers after its fall are chaotic and not compared, and neither is how many steps a
    rollout that ends ``joint_limit`` spent on its stop (measured on this machine: 49 on one device, 34 on two,
    for gain set 8, with the same status; identical before robots were files, at 64a5287)."""
    one, two = one_and_two_devices
    assert (one["devices"], two["devices"]) == (1, 2)
    assert one["metrics"].keys() == two["metrics"].keys()
    a, b = one["metrics"], two["metrics"]
    for name in ("status", "fell", "nonfinite", "survival_fraction"):
        assert np.array_equal(a[name], b[name]), name
    ok = np.array(a["status"]) == 0
    assert ok.sum() >= 4
    assert np.array_equal(np.array(a["joint_limit_steps"])[ok], np.array(b["joint_limit_steps"])[ok])
    bounds = {"x_rmse_m": 1e-7, "z_rmse_m": 1e-7, "pitch_max_abs_rad": 1e-6, "roll_max_abs_rad": 1e-6,
              "progress_ratio": 1e-5}
    for name, bound in bounds.items():
        assert np.max(np.abs(np.array(a[name])[ok] - np.array(b[name])[ok])) <= bound, name
    torque_a, torque_b = np.array(a["torque_rms_nm"])[ok], np.array(b["torque_rms_nm"])[ok]
    # 2e-6 relative on the Intel Xeon this was first measured on; 1.2e-5 on an AMD EPYC (2026-12-17: the same
    # numbers at 64a5287 and after, so the host's code generation, not the code)
    assert np.max(np.abs(torque_a - torque_b) / torque_a) <= 3e-5


def test_the_program_ran_split_over_both_devices_in_one_compiled_shape(one_and_two_devices):
    one, two = one_and_two_devices
    assert (one["padded"], two["padded"]) == (3, 4)  # batch 3 padded up to a multiple of the device count
    assert one["output_devices"] == 1 and one["shard_rows"] == [3]
    assert two["output_devices"] == 2 and two["shard_rows"] == [2, 2]  # half the batch on each device
    assert one["compilations"] == two["compilations"] == 1


def test_batch_size_is_padded_to_a_multiple_of_the_device_count():
    assert [evaluate.padded_batch_size(b, 2) for b in (1, 2, 3, 4, 5)] == [2, 2, 4, 4, 6]
    assert [evaluate.padded_batch_size(b, 1) for b in (1, 3, 7)] == [1, 3, 7]
    assert evaluate.padded_batch_size(5, 4) == 8
    assert evaluate.batch_sharding() is None  # this test process has one device: nothing is placed
