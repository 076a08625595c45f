"""How every report, page and printed line words a margin: its number with its unit, or what it means that there is
none (``tecvp robustness``'s delay and gain margins, a tune's nominal delay margin per scenario).

- a delay margin of None: not every scenario (or the one scenario) ended ok even with no control delay;
- a gain margin of None: the stance gains as they are (the factor 1x) already fail, so no factor range around
  1x passes; or, for a controller without TeCVP's stance gains (VMC), the scan did not run.
"""

from __future__ import annotations

FAILS_WITHOUT_DELAY = "fails even without delay"  # what a delay margin of None means
NO_DELAY_MARGIN = f"none ({FAILS_WITHOUT_DELAY})"  # a delay margin of None, in words
NO_GAIN_MARGIN = "none (no factor passes: fails at 1x)"  # a gain margin of None, in words
GAIN_MARGIN_NOT_SEARCHED = "not searched (no TeCVP stance gains)"  # a VMC gain set's


def delay_margin_text(margin_ms: float | None) -> str:
    """A delay margin as the reports write it.

    Args:
      margin_ms: the margin [ms], or None where it fails even at 0 ms.

    Returns:
      ``6 ms``, or ``NO_DELAY_MARGIN``.
    """
    return NO_DELAY_MARGIN if margin_ms is None else f"{margin_ms:g} ms"


def gain_margin_text(low: float | None, high: float | None, searched: bool = True) -> str:
    """A stance-gain factor margin as the reports write it.

    Args:
      low: the smallest factor of the ok range around 1x, or None where 1x fails.
      high: the largest, or None likewise.
      searched: False where the scan did not run (a controller without TeCVP's stance gains).

    Returns:
      ``0.1x-2.51x`` (three significant digits), ``NO_GAIN_MARGIN`` or ``GAIN_MARGIN_NOT_SEARCHED``.
    """
    if not searched:
        return GAIN_MARGIN_NOT_SEARCHED
    return NO_GAIN_MARGIN if low is None or high is None else f"{low:.3g}x-{high:.3g}x"
