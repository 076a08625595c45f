"""What ``tecvp identify`` writes: ``identified.json``, ``perturbations.yaml`` (ranges for a robust config),
the fit's plots and the ``mujoco.sysid`` HTML report.

``perturbations.yaml`` holds a ``perturbations:`` section (``samples``, ``seed``) whose range for each
identified key is value +- widen x (half-width of its 95 % interval), clipped to the key's allowed range in a
config; a per-leg link length gives the envelope of its six legs (the config's keys are one value for all
legs); the latency, an integer, gets value +- widen x max(half-width, 0.5 step), rounded outwards. A key the
logs could not identify keeps the range of ``tecvp robustness``'s default set where that set has one (a
comment says so), and is left out otherwise. ``ranges_from_identified`` is the same computation, used by a
config's ``perturbations: {from: DIR/identified.json, widen: 2}`` (``tuning/config.py``).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

DEFAULT_WIDEN = 2.0
DEFAULT_SAMPLES = 16


def finite_json(value):
    """``value`` (parsed-JSON types) with every non-finite float replaced by ``None`` (JSON null)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_json(v) for v in value]
    return value


def write_outputs(out: str, doc: dict, widen: float, plots: dict | None, samples: int = DEFAULT_SAMPLES,
                  seed: int = 0, report=None) -> list[str]:
    """Write the folder ``out`` (already created, empty): identified.json, perturbations.yaml, the plots and
    the report. Returns the file names written."""
    from tecvp_jax.store.atomic import atomic_json, atomic_text
    from tecvp_jax.tuning.config import ranges_from_identified

    written = []
    # strict JSON (no NaN or Infinity: what our own readers and every other JSON parser accept): null instead
    atomic_json(os.path.join(out, "identified.json"), finite_json(doc), allow_nan=False)
    written.append("identified.json")
    ranges, notes = ranges_from_identified(doc, widen)
    atomic_text(os.path.join(out, "perturbations.yaml"), perturbations_yaml(ranges, notes, widen, samples, seed))
    written.append("perturbations.yaml")
    if plots:
        written += write_plots(out, plots, doc)
    if report is not None:
        try:
            report.save(os.path.join(out, "report.html"))
            written.append("report.html")
        except (OSError, ValueError, TypeError, KeyError) as problem:  # the report is an extra: never fail the fit
            doc.setdefault("warnings", []).append(f"report.html not written ({problem})")
    return written


def perturbations_yaml(ranges: dict, notes: list[str], widen: float, samples: int, seed: int) -> str:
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
    """fit.png (each log's held-out window: logged, nominal and fitted model, four signals) and
    latency_profile.png (the profiled cost against the latency)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    logs = plots["held_out"]
    channels = [(0, "LF hip angle [rad]"), (1, "LF knee angle [rad]"), (12, "LF hip rate [rad/s]"),
                (30, "IMU rate y [rad/s]")]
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
        ax.set_xlabel("latency [control steps of 1 ms]")
        ax.set_ylabel("cost (sum of squared scaled residuals)")
        ax.set_title("latency profile: the other parameters fitted at each", fontsize=9)
        fig.tight_layout()
        fig.savefig(os.path.join(out, "latency_profile.png"), dpi=90, metadata={"Software": None})
        plt.close(fig)
        written.append("latency_profile.png")
    return written


def sysid_report(initial, fitted, covariance, half_widths, trace):
    """The ``mujoco.sysid`` report of the fit (its parameter table, interval and covariance sections, the
    optimisation trace), or None when its report package cannot be used here."""
    try:
        from mujoco.sysid.report.builder import ReportBuilder
        from mujoco.sysid.report.sections.covariance import Covariance
        from mujoco.sysid.report.sections.optimization_trace import OptimizationTrace
        from mujoco.sysid.report.sections.parameter_distribution import ParameterDistribution
        from mujoco.sysid.report.sections.parameters import ParametersTable
    except ImportError:
        return None
    rb = ReportBuilder("tecvp identify")
    rb.add_section(ParametersTable("Parameters", fitted, initial, anchor="parameters"))
    rb.add_section(ParameterDistribution(title="Parameter Distribution", opt_params=fitted, initial_params=initial,
                                         confidence_intervals=np.asarray(half_widths), anchor="param_dist"))
    rb.add_section(Covariance(title="Covariance and Correlation", anchor="cov", covariance=covariance,
                              parameter_dict=fitted))
    if trace.get("objective") and trace.get("candidate"):
        rb.add_section(OptimizationTrace(title="Optimization Trace", anchor="opt", objective=trace["objective"],
                                         candidate=trace["candidate"], bounds=fitted.get_bounds(),
                                         param_names=fitted.get_non_frozen_parameter_names()))
    return rb


def dumps(doc: dict) -> str:
    return json.dumps(doc, indent=2) + "\n"
