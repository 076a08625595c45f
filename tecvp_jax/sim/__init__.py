"""The closed loop on two simulators: MJX under ``lax.scan`` (``rollout``, start here) and C MuJoCo with the
same JAX controller (``backend_mujoco``); per-rollout metrics and statuses (``metrics``), the paper's three
simulations and their defaults (``scenarios``), every plan of a robot walked under ideal tracking with its
margins and refusals (``plan_checks``), one-rollout runs (``simulate``), a rollout's events: push,
first joint stop, first slip, first non-finite value (``events``), and model, sensing, timing, push and
terrain uncertainty drawn per rollout as batch data (``perturbations``), each of its keys declared once
(``perturbation_keys``: nominal, unit, allowed range, random stream, scaling, identification).

May import ``model`` and ``control``."""
