"""How a process is set up for tecvp_jax's work (``configure``): XLA flags, JAX's compilation cache, quiet imports.

Nothing happens on import: ``configure()`` is called by ``cli.main``, the bench's subprocesses, Ray's worker
actors and ``tests/conftest.py``; a Python user calls ``tecvp_jax.configure()`` before the first JAX computation.

On the 2-core CPUs this project runs on, a jitted ``vmap`` of a ``lax.scan`` over ``mjx.step`` can
deadlock at batch >= 128 (every thread idle in a futex). Disabling XLA:CPU's concurrency-optimised
scheduler prevented it in every run we tried (``docs/engineering.md``, "Facts the code relies on"). We add
the flag to the user's ``XLA_FLAGS`` unless they already chose a value for it themselves.

XLA:CPU compiles for the host's instruction set: on a host with AVX-512 the same program gives other last bits
than on one with AVX2 (the committed tripod_grid sweep differs in its results.csv), so results would depend
on the machine. On x86-64 we cap XLA's code at AVX2 (``ISA_FLAG``), which every host of ours has, so that a
config and seed give the same bits on every one of them (``docs/engineering.md``, "Facts the code relies
on"); the user's own ``--xla_cpu_max_isa`` wins.

JAX's persistent compilation cache is on by default, in ``$XDG_CACHE_HOME/tecvp-jax/jax`` (else
``~/.cache/tecvp-jax/jax``), for programs that take over a second to compile: a second run of the same
sweep skips XLA compilation (measured: 33.5 s cold, 8.0 s warm for the default sweep, the rest being
tracing and lowering). A user's own ``JAX_COMPILATION_CACHE_DIR`` wins; ``TECVP_COMPILATION_CACHE=0``
turns ours off.
"""

import os
import platform
import sys
import warnings

from tecvp_jax import _quiet

DEADLOCK_FLAG_NAME = "--xla_cpu_enable_concurrency_optimized_scheduler"
DEADLOCK_FLAG = DEADLOCK_FLAG_NAME + "=false"


ISA_FLAG_NAME = "--xla_cpu_max_isa"
ISA_FLAG = ISA_FLAG_NAME + "=AVX2"  # x86-64 only: the same code, and bits, on AVX2 and AVX-512 hosts
_X86 = ("x86_64", "amd64", "i386", "i686")


def merged_xla_flags(user_flags: str, machine: str | None = None) -> str:
    """Return ``user_flags`` with the deadlock flag and, on x86-64, the ISA cap appended, each unless the user
    already set it.

    Args:
      user_flags: the ``XLA_FLAGS`` the process was started with.
      machine: ``platform.machine()`` (default: this host's).
    """
    machine = (platform.machine() if machine is None else machine).lower()
    flags = user_flags
    if DEADLOCK_FLAG_NAME not in flags:
        flags = (flags + " " + DEADLOCK_FLAG).strip()
    if machine in _X86 and ISA_FLAG_NAME not in flags:
        flags = (flags + " " + ISA_FLAG).strip()
    return flags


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


def _backend_started() -> bool:
    """Whether this process's JAX has already created its backends (XLA then read ``XLA_FLAGS`` already)."""
    if "jax" not in sys.modules:
        return False
    from jax._src import xla_bridge  # lazy: base layer stays JAX-free (used only when JAX is already imported)

    return bool(xla_bridge.backends_are_initialized())


def configure() -> None:
    """Set this process up for tecvp_jax's work; idempotent. Call it before the first JAX computation.

    - ``XLA_FLAGS`` gains ``DEADLOCK_FLAG`` and, on x86-64, ``ISA_FLAG``, each unless it names that flag already
      (``merged_xla_flags``). XLA reads the variable when JAX creates its CPU backend, at the first computation,
      not at ``import jax``.
    - JAX's persistent compilation cache goes to our folder (``compilation_cache_env``) unless the user chose one
      or set ``TECVP_COMPILATION_CACHE=0``; where ``jax`` is already imported, through ``jax.config`` too.
    - The lines ``mujoco.mjx`` prints where Warp is absent are dropped (``_quiet.install``; effective if
      ``mujoco.mjx`` is not imported yet).

    Raises:
      Nothing. Where JAX's backend already started without the flag, a ``RuntimeWarning`` says that batches of
      128 or more may hang on a CPU.
    """
    flags = merged_xla_flags(os.environ.get("XLA_FLAGS", ""))
    if flags != os.environ.get("XLA_FLAGS") and _backend_started():
        warnings.warn("tecvp_jax.configure(): JAX's backend started before it; XLA_FLAGS lacks "
                      f"{DEADLOCK_FLAG} (a batch >= 128 may hang on a CPU)", RuntimeWarning, stacklevel=2)
    os.environ["XLA_FLAGS"] = flags
    cache = compilation_cache_env(os.environ)
    os.environ.update(cache)
    if cache and "jax" in sys.modules:
        import jax  # lazy: base layer stays JAX-free (used only when JAX is already imported)

        jax.config.update("jax_compilation_cache_dir", cache["JAX_COMPILATION_CACHE_DIR"])
        jax.config.update("jax_persistent_cache_min_compile_time_secs",
                          float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))
    _quiet.install()
