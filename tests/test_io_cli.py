import json
import os
import platform
import sys

import numpy as np
import pytest
from _progress import run_with_hang_guard
from conftest import assert_provenance

from tecvp_jax import _xla, cli
from tecvp_jax.control import gains
from tecvp_jax.sim import events
from tecvp_jax.store import gains_io, program_cache


def test_xla_flag_is_added_once_and_user_flags_are_kept():
    assert _xla.merged_xla_flags("", "aarch64") == _xla.DEADLOCK_FLAG
    assert _xla.merged_xla_flags("", "x86_64") == f"{_xla.DEADLOCK_FLAG} {_xla.ISA_FLAG}"
    merged = _xla.merged_xla_flags("--xla_cpu_multi_thread_eigen=false", "x86_64")
    assert merged.startswith("--xla_cpu_multi_thread_eigen=false") and _xla.DEADLOCK_FLAG in merged
    own = "--xla_cpu_enable_concurrency_optimized_scheduler=true --xla_cpu_max_isa=AVX512"
    assert _xla.merged_xla_flags(own, "x86_64") == own
    assert _xla.DEADLOCK_FLAG_NAME in os.environ["XLA_FLAGS"]
    assert (_xla.ISA_FLAG_NAME in os.environ["XLA_FLAGS"]) == (platform.machine().lower() in ("x86_64", "amd64"))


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
    (["simulate", "tripod", "--backend", "bullet"], "argument --backend: invalid choice: 'bullet'"),
    (["simulate", "tripod", "--video", "clip.avi"], "--video: clip.avi must end in .gif or .mp4"),
    (["simulate", "tripod", "--video", "no/such/clip.gif"], "--video: folder"),
    (["simulate", "tripod", "--video-fps", "0"], "--video-fps: must be in (0, 1000]"),
])
def test_cli_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, args, fragment):
    out = tmp_path / "out"
    proc = run_with_hang_guard([sys.executable, "-m", "tecvp_jax.cli", *args, "--out", str(out)], cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("tecvp:")]
    assert len(lines) == 1 and fragment in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists() and not any(p.name.startswith(".tecvp-tmp") for p in tmp_path.iterdir())


def test_the_startup_probe_readies_the_default_sweeps_own_program():
    """`tecvp bench`'s startup figure is the program the default sweep runs: its config's backend (mujoco: the JAX
    step functions compiled for the config's batch), not the MJX program it measured before."""
    from tecvp_jax.perf import bench
    from tecvp_jax.tuning import evaluate as ev
    from tecvp_jax.tuning import experiment

    exp, _ = experiment.load_config(None)
    cfg = exp.config
    probe = bench._startup_probe()
    assert probe["backend"] == cfg.backend == "mujoco" and probe["batch"] == cfg.batch_size
    assert probe["import_s"] <= probe["ready_s"] and probe["program_from_cache"] is None
    key = ev.scenario_key(cfg.controller, cfg.scenarios[0])
    assert ev.compilations(key, "mujoco", exp.perturbation_spec) == 1  # compiled for that batch, once


def test_bench_refuses_an_unwritable_json_path_before_measuring(tmp_path, capsys):
    assert cli.main(["bench", "--json", str(tmp_path / "no" / "such" / "bench.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--json: folder" in err and not (tmp_path / "no").exists()


def test_compilation_cache_defaults_respect_the_user():
    env = _xla.compilation_cache_env({"HOME": "/h", "XDG_CACHE_HOME": "/c"})
    assert env == {"JAX_COMPILATION_CACHE_DIR": "/c/tecvp-jax/jax", "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "1"}
    assert _xla.compilation_cache_env({"JAX_COMPILATION_CACHE_DIR": "/mine"}) == {}
    assert _xla.compilation_cache_env({"TECVP_COMPILATION_CACHE": "0"}) == {}
    kept = _xla.compilation_cache_env({"XDG_CACHE_HOME": "/c", "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "5"})
    assert "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in kept


def test_program_cache_exports_once_and_reloads(tmp_path, monkeypatch):
    """A program traced in one process is read back (not traced) by the next, and gives the same result."""
    import jax.numpy as jnp

    monkeypatch.setenv("TECVP_PROGRAM_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("TECVP_COMPILATION_CACHE", "1")
    traced = []

    def fn(a, b):
        traced.append(1)
        return {"sum": jnp.sum(a * b), "max": jnp.max(a)}

    x, y = jnp.arange(6.0).reshape(2, 3), jnp.ones((2, 3))
    first = program_cache.CachedProgram(fn, "test/one")
    out = first(x, y)
    assert first.loaded_from_cache == 0 and len(traced) == 1 and len(os.listdir(tmp_path)) == 1
    second = program_cache.CachedProgram(fn, "test/one")  # a fresh process would start like this
    again = second(x, y)
    assert second.loaded_from_cache == 1 and len(traced) == 1  # not traced again
    assert float(again["sum"]) == float(out["sum"]) == 15.0 and float(again["max"]) == 5.0
    other = program_cache.CachedProgram(fn, "test/two")  # another key: another program
    other(x, y)
    assert other.loaded_from_cache == 0 and len(os.listdir(tmp_path)) == 2
    first(jnp.ones((4, 3)), jnp.ones((4, 3)))  # another shape compiles once more
    assert first.compilations() == 2
    assert program_cache.cache_dir({"TECVP_COMPILATION_CACHE": "0"}) is None
    assert program_cache.cache_dir({"XDG_CACHE_HOME": "/c"}) == "/c/tecvp-jax/programs"


def test_simulate_on_the_mujoco_backend(tmp_path):
    """One tripod period on C MuJoCo through the CLI: the robot walks the plan and the file says how."""
    out = tmp_path / "sim"
    assert cli.main(["simulate", "tripod", "--periods", "1", "--backend", "mujoco", "--out", str(out)]) == 0
    metrics = json.load(open(out / "metrics.json"))
    assert metrics["backend"] == "mujoco" and not metrics["fell"]
    assert metrics["progress_ratio"] >= 0.9 and metrics["z_rmse_m"] <= 0.005
    # the ideal robot walks its period without a push, a joint at its stop, a foot that slips or a NaN
    assert metrics["events"] == dict.fromkeys(events.EVENT_KEYS)
    assert os.path.getsize(out / "trajectory.npz") > 0
    # provenance: simulate reads no config, so its digest is that of its resolved inputs, gains included
    from tecvp_jax.store import provenance

    assert_provenance(metrics["provenance"], provenance.digest(metrics["inputs"]), "mujoco",
                      "tecvp simulate tripod --periods 1")
    assert metrics["inputs"]["gains"]["stance"]["K"] == [float(x) for x in gains.tuned_gains().stance.K]
    assert metrics["provenance"]["seed"] is None  # no random draws
    # only what applies to a tripod: its periods, no slope and no terrain variant (issue 14 item 7)
    assert metrics["inputs"]["periods"] == 1 and "variant" not in metrics and "slope_deg" not in metrics
    assert not {"variant", "slope_deg"} & set(metrics["inputs"])
    records = provenance.folder_records(out)
    assert set(records) == {"metrics.json", "trajectory.npz", "torso_xz.png", "attitude.png", "contact_forces.png"}
    assert records["trajectory.npz"]["config_sha256"] == metrics["provenance"]["config_sha256"]


def test_every_option_of_every_subcommand_states_its_default():
    """`tecvp CMD --help` lists each option with its default (flags excepted: they default to off)."""
    import argparse

    parser = cli._build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert set(subparsers.choices) == {"simulate", "sweep", "tune", "compare", "robustness", "bench", "schema", "robot",
                                       "record", "identify", "export", "report"}
    for name, sub in subparsers.choices.items():
        text = sub.format_help()
        for action in sub._actions:
            if action.nargs == 0 or not action.option_strings:  # flags, --help, positionals
                continue
            assert action.help, (name, action.dest)
            shown = sub._get_formatter()._get_help_string(action) % {"default": action.default}
            assert "default" in shown, (name, action.dest, shown)
            assert action.option_strings[-1] in text


def test_batch_256_mjx_rollout_completes_and_keeps_the_users_xla_flags():
    """docs/engineering.md, "Facts the code relies on": batch >= 128 deadlocked on this CPU without the scheduler flag. A fresh process
    with a user flag of its own runs a batch of 256 MJX rollouts to the end (``_progress.IDLE_S`` without a line
    from it turns a hang into a failure), and its XLA_FLAGS hold both the user's flag and ours."""
    code = "\n".join([
        "import json, os",
        "import numpy as np",
        "import tecvp_jax",
        "tecvp_jax.configure()",
        "from tecvp_jax.control import gains",
        "from tecvp_jax.tuning import evaluate as ev",
        "prog = ev.program(ev.ScenarioKey('tecvp', 'tripod', None, 1, 0.02))",
        "print('program built; compiling and running 256 rollouts', flush=True)",
        "flat = np.stack([prog.layout.flatten(gains.tuned_gains())] * 256).astype(np.float32)",
        "metrics = prog.batched(flat, ev.stack_terrains([prog.scenario.terrain] * 256))",
        "print(json.dumps({'flags': os.environ['XLA_FLAGS'], 'rollouts': int(np.asarray(metrics['fell']).size),",
        "                  'standing': int(np.sum(~np.asarray(metrics['fell'])))}))",
    ])
    env = {**os.environ, "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=true"}
    proc = run_with_hang_guard([sys.executable, "-c", code], env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["rollouts"] == 256 and result["standing"] == 256
    assert "--xla_cpu_multi_thread_eigen=true" in result["flags"] and _xla.DEADLOCK_FLAG in result["flags"]


def test_simulate_renders_a_video_offscreen(tmp_path):
    """`--video clip.gif`: MuJoCo's offscreen renderer (MUJOCO_GL=egl set by the command) draws one frame
    per 1/fps s of the recorded rollout; the robot moves between the first and the last frame."""
    from PIL import Image

    clip = tmp_path / "clip.gif"
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    proc = run_with_hang_guard([sys.executable, "-m", "tecvp_jax.cli", "simulate", "tripod", "--periods", "1",
                                "--backend", "mujoco", "--video", str(clip), "--video-fps", "4",
                                "--out", str(tmp_path / "sim")], env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    image = Image.open(clip)
    assert image.size == (480, 270) and image.n_frames == 10  # 2.5 s at 4 frames per second
    image.seek(0)
    first = np.asarray(image.convert("RGB"), np.float32)
    image.seek(image.n_frames - 1)
    last = np.asarray(image.convert("RGB"), np.float32)
    assert first.std() > 10  # a scene, not a blank frame
    assert np.mean(np.abs(first - last)) > 1.0  # the legs moved
    metrics = json.load(open(tmp_path / "sim" / "metrics.json"))
    assert metrics["video"]["frames"] == 10


def test_mjx_import_prints_no_warp_absent_lines_but_real_warnings_show(tmp_path):
    """Issue 14 item 2: `mujoco.mjx` prints "Failed to import warp: ..." twice where Warp is absent. A fresh
    process that runs the command line and imports MJX (as every simulating command does) prints neither line,
    while a real warning and an error line of the command still reach the user."""
    from tecvp_jax import _quiet

    code = "\n".join([
        "import sys, warnings",
        "from tecvp_jax import cli",
        "code = cli.main(['sweep', 'absent.yaml'])",  # the command line configures the process first
        "import mujoco.mjx",
        "warnings.warn('a real warning')",
        "sys.exit(code)",
    ])
    proc = run_with_hang_guard([sys.executable, "-c", code], cwd=tmp_path)
    both = proc.stdout + proc.stderr
    assert proc.returncode == 2, both
    assert "Failed to import" not in both and "warp" not in both, both
    assert "UserWarning: a real warning" in proc.stderr
    assert "tecvp: error: absent.yaml: cannot read config" in proc.stderr
    # the filter drops exactly the two Warp-absent lines: a broken Warp still says so
    text = ("Failed to import warp: No module named 'warp'\nFailed to import warp: CUDA driver too old\n"
            "Failed to import mujoco_warp: No module named 'warp'\nother\n")
    assert _quiet.without_warp_absent_lines(text) == "Failed to import warp: CUDA driver too old\nother\n"


@pytest.mark.parametrize("argv,applies,absent", [
    (["simulate", "switching"], {}, {"variant", "slope_deg", "periods"}),
    (["simulate", "tripod", "--periods", "3"], {"periods": 3}, {"variant", "slope_deg"}),
    (["simulate", "wheeled_slope", "--variant", "one_side", "--slope-deg", "7"],
     {"variant": "one_side", "slope_deg": 7.0}, {"periods"}),
])
def test_simulate_records_only_the_options_that_apply(argv, applies, absent):
    """metrics.json's inputs (and its top-level scenario fields) name only the options the scenario reads:
    `simulate switching` used to record `variant: all, slope_deg: 10` beside a top-level `variant: null`."""
    args = cli._build_parser().parse_args(argv)
    inputs = cli.simulate_inputs(args, {"stance": {}})
    assert {k: inputs[k] for k in applies} == applies and not absent & set(inputs)
    assert inputs["scenario"] == argv[1] and inputs["gains"] == {"stance": {}}


def test_importing_every_module_changes_nothing_in_the_process():
    """Issue 30 item 6: ``import tecvp_jax`` and every module under it leave the environment, the import hooks
    and JAX's monitoring listeners as they were; ``tecvp_jax.configure()`` then sets the flags and the hook."""
    code = "\n".join([
        "import json, os, pkgutil, importlib, sys",
        "import jax",
        "from jax._src import monitoring",
        "ours = lambda: sum(type(f).__module__.startswith('tecvp_jax') for f in sys.meta_path)",
        "before = (dict(os.environ), ours(), len(monitoring.get_event_duration_listeners()))",
        "import tecvp_jax",
        "for info in pkgutil.walk_packages(tecvp_jax.__path__, 'tecvp_jax.'):",
        "    if info.name not in ('tecvp_jax.perf.cluster_bench',):",
        "        importlib.import_module(info.name)",
        "after = (dict(os.environ), ours(), len(monitoring.get_event_duration_listeners()))",
        "changed = sorted(k for k in set(before[0]) | set(after[0]) if before[0].get(k) != after[0].get(k))",
        "tecvp_jax.configure()",
        "print(json.dumps({'changed': changed, 'hooks': [before[1], after[1], ours()],",
        "                  'listeners': [before[2], after[2]], 'flags': os.environ.get('XLA_FLAGS', '')}))",
    ])
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_COMPILATION_CACHE_DIR")}
    proc = run_with_hang_guard([sys.executable, "-c", code], env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["changed"] == [] and result["listeners"][0] == result["listeners"][1], result
    hooks = result["hooks"]
    assert hooks == [0, 0, 1], result  # none of ours on import; configure() installs the one hook
    assert _xla.DEADLOCK_FLAG in result["flags"]


def test_every_refusal_of_the_package_is_a_tecvp_error():
    """Issue 30 item 5: one base for every exception class the package defines, so that ``cli.main`` catches them
    once (one line, exit 2) and a Python caller can too."""
    import importlib
    import inspect
    import pkgutil

    import tecvp_jax
    from tecvp_jax._errors import TecvpError

    found, outside = [], []
    for info in pkgutil.walk_packages(tecvp_jax.__path__, "tecvp_jax."):
        if info.name == "tecvp_jax.perf.cluster_bench":
            continue
        module = importlib.import_module(info.name)
        for name, value in vars(module).items():
            if inspect.isclass(value) and issubclass(value, BaseException) and value.__module__ == info.name:
                found.append(name)
                if not issubclass(value, TecvpError):
                    outside.append(f"{info.name}.{name}")
    assert len(found) >= 17 and not outside, outside
