"""What ``tecvp identify`` writes: ``identified.json``, ``perturbations.yaml`` (ranges for a robust config),
the fit's plots, ``fit_traces.csv`` (the held-out windows the plots show) and ``report.html``
(``identify/html_report.py``, offline).

``perturbations.yaml`` holds a ``perturbations:`` section (``samples``, ``seed``) whose range for each
identified key is value +- widen x (half-width of its 95 % interval), clipped to the key's allowed range in a
config; a per-leg link length gives the envelope of its six legs (the config's keys are one value for all
legs); the latency, an integer, gets value +- widen x max(half-width, 0.5 step), rounded outwards. A key the
logs could not identify keeps the range of ``tecvp robustness``'s default set where that set has one (a
comment says so), and is left out otherwise. ``ranges_from_identified`` is the same computation, used by a
config's ``perturbations: {from: DIR/identified.json, widen: 2}`` (``tuning/config.py``).
"""

from __future__ import annotations

import csv
import json
import math
import os

import numpy as np

from tecvp_jax.sim import perturbation_keys
from tecvp_jax.store import identified_io
from tecvp_jax.store.atomic import atomic_text, atomic_write
from tecvp_jax.tuning.config import ranges_from_identified


def write_outputs(out: str, doc: dict, widen: float, plots: dict | None, samples: int = perturbation_keys.IDENTIFIED_SAMPLES,
                  seed: int = 0) -> list[str]:
    """Write the folder ``out``: identified.json, perturbations.yaml, the plots and their traces.

    Args:
      out: the folder, already created and empty.
      doc: the identified.json document (non-finite numbers are written as null).
      widen: the factor on each 95 % half-width in perturbations.yaml's ranges.
      plots: ``{"held_out": fit.held_out_signals(...)}`` for fit.png, latency_profile.png and fit_traces.csv, or
        None for no plots.
      samples: perturbations.yaml's ``samples``.
      seed: perturbations.yaml's ``seed``.

    Returns:
      The file names written (report.html, written after the provenance record by ``html_report.write``, is not
      among them).
    """

    written = []
    identified_io.write_identified(os.path.join(out, "identified.json"), doc)
    written.append("identified.json")
    ranges, notes = ranges_from_identified(doc, widen)
    atomic_text(os.path.join(out, "perturbations.yaml"), perturbations_yaml(ranges, notes, widen, samples, seed))
    written.append("perturbations.yaml")
    if plots:
        written += write_plots(out, plots, doc)
        written.append(write_traces(out, plots["held_out"]))
    return written


FIT_CHANNELS = ((0, "LF hip angle [rad]"), (1, "LF knee angle [rad]"), (12, "LF hip rate [rad/s]"),
                (30, "IMU rate y [rad/s]"))  # the residual channels fit.png and fit_traces.csv show
TRACES = "fit_traces.csv"
TRACE_SERIES = ("logged", "nominal", "fitted")  # fit_traces.csv: <channel label> | <series> columns


def write_traces(out: str, held_out: list[dict]) -> str:
    """fit_traces.csv: per log and time step of its held-out window, each ``FIT_CHANNELS`` signal three times.

    The signal as logged, replayed by the nominal model and by the fitted one (``TRACE_SERIES``).

    Args:
      out: the output folder.
      held_out: ``fit.held_out_signals``' entries.

    Returns:
      The file name, ``TRACES``.
    """


    header = ["log", "time_s"] + [f"{label} | {series}" for _, label in FIT_CHANNELS for series in TRACE_SERIES]

    def write_csv(tmp):
        with open(tmp, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow(header)
            for entry in held_out:
                name = os.path.basename(entry["path"])
                for i, t in enumerate(entry["time_s"]):
                    row = [name, f"{float(t):.6g}"]
                    for c, _ in FIT_CHANNELS:
                        row += [f"{float(entry[k][i, c]):.6g}" for k in ("measured", "before", "after")]
                    writer.writerow(row)
    atomic_write(os.path.join(out, TRACES), write_csv)
    return TRACES


def identified_document(found) -> dict:
    """identified.json's document (this module's docstring) of what ``fit.identify`` found.

    Args:
      found: a ``fit.Identification``.

    Returns:
      The JSON-ready document, schema ``identified_io.SCHEMA``: asked, parameters, residual, conditioning, logs,
      the fit's settings (without the robot and its control period) and warnings.
    """
    settings = {k: v for k, v in found.settings._asdict().items() if k not in ("robot", "dt_s")}
    return {"schema": identified_io.SCHEMA, "asked": list(found.asked), "parameters": found.parameters,
            "residual": found.residual, "conditioning": found.conditioning, "logs": found.logs,
            "settings": {**settings, "threads": None}, "warnings": found.warnings}


def correlation_block(free: list, fit) -> dict | None:
    """identified.json's ``correlation``: the correlation of the fitted parameters ``free``.

    It comes from the Gauss-Newton covariance (J^T J)^-1 at the optimum, the windows' initial velocities
    marginalised.

    Args:
      free: the fitted parameter names, in the order of ``fit.x``.
      fit: the ``problem.Fit``.

    Returns:
      {keys, matrix (len(free) x len(free), entries in [-1, 1]), from}; None with fewer than two parameters.
    """
    if len(free) < 2:
        return None
    jac = np.asarray(fit.jacobian, np.float64)
    cov = np.linalg.pinv(jac.T @ jac)[:len(free), :len(free)]
    scale = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    corr = np.clip(cov / np.outer(scale, scale), -1.0, 1.0)
    return {"keys": list(free), "matrix": [[float(v) for v in row] for row in corr],
            "from": "Gauss-Newton covariance (J^T J)^-1 at the optimum, initial velocities marginalised"}


def perturbations_yaml(ranges: dict, notes: list[str], widen: float, samples: int, seed: int) -> str:
    """perturbations.yaml's text: a commented ``perturbations:`` section of ``samples``, ``seed`` and the ranges.

    Args:
      ranges: key -> (low, high) (``config.ranges_from_identified``); int bounds for the latency.
      notes: comment lines (the keys that were not identified).
      widen: the factor the ranges were widened by, for the comment.
      samples: the section's ``samples``.
      seed: the section's ``seed``.

    Returns:
      The YAML text, ending in a newline.
    """
    lines = ["# written by tecvp identify: each identified key's range is value +- widen x (95 % half-width)",
             f"# widen = {widen:g}; a robust config can also say perturbations: {{from: identified.json, widen: {widen:g}}}"]
    lines += [f"# {n}" for n in notes]
    lines += ["perturbations:", f"  samples: {samples}", f"  seed: {seed}"]
    for key in sorted(ranges):
        low, high = ranges[key]
        if isinstance(low, int):
            lines.append(f"  {key}: {{low: {low}, high: {high}}}")
        else:
            lines.append(f"  {key}: {{low: {_num(low)}, high: {_num(high)}}}")
    return "\n".join(lines) + "\n"


def _num(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else "null"


def write_plots(out: str, plots: dict, doc: dict) -> list[str]:
    """fit.png and, with a profiled latency, latency_profile.png.

    fit.png shows each log's held-out window (logged, nominal and fitted model, four signals); latency_profile.png
    the profiled cost against the latency.

    Args:
      out: the output folder.
      plots: ``{"held_out": fit.held_out_signals(...)}``.
      doc: the identified.json document (its ``parameters.latency_steps.profile_cost``).

    Returns:
      The names of the files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    logs = plots["held_out"]
    channels = FIT_CHANNELS
    fig, axes = plt.subplots(len(logs), len(channels), figsize=(4 * len(channels), 2.6 * len(logs)), squeeze=False)
    for row, entry in enumerate(logs):
        t = entry["time_s"]
        for col, (c, label) in enumerate(channels):
            ax = axes[row, col]
            ax.plot(t, entry["measured"][:, c], "k.", ms=3, label="logged")
            ax.plot(t, entry["before"][:, c], "-", color="tab:red", label="nominal model")
            ax.plot(t, entry["after"][:, c], "-", color="tab:blue", label="fitted model")
            ax.set_title(f"{os.path.basename(entry['path'])}: {label}", fontsize=8)
            ax.set_xlabel("time [s]", fontsize=8)
            ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("held-out window of each log (never fitted): replay from the logged state", fontsize=9)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "fit.png"), dpi=90, metadata={"Software": None})
    plt.close(fig)
    written.append("fit.png")
    latency = doc["parameters"].get("latency_steps")
    if latency is not None:
        prof = latency["profile_cost"]
        keys = sorted(int(k) for k in prof)
        fig, ax = plt.subplots(figsize=(5, 3))
        ax.plot(keys, [prof[str(k)] for k in keys], "o-")
        ax.set_yscale("log")
        ax.set_xlabel("latency [control periods of the robot]")
        ax.set_ylabel("cost (sum of squared scaled residuals)")
        ax.set_title("latency profile: the other parameters fitted at each", fontsize=9)
        fig.tight_layout()
        fig.savefig(os.path.join(out, "latency_profile.png"), dpi=90, metadata={"Software": None})
        plt.close(fig)
        written.append("latency_profile.png")
    return written


def dumps(doc: dict) -> str:
    """``doc`` as indented JSON text.

    Args:
      doc: a JSON-ready document.

    Returns:
      The text, ending in a newline.
    """
    return json.dumps(doc, indent=2) + "\n"
