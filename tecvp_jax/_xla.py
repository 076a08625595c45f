"""XLA flags that must be set before JAX initialises (imported first by ``tecvp_jax``).

On the 2-core CPUs this project runs on, a jitted ``vmap`` of a ``lax.scan`` over ``mjx.step`` can
deadlock at batch >= 128 (every thread idle in a futex). Disabling XLA:CPU's concurrency-optimised
scheduler prevented it in every run we tried (``docs/engineering.md``, "Facts the code relies on"). We add
the flag to the user's ``XLA_FLAGS`` unless they already chose a value for it themselves.

JAX's persistent compilation cache is on by default, in ``$XDG_CACHE_HOME/tecvp-jax/jax`` (else
``~/.cache/tecvp-jax/jax``), for programs that take over a second to compile: a second run of the same
sweep skips XLA compilation (measured: 33.5 s cold, 8.0 s warm for the default sweep, the rest being
tracing and lowering). A user's own ``JAX_COMPILATION_CACHE_DIR`` wins; ``TECVP_COMPILATION_CACHE=0``
turns ours off.
"""

import os

DEADLOCK_FLAG_NAME = "--xla_cpu_enable_concurrency_optimized_scheduler"
DEADLOCK_FLAG = DEADLOCK_FLAG_NAME + "=false"


def merged_xla_flags(user_flags: str) -> str:
    """Return ``user_flags`` with the deadlock flag appended, unless the user already set it."""
    if DEADLOCK_FLAG_NAME in user_flags:
        return user_flags
    return (user_flags + " " + DEADLOCK_FLAG).strip()


def cache_folder(environ, name: str) -> str:
    """``$XDG_CACHE_HOME/tecvp-jax/NAME``, else ``~/.cache/tecvp-jax/NAME``: where this package's caches live."""
    base = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "tecvp-jax", name)


def compilation_cache_env(environ) -> dict:
    """Environment variables to add so JAX uses our persistent compilation cache (empty when the user set
    their own cache folder or turned ours off)."""
    if environ.get("TECVP_COMPILATION_CACHE", "1") == "0" or "JAX_COMPILATION_CACHE_DIR" in environ:
        return {}
    out = {"JAX_COMPILATION_CACHE_DIR": cache_folder(environ, "jax")}
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in environ:
        out["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "1"
    return out


def apply() -> None:
    os.environ["XLA_FLAGS"] = merged_xla_flags(os.environ.get("XLA_FLAGS", ""))
    os.environ.update(compilation_cache_env(os.environ))


apply()
