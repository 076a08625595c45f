"""The figure of ``tecvp robustness``: the delay scan, the stance-gain factor scan and one perturbation at a
time, each outcome coloured by its status."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tecvp_jax.report.statuses import STATUS_COLOURS  # noqa: E402
from tecvp_jax.report.wording import NO_DELAY_MARGIN, NO_GAIN_MARGIN, delay_margin_text  # noqa: E402


def _scan(ax, xs, scan, xlabel, margin_lines, log_x=False, legend="upper left"):
    objective = np.array([max(s["objective"], 1e-6) for s in scan])
    ax.plot(xs, objective, color="0.6", lw=1, zorder=1)
    for status, colour in STATUS_COLOURS.items():
        mine = [i for i, s in enumerate(scan) if s["status"] == status]
        if mine:
            ax.scatter(np.asarray(xs)[mine], objective[mine], color=colour, s=22, label=status, zorder=2)
    for x, label in margin_lines:
        if x is not None:
            ax.axvline(x, color="0.3", ls="--", lw=1)
            ax.annotate(label, (x, 0.0), xycoords=("data", "axes fraction"), xytext=(3, 4),
                        textcoords="offset points", fontsize=8)
    ax.set_yscale("log")
    if log_x:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("objective (nominal robot)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc=legend)


def plot_robustness(doc: dict, folder: str) -> str:
    """Write ``robustness.png`` into ``folder``: the delay scan, the gain-factor scan and one perturbation key
    at a time (three panels).

    Args:
      doc: the ``tecvp robustness`` document (``delay_scan``, ``gain_scan``, ``delay_margin_ms``,
        ``gain_margin_low``, ``gain_margin_high``, ``per_axis``, ``success_rate``, ``backend``, ``samples``, and
        ``label`` or ``gains_file``); an empty ``gain_scan`` leaves its panel blank, an empty ``per_axis`` a note.
      folder: the folder to write into.

    Returns:
      The file name, ``"robustness.png"``.
    """
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    delays = [s["delay_ms"] for s in doc["delay_scan"]]
    _scan(axes[0], delays, doc["delay_scan"], "control delay [ms]",
          [(doc["delay_margin_ms"], f"margin {delay_margin_text(doc['delay_margin_ms'])}")])
    axes[0].set_title("Delay scan" + ("" if doc["delay_margin_ms"] is not None else f": margin {NO_DELAY_MARGIN}"))
    if doc["gain_scan"]:
        factors = [s["factor"] for s in doc["gain_scan"]]
        _scan(axes[1], factors, doc["gain_scan"], "factor on the stance gains K, Kd, Kk",
              [(doc["gain_margin_low"], f"{doc['gain_margin_low']:.3g}x" if doc["gain_margin_low"] else ""),
               (doc["gain_margin_high"], f"{doc['gain_margin_high']:.3g}x" if doc["gain_margin_high"] else "")],
              log_x=True, legend="upper center")
        axes[1].set_title("Gain-factor scan" + ("" if doc["gain_margin_low"] is not None else
                                                f": margin {NO_GAIN_MARGIN}"))
    else:
        axes[1].axis("off")
    names = list(doc["per_axis"])
    if names:
        rates = [doc["per_axis"][k]["success_rate"] for k in names]
        colours = [STATUS_COLOURS[doc["per_axis"][k]["worst_status"]] for k in names]
        y = np.arange(len(names))
        axes[2].barh(y, rates, color=colours)
        axes[2].set_yticks(y, [n.replace("_", " ") for n in names], fontsize=7)
        axes[2].set_xlim(0, 1)
        axes[2].invert_yaxis()
        axes[2].set_xlabel("success rate (colour: worst status)")
        axes[2].set_title(f"One key at its high end; all draws: {doc['success_rate']:.2f}")
        axes[2].grid(alpha=0.3, axis="x")
    else:
        axes[2].text(0.5, 0.5, f"one key at a time: left out\nall draws: success rate {doc['success_rate']:.2f}",
                     ha="center", va="center", transform=axes[2].transAxes)
        axes[2].axis("off")
    name = doc.get("label") or os.path.basename(doc["gains_file"])
    fig.suptitle(f"Robustness of {name} ({doc['backend']}, {doc['samples']} draws)", fontsize=11)
    fig.tight_layout()
    name = "robustness.png"
    fig.savefig(os.path.join(folder, name), dpi=110)
    plt.close(fig)
    return name
