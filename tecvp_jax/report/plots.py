"""Plots like the paper's: torso x and z against the reference (Fig. 10), roll and pitch (Fig. 13), wheel
contact forces (Fig. 15, 17, 19). Input: a recorded trajectory (``rollout.StepRecord`` of numpy arrays) and
its events (``sim/events.find_events``), marked on every time axis: the push as a shaded interval, the first
joint stop, slip and non-finite value as vertical lines named in the legend."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import ticker  # noqa: E402

from tecvp_jax.model import robot  # noqa: E402
from tecvp_jax.report.statuses import HOLLOW_MARKERS, STATUS_LOOKS  # noqa: E402
from tecvp_jax.sim import metrics as metrics_lib  # noqa: E402
from tecvp_jax.sim.metrics import STATUSES  # noqa: E402

# marker and colour of each status other than ok (``statuses.STATUS_LOOKS``)
STATUS_STYLE = {name: (look.marker, look.colour) for name, look in STATUS_LOOKS.items() if name != STATUSES[0]}


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# the vertical line of each event: (events key, its name's key, label, colour, line style)
EVENT_LINES = (("first_joint_stop_s", "first_joint_stop_joint", "joint stop", "tab:pink", "--"),
               ("first_slip_s", "first_slip_contact", "slip", "tab:olive", "-."),
               ("first_nonfinite_s", None, "non-finite", "black", ":"))


def mark_events(axes, events, legend_ax=None):
    """Shade the push and draw a line at each first event (``sim/events.py``) on every axis of ``axes``.

    Args:
      axes: matplotlib axes whose x axis is time [s].
      events: ``sim/events.find_events``' dict (None or empty: nothing drawn).
      legend_ax: the axis whose legend names the events with their times [s] (and joint or contact).
    """
    if not events:
        return
    for i, ax in enumerate(axes):
        first = ax is legend_ax
        if events.get("push_s") is not None:
            t0, t1 = events["push_s"]
            ax.axvspan(t0, t1, color="tab:cyan", alpha=0.25, lw=0,
                       label=f"push {t0:g}-{t1:g} s" if first else None)
        for key, name_key, label, colour, style in EVENT_LINES:
            if events.get(key) is None:
                continue
            name = f" ({events[name_key]})" if name_key and events.get(name_key) else ""
            ax.axvline(events[key], color=colour, ls=style, lw=1.8,
                       label=f"first {label} {events[key]:g} s{name}" if first else None)


def plot_torso_xz(traj, path, title, events=None):
    """Torso CoM x and z [m], measured and desired, against time (cf. Fig. 10).

    Args:
      traj: a recorded trajectory (``rollout.StepRecord`` of numpy arrays, leading axis T).
      path: the PNG file to write.
      title: the start of the figure's title (the run's name).
      events: ``sim/events.find_events``' dict, marked on the time axes (None: no marks).
    """
    t = np.asarray(traj.time)
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for ax, i, label in ((axes[0], 0, "x [m]"), (axes[1], 1, "z [m]")):
        ax.plot(t, traj.reference_pose[:, i], color="tab:green", label="desired")
        ax.plot(t, traj.torso_pose[:, i], color="tab:red", label="measured")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    mark_events(axes, events, axes[0])
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"{title}: torso CoM (cf. Fig. 10)")
    axes[1].set_xlabel("time [s]")
    _save(fig, path)


def plot_attitude(traj, path, title, events=None):
    """Torso roll and pitch [rad] against time (cf. Fig. 13).

    Args:
      traj: a recorded trajectory (``rollout.StepRecord`` of numpy arrays, leading axis T).
      path: the PNG file to write.
      title: the start of the figure's title (the run's name).
      events: ``sim/events.find_events``' dict, marked on the time axes (None: no marks).
    """
    t = np.asarray(traj.time)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(t, traj.torso_pose[:, 2], label="roll")
    ax.plot(t, traj.torso_pose[:, 3], label="pitch")
    mark_events([ax], events, ax)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("angle [rad]")
    ax.set_title(f"{title}: torso posture (cf. Fig. 13)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def plot_contact_forces(traj, path, title, events=None):
    """Contact normal forces [N] against time: the active wheel, the knee wheels, the feet (cf. Fig. 15).

    Args:
      traj: a recorded trajectory (``rollout.StepRecord`` of numpy arrays, leading axis T).
      path: the PNG file to write.
      title: the start of the figure's title (the run's name).
      events: ``sim/events.find_events``' dict, marked on the time axes (None: no marks).
    """
    t = np.asarray(traj.time)
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    axes[0].plot(t, traj.active_wheel_force, color="k")
    axes[0].set_ylabel("active wheel [N]")
    for i, name in enumerate(robot.LEG_NAMES):
        if name in ("LF", "RF", "LR", "RR") or np.any(np.asarray(traj.knee_wheel_force)[:, i]):  # every robot has these
            axes[1].plot(t, traj.knee_wheel_force[:, i], label=name)
        axes[2].plot(t, traj.foot_force[:, i], label=name)
    axes[1].set_ylabel("knee wheels [N]")
    axes[2].set_ylabel("feet [N]")
    for ax in axes:
        ax.grid(alpha=0.3)
    mark_events(axes, events, axes[0])
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=8)
    axes[1].legend(ncol=4, fontsize=8)
    axes[2].legend(ncol=6, fontsize=8)
    axes[0].set_title(f"{title}: contact normal forces (cf. Fig. 15)")
    axes[2].set_xlabel("time [s]")
    _save(fig, path)


def plot_all(traj, out_dir, title, events=None):
    """torso_xz.png, attitude.png and contact_forces.png of a trajectory.

    Args:
      traj: a recorded trajectory (``rollout.StepRecord`` of numpy arrays, leading axis T).
      out_dir: the folder the PNGs are written into.
      title: the start of the figures' titles (the run's name).
      events: ``sim/events.find_events``' dict, marked on the time axes (None: no marks).

    Returns:
      ``{"torso_xz", "attitude", "contact_forces": the path written}``.
    """
    paths = {
        "torso_xz": os.path.join(out_dir, "torso_xz.png"),
        "attitude": os.path.join(out_dir, "attitude.png"),
        "contact_forces": os.path.join(out_dir, "contact_forces.png"),
    }
    plot_torso_xz(traj, paths["torso_xz"], title, events)
    plot_attitude(traj, paths["attitude"], title, events)
    plot_contact_forces(traj, paths["contact_forces"], title, events)
    return paths


# ---------------------------------------------------------------- sweeps and tuning

def scatter_by_status(ax, x, y, status, size=16):
    """Scatter every gain set that is not ok, one marker and legend entry per status, with its count.

    Args:
      ax: the matplotlib axis.
      x: (G,) the points' x.
      y: (G,) the points' y.
      status: (G,) status codes (indices into ``STATUSES``; 0, ok, is not drawn).
      size: the markers' size [points^2].
    """
    for code, name in enumerate(STATUSES):
        mask = np.asarray(status) == code
        if code == metrics_lib.OK or not mask.any():
            continue
        marker, colour = STATUS_STYLE[name]
        hollow = {"facecolors": "none", "edgecolors": colour} if marker in HOLLOW_MARKERS else {"color": colour}
        ax.scatter(np.asarray(x)[mask], np.asarray(y)[mask], marker=marker, s=size, linewidths=1.0,
                   label=f"{name} ({int(mask.sum())})", **hollow)


def log_ticks(axis, low, high):
    """Plain-number labels on a log axis from ``low`` to ``high``: 1-2-5 steps within about a decade,
    one label per decade beyond, never the crowded minor labels.

    Args:
      axis: a matplotlib ``Axis`` (``ax.xaxis`` or ``ax.yaxis``) on a log scale.
      low: the axis' lowest value (> 0).
      high: its highest value (> ``low``).
    """
    decades = np.log10(high / low)
    subs = (1.0, 2.0, 5.0) if decades <= 1.5 else (1.0,) if decades <= 6 else None
    locator = ticker.LogLocator(base=10, subs=subs) if subs else ticker.LogLocator(base=10, numticks=6)
    axis.set_major_locator(locator)
    axis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(ticker.NullFormatter())


def _positive_range(values):
    """(min, max) of the finite positive ``values`` (what a log axis shows); (1, 10) if there are none."""
    values = np.asarray(values, np.float64)
    values = values[np.isfinite(values) & (values > 0)]
    return (float(values.min()), float(values.max())) if values.size else (1.0, 10.0)


def _pareto_mask(cost_a, cost_b):
    """Points not dominated when both costs are minimised."""
    keep = np.ones(len(cost_a), bool)
    for i in range(len(cost_a)):
        dominated = (cost_a <= cost_a[i]) & (cost_b <= cost_b[i]) & ((cost_a < cost_a[i]) | (cost_b < cost_b[i]))
        keep[i] = not np.any(dominated)
    return keep


def plot_sweep(out_dir, exp, scored, values, n):
    """The plots of a sweep's report: slices.png (a space with dimensions), pareto.png and, with
    perturbations, survival.png.

    Args:
      out_dir: the folder the PNG is written into.
      exp: the sweep's ``Experiment``.
      scored: the ``scoring.Scored`` of the ``n`` gain sets and, at row ``n``, the reference.
      values: (n, D) the gain sets' values of the space's D dimensions.
      n: the gain sets plotted.

    Returns:
      ``[(title, file name)]`` of the plots written.
    """
    files = [plot_slices(out_dir, exp, scored, values, n)] if exp.space.ndim >= 1 else []
    files.append(plot_pareto(out_dir, exp, scored, n))
    if scored.perturbed:
        files.append(plot_survival_front(out_dir, exp, scored, n))
    return files


def plot_slices(out_dir, exp, scored, values, n):
    """slices.png: the objective of the first ``n`` gain sets over 2-D slices of the gain space (one
    dimension: over it; at most 6 slices), the best marked.

    Args:
      out_dir: the folder the PNG is written into.
      exp: the sweep's ``Experiment``.
      scored: the ``scoring.Scored`` of the ``n`` gain sets and, at row ``n``, the reference.
      values: (n, D) the gain sets' values of the space's D dimensions.
      n: the gain sets plotted.

    Returns:
      (title, file name).
    """
    cfg = exp.config
    space = exp.space
    status = scored.status[:n]
    ok = status == metrics_lib.OK
    objective = scored.objective[:n]
    log_obj = np.log10(np.maximum(objective, 1e-12))
    pairs = [(i, j) for i in range(space.ndim) for j in range(i + 1, space.ndim)][:6] or [(0, None)]
    cols = min(3, len(pairs))
    rows = int(np.ceil(len(pairs) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.8 * rows), squeeze=False)
    best = int(scored.order(np.arange(n))[0])
    vmin, vmax = (log_obj[ok].min(), log_obj[ok].max()) if ok.any() else (log_obj.min(), log_obj.max())
    for ax, (i, j) in zip(axes.flat, pairs):
        di = space.dimensions[i]
        if j is None:
            order = np.argsort(values[:, i])
            ax.plot(values[order, i], objective[order], "o-", ms=3)
            scatter_by_status(ax, values[:, i], objective, status)
            ax.plot(values[best, i], objective[best], "*", color="red", ms=12, label="best")
            ax.set_xlabel(di.label)
            ax.set_ylabel("objective")
            ax.set_yscale("log")
        else:
            dj = space.dimensions[j]
            grid = cfg.sampler.type == "grid" and space.ndim == 2
            if grid:
                p = cfg.sampler.points
                sc = ax.pcolormesh(values[:, i].reshape(p, p), values[:, j].reshape(p, p),
                                   log_obj.reshape(p, p), shading="nearest", cmap="viridis_r", vmin=vmin,
                                   vmax=vmax)
            else:
                sc = ax.scatter(values[ok, i], values[ok, j], c=log_obj[ok], s=14, cmap="viridis_r", vmin=vmin,
                                vmax=vmax)
            scatter_by_status(ax, values[:, i], values[:, j], status)
            ax.plot(values[best, i], values[best, j], "*", color="red", ms=12, label="best")
            ax.set_xlabel(di.label)
            ax.set_ylabel(dj.label)
            if dj.scale == "log":
                ax.set_yscale("log")
                log_ticks(ax.yaxis, dj.low, dj.high)
            fig.colorbar(sc, ax=ax, label="log10 objective")
        if di.scale == "log":
            ax.set_xscale("log")
            log_ticks(ax.xaxis, di.low, di.high)
        ax.legend(fontsize=7, loc="best")
    for ax in list(axes.flat)[len(pairs):]:
        ax.axis("off")
    fig.suptitle(f"{cfg.name}: objective over the gain space (lower is better)", fontsize=10)
    _save(fig, os.path.join(out_dir, "slices.png"))
    return ("Objective over 2-D slices of the gain space", "slices.png")


def plot_pareto(out_dir, exp, scored, n):
    """pareto.png: tracking error against the minimum active-wheel force of the first ``n`` gain sets (the
    torque effort where no scenario has an active wheel), the front and the reference (row ``n``) marked.

    Args:
      out_dir: the folder the PNG is written into.
      exp: the sweep's ``Experiment``.
      scored: the ``scoring.Scored`` of the ``n`` gain sets and, at row ``n``, the reference.
      n: the gain sets plotted.

    Returns:
      (title, file name).
    """
    cfg = exp.config
    status = scored.status[:n]
    ok = status == metrics_lib.OK
    tracking = scored.tracking[:n]
    force = scored.active_min[:n]
    has_force = np.isfinite(force).any()
    other = -force if has_force else scored.torque[:n]
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    valid = ok & np.isfinite(other) & np.isfinite(tracking)
    yplot = force if has_force else scored.torque[:n]
    ax.scatter(tracking[valid], yplot[valid], s=12, color="tab:blue", label="ok")
    scatter_by_status(ax, tracking, yplot, status, size=14)
    if valid.any():
        idx = np.flatnonzero(valid)
        front = idx[_pareto_mask(tracking[idx], other[idx])]
        front = front[np.argsort(tracking[front])]
        ax.plot(tracking[front], yplot[front], "-o", color="tab:red", ms=4, label="Pareto front")
    ref = n
    ax.plot(scored.tracking[ref], (scored.active_min if has_force else scored.torque)[ref], "s", color="black",
            label=f"reference ({cfg.reference})")
    ax.set_xlabel("tracking-error terms of the objective (weighted x, z, roll, pitch)")
    ax.set_ylabel("min active-wheel force [N] (higher is better)" if has_force
                  else "RMS commanded leg torque [N m] (lower is better)")
    ax.set_xscale("log")
    log_ticks(ax.xaxis, *_positive_range(scored.tracking[:n + 1]))
    if not has_force:
        ax.set_yscale("log")
        log_ticks(ax.yaxis, *_positive_range(scored.torque[:n + 1]))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{cfg.name}: Pareto front" + ("" if has_force else
                                                   "\n(no active-wheel criterion in these scenarios: effort)"),
                 fontsize=10)
    _save(fig, os.path.join(out_dir, "pareto.png"))
    return ("Pareto front: tracking error against minimum active-wheel force"
            if has_force else "Pareto front: tracking error against torque effort", "pareto.png")


def plot_survival_front(out_dir, exp, scored, n):
    """survival.png of a perturbed sweep: each gain set's success rate over the draws against its tracking
    error (mean over the draws), the trade-off front (no set survives more often and tracks better) marked.

    Args:
      out_dir: the folder the PNG is written into.
      exp: the sweep's ``Experiment``.
      scored: the ``scoring.Scored`` of the ``n`` gain sets and, at row ``n``, the reference.
      n: the gain sets plotted.

    Returns:
      (title, file name).
    """
    cfg = exp.config
    rate, tracking = scored.success_rate[:n], scored.tracking[:n]
    fig, ax = plt.subplots(figsize=(8.2, 4.6))
    valid = np.isfinite(tracking)
    ax.scatter(tracking[valid], rate[valid], s=14, color="tab:blue", label="gain sets")
    idx = np.flatnonzero(valid)
    if idx.size:
        front = idx[_pareto_mask(tracking[idx], -rate[idx])]
        front = front[np.argsort(tracking[front])]
        ax.plot(tracking[front], rate[front], "-o", color="tab:red", ms=4, label="trade-off front")
    best = int(scored.order(np.arange(n))[0])
    ax.plot(tracking[best], rate[best], "*", color="red", ms=13, label="best (ranked)")
    ax.plot(scored.tracking[n], scored.success_rate[n], "s", color="black", label=f"reference ({cfg.reference})")
    ax.axhline(cfg.objective.min_success_rate, color="0.4", ls="--", lw=1, label="min_success_rate")
    ax.set_xscale("log")
    log_ticks(ax.xaxis, *_positive_range(scored.tracking[:n + 1]))
    ax.set_ylim(-0.03, 1.03)
    ax.set_xlabel("tracking-error terms of the objective, mean over the draws")
    ax.set_ylabel(f"success rate over {exp.perturbation_spec.samples} draws")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the axes: no point hidden
    ax.set_title(f"{cfg.name}: survival against tracking", fontsize=10)
    _save(fig, os.path.join(out_dir, "survival.png"))
    return ("Survival against tracking: success rate over the draws and the trade-off front", "survival.png")


def plot_convergence(path, history, title, extra=None):
    """A tuner's objective (current and best so far) against the rollouts used, log scale.

    Args:
      path: the PNG file to write.
      history: the tuner's history, one dict per iteration with ``rollouts_used``, ``objective`` and
        ``best_objective``.
      title: the figure's title.
      extra: ``{label: (rollouts used, best objective)}`` of further curves (other tuners), or None.
    """
    fig, ax = plt.subplots(figsize=(6.6, 4.4))
    rollouts = np.array([h["rollouts_used"] for h in history])
    ax.plot(rollouts, [h["objective"] for h in history], "o-", ms=3, label="centre objective")
    ax.plot(rollouts, [h["best_objective"] for h in history], "-", lw=2, label="best so far")
    for label, (x, y) in (extra or {}).items():
        ax.plot(x, y, "--", lw=1.5, label=label)
    ax.set_yscale("log")
    ax.set_xlabel("rollouts used")
    ax.set_ylabel("objective (lower is better)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    _save(fig, path)


def plot_scenario_survival(path, scenario_labels, rows, title, draws_text):
    """Success rate per scenario (bars), one group of bars per gain set, with a line at 95 %.

    A scenario is a config entry at one slope.

    Args:
      path: the PNG file to write.
      scenario_labels: the S scenarios' labels.
      rows: ``{gain set label: (S,) success rates in [0, 1]}`` (NaN drawn as 0).
      title: the figure's title.
      draws_text: the draws the rates are over, for the y label.
    """
    labels = list(scenario_labels)
    fig, ax = plt.subplots(figsize=(max(7.0, 0.55 * len(labels) + 2.5), 4.4))
    width = 0.8 / max(len(rows), 1)
    x = np.arange(len(labels))
    for i, (label, rates) in enumerate(rows.items()):
        rates = np.asarray(rates, np.float64)
        ax.bar(x + (i - (len(rows) - 1) / 2) * width, np.nan_to_num(rates), width, label=label)
    ax.axhline(0.95, color="0.3", ls="--", lw=1, label="95 %")
    ax.set_xticks(x, labels, rotation=45, ha="right", fontsize=8)
    ax.set_ylim(0.0, 1.05)
    ax.set_ylabel(f"success rate ({draws_text})")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title(title, fontsize=10)
    _save(fig, path)
