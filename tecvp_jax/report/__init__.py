"""What a user looks at: trajectory, sweep and tuning plots (``plots``, start here), the plot of a
robustness run (``robustness_plots``), the output folder of one rollout (``simulation``) and offscreen
videos (``video``).

May import ``model``, ``control``, ``sim`` and ``store``."""
