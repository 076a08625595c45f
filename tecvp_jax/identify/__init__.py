"""From a robot's logs to its perturbation ranges (``tecvp record``, ``tecvp identify``; docs/identify.md).

Start with ``fit`` (multiple-shooting identification with ``mujoco.sysid``: windows, residuals, the latency
profile, intervals, identifiability). The others: ``log`` (the log format, NPZ and CSV readers and writers,
resampling, the checks), ``bag`` (ROS 2 bags through ``rosbags``: topics aligned on their stamps and
resampled), ``record`` (a simulated robot variant's log), ``export`` (identified.json, perturbations.yaml,
plots and their traces), ``html_report`` (report.html, offline) and ``commands`` (the two commands' options and outputs).

May import ``model``, ``control``, ``sim``, ``store``, ``report`` and ``tuning``."""
