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
    """Into ``folder``: the plots of ``trajectory`` (a ``rollout.Trajectory``) with ``events`` marked, the
    trajectory as ``trajectory.npz``, ``metrics`` as ``metrics.json``, and a provenance record (``prov``, with
    ``inputs``) naming every file in the folder (a video written into it too)."""
    plots.plot_all(trajectory, folder, title, events)
    np.savez_compressed(os.path.join(folder, "trajectory.npz"), **trajectory._asdict())
    write_json(os.path.join(folder, "metrics.json"), metrics)
    provenance.write_folder_record(folder, prov, sorted(os.listdir(folder)), inputs=inputs)
