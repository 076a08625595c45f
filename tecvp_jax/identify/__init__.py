"""From a robot's logs to its perturbation ranges (``tecvp record``, ``tecvp identify``; docs/identify.md).

Start with ``fit`` (multiple-shooting identification with ``mujoco.sysid``: the fit, the latency profile, the
jackknife, identifiability, ``identify``). It is split by role: ``keys`` (what can be fitted, ``--params``),
``settings`` (the windows and the optimizer, their defaults declared once), ``windows`` (a log's model and its replay windows), ``problem`` (the residuals and Jacobian of every
window, a fit's result) and ``intervals`` (independent and window-clustered intervals). The others: ``log`` (the log format, NPZ and CSV readers and writers,
resampling, the checks), ``bag`` (ROS 2 bags through ``rosbags``: topics aligned on their stamps and
resampled), ``record`` (a simulated robot variant's log), ``export`` (identified.json, perturbations.yaml,
plots and their traces), ``html_report`` (report.html, offline) and ``commands`` (the two commands' options and outputs).

May import ``model``, ``control``, ``sim``, ``store``, ``report`` and ``tuning``."""
