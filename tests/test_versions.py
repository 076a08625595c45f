"""Versions are part of a result: provenance records the versions that shape the numbers (XLA flags included),
and a tune resumed, or a Ray worker joining, under other versions is refused in one line naming the package."""

from __future__ import annotations

import os

import pytest

from tecvp_jax.store import checkpoint, fingerprint, provenance
from tecvp_jax.tuning import tune_checkpoint


def test_provenance_records_every_version_that_shapes_the_numbers():
    block = provenance.record("0" * 64, 0, backend="mujoco", argv=["sweep"])
    for name in fingerprint.NUMERIC:
        assert name in block["versions"], name
    assert block["versions"]["xla_flags"] == os.environ["XLA_FLAGS"]
    assert fingerprint.numeric_versions()["mujoco"] == block["versions"]["mujoco"]


def test_version_differences_name_each_package():
    mine = fingerprint.numeric_versions()
    theirs = {**mine, "mujoco": "9.9.9", "numpy": None}
    found = fingerprint.version_differences(theirs, mine)
    assert found == [f"mujoco 9.9.9 there, {mine['mujoco']} here", f"numpy None there, {mine['numpy']} here"]
    assert fingerprint.version_differences(mine, mine) == []
    assert len(fingerprint.version_differences(None, mine)) == len(fingerprint.NUMERIC)  # nothing recorded


def test_a_tune_checkpoint_of_other_versions_is_refused(tmp_path):
    sha = "a" * 64
    meta, arrays = tune_checkpoint.checkpoint_contents(sha, {})
    assert meta["versions"] == fingerprint.numeric_versions()
    meta["versions"] = {**meta["versions"], "jax": "0.0.1"}
    checkpoint.save(str(tmp_path / tune_checkpoint.CHECKPOINT), meta, arrays)
    with pytest.raises(tune_checkpoint.ResumeError, match=r"other versions \(jax 0.0.1 there, .* here\)"):
        tune_checkpoint.load_checkpoint(str(tmp_path), sha)


def test_a_ray_worker_of_other_versions_is_refused_when_it_joins(monkeypatch):
    pytest.importorskip("ray")
    import ray

    from tecvp_jax.tuning import executor

    identity = {"pid": 1, "node_ip": "10.0.0.7", "hostname": "node", "source_digest": fingerprint.source_digest(),
                "versions": {**fingerprint.versions(), "mujoco-mjx": "0.0.1"}}
    monkeypatch.setattr(ray, "get", lambda ref: identity)
    pool = executor.RayExecutor.__new__(executor.RayExecutor)
    worker = type("W", (), {"identity": None, "load": 0})()
    pool._starting, pool._workers, pool.replaced_workers = {"ref": worker}, [], 0
    with pytest.raises(executor.ExecutorError, match=r"10.0.0.7 runs other versions than this driver "
                                                     r"\(mujoco-mjx 0.0.1 there, "):
        pool._admit("ref")
    assert pool._workers == []
    identity["versions"] = fingerprint.versions()
    pool._starting = {"ref": worker}
    pool._admit("ref")
    assert pool._workers == [worker]
