"""The Ray executor: the same results on a cluster as in one process, faults survived, and no Ray without
``--executor ray``.

The cluster tests start a local two-node cluster inside a network namespace of their own that has only
loopback, and a PID namespace (``unshare --net --pid --fork --mount-proc``), so all its traffic stays on
127.0.0.1 and nothing it starts outlives it (``ray_cluster_check.py`` does the work; one cluster serves every
test here). They need Ray (the extra ``[ray]``) and root for ``unshare``; where either is missing they are
skipped, unless ``TECVP_REQUIRE_RAY=1`` (CI sets it), where they fail.

The cluster's work takes minutes, more on a busy machine; it has no total time limit. The check prints a line per
step and passes up each command's progress lines, and the test reads them as they come: only a check that prints
nothing for ``_progress.IDLE_S`` is taken for hung (``tests/_progress.py``)."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import os
import sys

import pytest
from _progress import echo_lines, run_with_hang_guard

from tecvp_jax import cli
from tecvp_jax.perf import cluster_bench
from tecvp_jax.tuning import executor as executor_lib

HERE = os.path.dirname(os.path.abspath(__file__))
TINY_SWEEP = os.path.join(HERE, "data", "tiny_sweep.yaml")
TINY_TUNE = os.path.join(HERE, "data", "tiny_tune.yaml")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    why = cluster_bench.why_not()
    if why is not None:
        if os.environ.get("TECVP_REQUIRE_RAY") == "1":
            pytest.fail(f"TECVP_REQUIRE_RAY=1 but {why}")
        pytest.skip(why)
    work = tmp_path_factory.mktemp("cluster")
    check = os.path.join(HERE, "ray_cluster_check.py")
    done = run_with_hang_guard([*cluster_bench.NAMESPACE, sys.executable, check, str(work)],
                               echo=echo_lines(sys.stderr))  # shown with a failure, live with -s
    assert done.returncode == 0, done.stderr[-4000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_a_sweep_on_a_two_node_cluster_equals_the_local_run_on_both_backends(cluster):
    for backend in ("mujoco", "mjx"):
        entry = cluster[f"sweep_{backend}"]
        assert entry["identical"], backend  # results.csv byte for byte
        assert entry["nodes"] == 2 and entry["workers"] == 2, entry  # provenance: both nodes, a worker on each


@pytest.mark.slow
def test_es_and_cmaes_populations_on_the_cluster_equal_the_local_run(cluster):
    assert cluster["tune"] == {"history.csv": True, "cmaes_history.csv": True}


@pytest.mark.slow
def test_a_worker_killed_mid_chunk_is_replaced_and_its_chunk_retried(cluster):
    entry = cluster["worker_killed"]
    assert entry["killed_pid"] is not None and entry["exit"] == 0, entry
    assert entry["retried_chunks"] >= 1 and entry["replaced_workers"] >= 1, entry
    assert entry["identical"], entry


@pytest.mark.slow
def test_a_killed_driver_resumes_against_the_same_cluster(cluster):
    entry = cluster["driver_killed"]
    assert entry["exit"] == 0, entry
    assert 1 <= entry["resumed_chunks"] < entry["chunks"], entry  # some chunks read back, the rest computed
    assert entry["identical"], entry


@pytest.mark.slow
def test_the_cluster_leaves_no_process_behind(cluster):
    assert cluster["left_running"] == []


def test_without_executor_ray_nothing_imports_ray(tmp_path):
    """A sweep and a tune in a fresh process, on the local executor: ``ray`` never enters ``sys.modules``."""
    script = (f"import sys; from tecvp_jax import cli; "  # not --quiet: their progress lines (stderr) show it runs
              f"a = cli.main(['sweep', {TINY_SWEEP!r}, '--backend', 'mujoco', '--out', {str(tmp_path / 's')!r}]); "
              f"b = cli.main(['tune', {TINY_TUNE!r}, '--backend', 'mujoco', '--out', {str(tmp_path / 't')!r}]); "
              f"print(a, b, 'ray' in sys.modules)")
    done = run_with_hang_guard([sys.executable, "-c", script])
    assert done.stdout.strip().splitlines()[-1] == "0 0 False", done.stderr[-3000:]


@pytest.mark.parametrize("argv", [["sweep", TINY_SWEEP], ["tune", TINY_TUNE], ["robustness", "tuned"],
                                  ["compare", os.path.join(HERE, os.pardir, "sweeps", "tripod_grid", "best_gains.json")]])
def test_executor_ray_without_the_extra_is_one_line_exit_2_before_any_work(argv, tmp_path, monkeypatch):
    monkeypatch.setattr(executor_lib, "ray_available", lambda: False)
    out = tmp_path / "out"
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main([*argv, "--executor", "ray", "--out", str(out)])
    lines = err.getvalue().strip().splitlines()
    assert code == cli.EXIT_BAD_INPUT and len(lines) == 1, err.getvalue()
    assert "needs Ray" in lines[0] and "[ray]" in lines[0] and "pip install" in lines[0], lines
    assert os.listdir(tmp_path) == []  # nothing written: no output, no partial folder


def test_a_ray_address_where_no_head_answers_is_one_line_exit_2(tmp_path):
    if importlib.util.find_spec("ray") is None:
        pytest.skip("Ray is not installed")
    import socket

    with socket.socket() as probe:  # a loopback port that nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(["sweep", TINY_SWEEP, "--executor", "ray", "--ray-address", f"127.0.0.1:{port}",
                         "--out", str(tmp_path / "out")])
    lines = err.getvalue().strip().splitlines()
    assert code == cli.EXIT_BAD_INPUT and len(lines) == 1 and "no Ray head answers there" in lines[0], lines
    assert f"--ray-address 127.0.0.1:{port}" in lines[0]
    config = tmp_path / "cluster.yaml"  # the same address from a config: the line names the config's field
    config.write_text(open(TINY_SWEEP, encoding="utf-8").read() + f"executor: ray\nray: {{address: 127.0.0.1:{port}}}\n")
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(["sweep", str(config), "--out", str(tmp_path / "out")])
    lines = err.getvalue().strip().splitlines()
    assert code == cli.EXIT_BAD_INPUT and len(lines) == 1 and f"ray.address 127.0.0.1:{port}" in lines[0], lines
    assert sorted(os.listdir(tmp_path)) == ["cluster.yaml"]
