"""The windows and the optimizer of a fit (``tecvp identify``'s options): ``Settings``, its defaults declared once
(the command line's options take theirs from ``Settings._field_defaults``), and ``coarse``, the first fit's.

Plain data with no imports of the package: the command line reads the defaults without loading JAX.
"""

from __future__ import annotations

from typing import NamedTuple


class Settings(NamedTuple):
    """The windows and the optimizer of a fit.

    Times are in seconds, steps are control steps (``dt_s``). ``residual_every``: the residual compares every k-th
    step of a window; ``max_latency_steps``: the latency profile's last value; ``max_iters``: the optimizer's
    iterations per round; ``per_leg``: the link length errors fitted leg by leg; ``threads``: the rollouts'
    threads (0: ``backend_mujoco.thread_count()``); ``coarse_window_s``: the first fit's windows (0: none);
    ``starts_window_s``: the window length that places the starts (None: ``window_s``); ``robot``: the logs'
    ``model.robot.Robot`` (None: the paper's); ``dt_s``: that robot's control period, the logs' row spacing.
    """
    dt_s: float  # the robot's control period, the logs' row spacing [s] (``Robot.control_dt_s``)
    window_s: float = 0.02  # the replayed windows of the final fit [s]
    stride_s: float = 0.1  # one window every stride_s [s]
    residual_every: int = 2  # compare every k-th step of a window
    max_latency_steps: int = 5
    max_iters: int = 30
    per_leg: bool = False
    threads: int = 0  # 0: backend_mujoco.thread_count()
    coarse_window_s: float = 0.02  # the first fit's windows (the same starts), 0: none
    starts_window_s: float | None = None  # the window length that places the starts (default window_s)
    robot: object = None  # the model.robot.Robot of the logs (``--robot``; None: the paper's)


def coarse(settings: Settings) -> Settings | None:
    """The settings of the first, short-window fit.

    Args:
      settings: the final fit's settings.

    Returns:
      Them with ``coarse_window_s`` windows at the same starts (``residual_every`` scaled alike, at least 1);
      None when ``coarse_window_s`` is 0 or not shorter than ``window_s``.
    """
    if not 0 < settings.coarse_window_s < settings.window_s:
        return None
    every = max(1, int(round(settings.residual_every * settings.coarse_window_s / settings.window_s)))
    return settings._replace(window_s=settings.coarse_window_s, residual_every=every,
                             starts_window_s=settings.window_s)
