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
