"""tecvp-jax: a JAX/MJX batch simulator for tuning the gains of TeCVP (Sun et al., Sensors 2023, 23, 4051).

Importing the package changes nothing in the process. ``configure()`` (called by the command line) sets the
XLA flag that avoids a CPU deadlock, JAX's compilation cache and quiet imports (``_xla``); call it before the
first JAX computation when you use the Python API.
The layers, lowest first, each a sub-package: ``model`` (robot, kinematics, terrain, MJCF), ``control``
(TeCVP and VMC), ``sim`` (MJX and C MuJoCo closed loops), ``store`` (files, provenance, caches), ``report``
(plots, videos), ``tuning`` (configs, sweeps, tuning, comparisons) and ``perf`` (benchmarks); ``cli`` is the
command line. The names below are the Python API; they load on first use, so ``import tecvp_jax`` stays cheap.
"""

import importlib as _importlib

__version__ = "0.1.0"

_API = {
    "configure": "tecvp_jax._xla",
    "TecvpError": "tecvp_jax._errors",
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
    "load_config": "tecvp_jax.tuning.experiment",
    "resolve": "tecvp_jax.tuning.experiment",
    "Experiment": "tecvp_jax.tuning.experiment",
    "Config": "tecvp_jax.tuning.config",
    "default_sweep_config": "tecvp_jax.tuning.defaults",
    "run_sweep": "tecvp_jax.tuning.sweep",
    "run_tune": "tecvp_jax.tuning.tune",
}

__all__ = ["__version__", *_API]


def __getattr__(name):
    if name in _API:
        value = getattr(_importlib.import_module(_API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'tecvp_jax' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_API))
