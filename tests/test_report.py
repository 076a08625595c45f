"""Reports and plots as a reader meets them (issue 14 items 4-6): each status its own marker and legend
entry, log axes whose tick labels do not overlap, titles inside the figure, the objective's terms beside
their quantities and weights, and a best gain set on a bound of the search space said in one line."""

from __future__ import annotations

import itertools
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from tecvp_jax.report import plots  # noqa: E402
from tecvp_jax.sim.metrics import STATUSES  # noqa: E402
from tecvp_jax.tuning import gain_space as gs  # noqa: E402
from tecvp_jax.tuning import objective as obj  # noqa: E402


def _label_boxes(fig, axis):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    labels = [t for t in axis.get_ticklabels(which="both") if t.get_visible() and t.get_text()]
    lo, hi = sorted(axis.get_view_interval())
    inside = [t for t in labels if lo <= (t.get_position()[0] if axis.axis_name == "x" else t.get_position()[1]) <= hi]
    return [t.get_window_extent(renderer) for t in inside]


@pytest.mark.parametrize("low,high", [(10.0, 80.0), (5000.0, 40000.0), (5.0, 5000.0), (1.0, 1.0e6), (0.1, 20000.0)])
def test_log_axis_labels_do_not_overlap(low, high):
    """The default sweep's axes (K 10-80, Kk 5000-40000) and wider ones: at least two labels, none
    overlapping (matplotlib's own minor labels on a sub-decade log axis ran into each other)."""
    fig, ax = plt.subplots(figsize=(4.6, 3.8))
    ax.scatter([low, high], [low, high])
    ax.set_xscale("log")
    ax.set_yscale("log")
    plots.log_ticks(ax.xaxis, low, high)
    plots.log_ticks(ax.yaxis, low, high)
    for axis in (ax.xaxis, ax.yaxis):
        boxes = _label_boxes(fig, axis)
        assert len(boxes) >= 2, (low, high)
        for a, b in itertools.combinations(boxes, 2):
            assert not a.overlaps(b), (low, high, axis.axis_name)
    plt.close(fig)


def test_each_status_has_its_own_marker_and_legend_entry():
    """130 torque_saturated, 55 joint_limit and 7 fell (the Sobol sweep's counts) are three legend
    entries with their counts and three markers, not one "fell / non-finite"."""
    status = np.array([0] * 64 + [1] * 130 + [2] * 55 + [3] * 7)
    x = np.arange(len(status), dtype=float) + 1.0
    fig, ax = plt.subplots()
    plots.scatter_by_status(ax, x, x, status)
    labels = [text.get_text() for text in ax.legend().get_texts()]
    assert labels == ["torque_saturated (130)", "joint_limit (55)", "fell (7)"]
    markers = {plots.STATUS_STYLE[name][0] for name in STATUSES[1:]}
    assert len(markers) == len(STATUSES) - 1  # every status other than ok has a marker of its own
    plt.close(fig)


def test_bound_hits_name_the_bound_and_the_field_to_widen():
    layout = gs.GainLayout("tecvp")
    dims = [gs.Dimension("K", "K", (0, 1, 2, 3), 10.0, 80.0, "log", 0),
            gs.Dimension("Kk", "Kk", (6, 7), 5000.0, 40000.0, "log", 1),
            gs.Dimension("Kd", "Kd", (4, 5), 1.0, 100.0, "log", 2)]
    space = gs.GainSpace(layout, np.ones(layout.size), dims)
    hits = gs.bound_hits(space, np.array([79.99999999999997, 5000.000000001, 50.0]))  # a grid's rounding
    assert [(h.label, h.side, h.field) for h in hits] == [("K", "high", "gain_space.parameters[0].high"),
                                                         ("Kk", "low", "gain_space.parameters[1].low")]
    note = gs.bound_note(hits)
    assert "\n" not in note and "K = 80 on its upper bound (gain_space.parameters[0].high)" in note
    assert "Kk = 5000 on its lower bound" in note and "widen them" in note
    assert gs.bound_hits(space, np.array([40.0, 9000.0, 50.0])) == [] and gs.bound_note([]) is None


def test_unweighted_terms_times_weights_are_the_terms():
    """What the report shows as a term's quantity is what its weight multiplies."""
    metrics = {"x_rmse_m": np.array([7.4e-4]), "z_rmse_m": np.array([2e-3]), "roll_max_abs_rad": np.array([0.01]),
               "pitch_max_abs_rad": np.array([0.02]), "torque_rms_nm": np.array([15.0]),
               "active_wheel_min_fz_n": np.array([30.0]), "active_wheel_contact_fraction": np.array([0.9]),
               "passive_wheel_fz_min_n": np.array([10.0]), "passive_wheel_fz_max_n": np.array([400.0]),
               "fell": np.array([True]), "nonfinite": np.array([False]), "survival_fraction": np.array([0.5])}
    spec = {**obj.DEFAULT_SPEC, "weights": {**obj.DEFAULT_WEIGHTS, "torque_rms_nm": 0.5}}
    terms = obj.objective_terms(metrics, spec)
    quantities = obj.unweighted_terms(metrics, spec)
    weights = obj.term_weights(spec)
    assert set(quantities) == set(obj.TERM_QUANTITIES) == set(weights)
    for name, q in quantities.items():
        assert float(terms[name][0]) == pytest.approx(weights[name] * float(q[0]), rel=1e-6), name
    assert float(quantities["x_rmse_m"][0]) == pytest.approx(7.4e-4)  # metres, not the weighted 0.074


def test_sweep_report_shows_quantity_weight_and_term_and_the_bound(tiny_sweep):
    """report.md: each term's row holds its quantity in the named unit, its weight and the weighted term
    (the term is weight x quantity); summary.json and report.md name the bound the best gain set sits on."""
    report = open(os.path.join(tiny_sweep, "report.md"), encoding="utf-8").read()
    assert "| term | quantity [unit] | weight | best: quantity | best: term |" in report
    row = next(line for line in report.splitlines() if line.startswith("| x_rmse_m |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "RMS torso x error [mm]"
    weight, quantity_mm, term = float(cells[2]), float(cells[3]), float(cells[4])
    assert term == pytest.approx(weight * quantity_mm / 1e3, rel=1e-3)
    summary = json.load(open(os.path.join(tiny_sweep, "summary.json")))
    bounds = {d["label"]: (d["low"], d["high"]) for d in summary["dimensions"]}
    expected = {(label, side) for label, value in summary["best"]["values"].items()
                for side, bound in zip(("low", "high"), bounds[label]) if value == pytest.approx(bound, rel=1e-6)}
    assert {(h["label"], h["side"]) for h in summary["best_on_bounds"]} == expected
    if expected:  # a 3 x 3 grid: every point but the centre is on a bound
        assert f"**Bound:** {summary['best_on_bounds_note']}." in report
    else:
        assert "**Bound:**" not in report
