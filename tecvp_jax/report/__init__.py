"""What a user looks at: trajectory, sweep and tuning plots (``plots``, start here) and offscreen videos
(``video``).

May import ``model``, ``control``, ``sim`` and ``store``."""
