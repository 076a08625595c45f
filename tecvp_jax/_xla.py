"""XLA flags that must be set before JAX initialises (imported first by ``tecvp_jax``).

On the 2-core CPUs this project runs on, a jitted ``vmap`` of a ``lax.scan`` over ``mjx.step`` can
deadlock at batch >= 128 (every thread idle in a futex). Disabling XLA:CPU's concurrency-optimised
scheduler prevented it in every run we tried (../shared/NOTES.md section 4). We add the flag to the user's
``XLA_FLAGS`` unless they already chose a value for it themselves.
"""

import os

DEADLOCK_FLAG_NAME = "--xla_cpu_enable_concurrency_optimized_scheduler"
DEADLOCK_FLAG = DEADLOCK_FLAG_NAME + "=false"


def merged_xla_flags(user_flags: str) -> str:
    """Return ``user_flags`` with the deadlock flag appended, unless the user already set it."""
    if DEADLOCK_FLAG_NAME in user_flags:
        return user_flags
    return (user_flags + " " + DEADLOCK_FLAG).strip()


def apply() -> None:
    os.environ["XLA_FLAGS"] = merged_xla_flags(os.environ.get("XLA_FLAGS", ""))


apply()
