"""tecvp-jax: a JAX/MJX batch simulator for tuning the gains of TeCVP (Sun et al., Sensors 2023, 23, 4051).

Importing the package sets the XLA flag that avoids a CPU deadlock (see ``_xla``) before JAX initialises,
and silences the two "Failed to import warp" lines that ``mujoco.mjx`` prints where Warp is absent (``_quiet``).
The layers, lowest first, each a sub-package: ``model`` (robot, kinematics, terrain, MJCF), ``control``
(TeCVP and VMC), ``sim`` (MJX and C MuJoCo closed loops), ``store`` (files, provenance, caches), ``report``
(plots, videos), ``tuning`` (configs, sweeps, tuning, comparisons) and ``perf`` (benchmarks); ``cli`` is the
command line. The names below are the Python API; they load on first use, so ``import tecvp_jax`` stays cheap.
"""

from tecvp_jax import _quiet, _xla  # noqa: F401  (_xla must run before jax is imported)

_quiet.install()  # no "Failed to import warp" lines from mujoco.mjx where Warp is not installed

__version__ = "0.1.0"

_API = {
    "make_scenario": "tecvp_jax.sim.scenarios",
    "simulate": "tecvp_jax.sim.simulate",
    "SimulationResult": "tecvp_jax.sim.simulate",
    "tuned_gains": "tecvp_jax.control.gains",
    "table3_gains": "tecvp_jax.control.gains",
    "table4_gains": "tecvp_jax.control.gains",
    "TecvpGains": "tecvp_jax.control.gains",
    "StanceGains": "tecvp_jax.control.gains",
    "SwingGains": "tecvp_jax.control.gains",
    "WheeledGains": "tecvp_jax.control.gains",
    "VmcGains": "tecvp_jax.control.gains",
    "load_gains": "tecvp_jax.store.gains_io",
    "save_gains": "tecvp_jax.store.gains_io",
    "load_config": "tecvp_jax.tuning.config",
    "default_sweep_config": "tecvp_jax.tuning.defaults",
    "run_sweep": "tecvp_jax.tuning.sweep",
    "run_tune": "tecvp_jax.tuning.tune",
}

__all__ = ["__version__", *_API]


def __getattr__(name):
    if name in _API:
        import importlib

        value = getattr(importlib.import_module(_API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'tecvp_jax' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_API))
