import json
import os
import subprocess
import sys

import pytest

from tecvp_jax import _xla, gains, gains_io


def test_xla_flag_is_added_once_and_user_flags_are_kept():
    assert _xla.merged_xla_flags("") == _xla.DEADLOCK_FLAG
    merged = _xla.merged_xla_flags("--xla_cpu_multi_thread_eigen=false")
    assert merged.startswith("--xla_cpu_multi_thread_eigen=false") and _xla.DEADLOCK_FLAG in merged
    own = "--xla_cpu_enable_concurrency_optimized_scheduler=true"
    assert _xla.merged_xla_flags(own) == own
    assert _xla.DEADLOCK_FLAG_NAME in os.environ["XLA_FLAGS"]


def test_gains_file_round_trip(tmp_path):
    path = tmp_path / "g.json"
    for controller, g in (("tecvp", gains.tuned_gains()), ("vmc", gains.table4_gains())):
        gains_io.save_gains(str(path), g)
        back = gains_io.load_gains(str(path), controller)
        assert gains_io.gains_to_dict(back) == gains_io.gains_to_dict(g)


@pytest.mark.parametrize("doc,fragment", [
    ({"schema": "other/1"}, "schema must be"),
    ({"schema": "tecvp-gains/1", "swing": {"Kdf": [1, 1], "Kkf": [1, 1]}}, "stance is missing"),
    ({**gains_io.gains_to_dict(gains.tuned_gains()), "schema": "tecvp-gains/1", "stance": {"K": [1, 1], "Kd": [1, 1], "Kk": [1, 1]}}, "stance.K must be a list of 4"),
    ({**gains_io.gains_to_dict(gains.tuned_gains()), "schema": "tecvp-gains/1", "swing": {"Kdf": [1, -1], "Kkf": [1, 1]}}, "swing.Kdf must hold finite positive"),
])
def test_gains_file_refusals_name_the_key(tmp_path, doc, fragment):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(gains_io.GainsFileError, match=fragment):
        gains_io.load_gains(str(path), "tecvp")


@pytest.mark.parametrize("args,fragment", [
    (["simulate", "hover"], "argument scenario: invalid choice"),
    (["simulate", "wheeled_slope", "--slope-deg", "50"], "--slope-deg: 50.0 is outside"),
    (["simulate", "tripod", "--gain-set", "nope"], "--gain-set: unknown tecvp gain set"),
    (["simulate", "tripod", "--periods", "0"], "--periods: 0 must be a positive integer"),
    (["simulate", "tripod", "--gains", "missing.json"], "--gains missing.json: cannot read"),
])
def test_cli_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, args, fragment):
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "tecvp_jax.cli", *args, "--out", str(out)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("tecvp:")]
    assert len(lines) == 1 and fragment in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists() and not any(p.name.startswith(".tecvp-tmp") for p in tmp_path.iterdir())


def test_compilation_cache_defaults_respect_the_user():
    env = _xla.compilation_cache_env({"HOME": "/h", "XDG_CACHE_HOME": "/c"})
    assert env == {"JAX_COMPILATION_CACHE_DIR": "/c/tecvp-jax/jax", "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "1"}
    assert _xla.compilation_cache_env({"JAX_COMPILATION_CACHE_DIR": "/mine"}) == {}
    assert _xla.compilation_cache_env({"TECVP_COMPILATION_CACHE": "0"}) == {}
    kept = _xla.compilation_cache_env({"XDG_CACHE_HOME": "/c", "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "5"})
    assert "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in kept
