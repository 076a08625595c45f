"""What a user looks at: trajectory, sweep and tuning plots (``plots``, start here), the plot of a
robustness run (``robustness_plots``), the output folder of one rollout (``simulation``), offscreen
videos (``video``), the offline page every report.html is (``html``: BokehJS inlined) and the words every
report gives a margin that does not exist (``wording``); one colour and marker per rollout status, for every
page and plot (``statuses``).

May import ``model``, ``control``, ``sim`` and ``store``."""
