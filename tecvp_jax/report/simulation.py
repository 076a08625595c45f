"""The output folder of one rollout (``tecvp simulate``): ``metrics.json``, ``trajectory.npz``, the plots of
``plots.plot_all`` and the folder's provenance record (``store.provenance``).

``write_simulation`` fills a folder the caller owns (``store.atomic.atomic_folder`` publishes it whole);
``SUMMARY_KEYS`` are the metrics the command prints as its one JSON line.
"""

from __future__ import annotations

import os

import numpy as np

from tecvp_jax.report import plots
from tecvp_jax.store import provenance
from tecvp_jax.store.atomic import write_json

SUMMARY_KEYS = ("status", "fell", "survival_fraction", "x_rmse_m", "z_rmse_m", "roll_max_abs_rad", "pitch_max_abs_rad",
                "progress_ratio", "active_wheel_min_fz_n", "active_wheel_contact_fraction", "passive_wheel_fz_min_n",
                "passive_wheel_fz_max_n", "wall_time_s")


def metrics_document(result, scenario: str, controller: str, options: dict, gains_source: str, backend: str,
                     duration_s: float, prov: dict, inputs: dict, version: str, perturbed: dict | None = None,
                     draw: dict | None = None) -> dict:
    """``metrics.json`` of one rollout (``tecvp simulate``), in its key order.

    Args:
      result: the ``sim.simulate.SimulationResult`` (its metrics, events, wall and compile time [s]).
      scenario: the scenario's name; controller: ``tecvp`` or ``vmc``.
      options: the scenario's options that were given (periods, variant, slope_deg, duration_s, ...).
      gains_source: the gains file's absolute path, or the gain set's name.
      backend: ``mjx`` or ``mujoco``.
      duration_s: the simulated time [s].
      prov: the command's provenance record (``store.provenance.record``); inputs: its resolved inputs.
      version: the package's version.
      perturbed: for a perturbed draw, its source, index, samples, seed and ranges (None: the ideal robot).
      draw: the values that draw took (with ``perturbed``).

    Returns:
      The document ``write_simulation`` writes as metrics.json.
    """
    return {
        "scenario": scenario,
        "controller": controller,
        **options,
        "gains": gains_source,
        "robot": prov["robot"],
        "backend": backend,
        **({"perturbations": perturbed, "draw": draw} if perturbed is not None else {}),
        **result.metrics,
        "events": result.events,
        "sim_time_s": duration_s,
        "wall_time_s": result.wall_time_s,
        "compile_time_s": result.compile_time_s,
        "command": prov["command"],
        "version": version,
        "inputs": inputs,
        "provenance": prov,
    }


def write_simulation(folder: str, trajectory, events, metrics: dict, title: str, prov: dict, inputs: dict) -> None:
    """Write one rollout's outputs into ``folder`` (not atomic itself: the caller publishes the folder).

    Writes the plots of ``plots.plot_all``, the trajectory as ``trajectory.npz`` (one array per field),
    ``metrics`` as ``metrics.json``, and last the provenance record naming every file then in the folder (a
    video already written into it included).

    Args:
      folder: the folder to fill.
      trajectory: the recorded trajectory (``rollout.StepRecord`` of numpy arrays, leading axis T).
      events: ``sim/events.find_events``' dict, marked on the plots (None: no marks).
      metrics: the JSON-ready metrics.
      title: the plots' title.
      prov: the provenance block (``provenance.record``).
      inputs: the command's resolved inputs, recorded with it.
    """
    plots.plot_all(trajectory, folder, title, events)
    np.savez_compressed(os.path.join(folder, "trajectory.npz"), **trajectory._asdict())
    write_json(os.path.join(folder, "metrics.json"), metrics)
    provenance.write_folder_record(folder, prov, sorted(os.listdir(folder)), inputs=inputs)
