"""The closed loop on two simulators: MJX under ``lax.scan`` (``rollout``, start here) and C MuJoCo with the
same JAX controller (``backend_mujoco``); per-rollout metrics and statuses (``metrics``), the paper's three
simulations (``scenarios``) and one-rollout runs (``simulate``).

May import ``model`` and ``control``."""
