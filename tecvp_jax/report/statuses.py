"""How every page and plot draws a rollout status: one colour and one marker per status of ``metrics.STATUSES``.

The statuses themselves, their order of severity and their meaning are ``sim/metrics.py``'s; this table is the only
place their look is declared (``html``'s page colours, ``plots``' markers, ``robustness_plots``' points).
"""

from __future__ import annotations

from typing import NamedTuple

from tecvp_jax.sim.metrics import STATUSES


class StatusLook(NamedTuple):
    """How one status is drawn: ``colour`` a hex RGB string (matplotlib and HTML alike), ``marker`` a matplotlib
    marker (hollow for ``HOLLOW_MARKERS``, so a heat map shows through)."""

    colour: str
    marker: str


# in STATUSES' order; the colours are matplotlib's tab10 (tab:green, tab:orange, tab:purple, tab:red) and near-black
STATUS_LOOKS = {
    "ok": StatusLook("#2ca02c", "o"),
    "torque_saturated": StatusLook("#ff7f0e", "^"),
    "joint_limit": StatusLook("#9467bd", "s"),
    "fell": StatusLook("#d62728", "x"),
    "nonfinite": StatusLook("#111111", "X"),
}
assert tuple(STATUS_LOOKS) == STATUSES, "one look per status of metrics.STATUSES, in its order"

STATUS_COLOURS = {name: look.colour for name, look in STATUS_LOOKS.items()}  # what pages and plots index
HOLLOW_MARKERS = ("^", "s")
OTHER_COLOUR = "#9e9e9e"  # a label that is no status (a page's "other")


def status_colour(status: str) -> str:
    """The colour of rollout status ``status`` (``OTHER_COLOUR`` for a label that is no status)."""
    return STATUS_COLOURS.get(status, OTHER_COLOUR)
