"""Traced batch programs kept across runs, so that a warm start skips tracing and lowering as well.

JAX's persistent compilation cache (``_xla``) saves XLA's compile step, but every new process still traces
and lowers the rollout program. ``CachedProgram`` also keeps the lowered program: the first time a shape is
seen it is traced and exported (``jax.export``) to ``<cache>/programs/<digest>.jaxexport``; later processes
deserialize it instead of tracing it and compile it, which the compilation cache then answers.

The digest covers everything the traced program depends on: the source of every module of this package,
the MJCF, the versions of jax, jaxlib, mujoco and mujoco-mjx, the JAX backend and x64 mode, the program's
own key (scenario, controller, horizon) and the shapes and dtypes of its inputs. Editing any module or the
model therefore misses the cache instead of reusing a stale program. A program that cannot be exported or
read back falls back to plain ``jax.jit`` (the cache is an optimisation, never a requirement).

With a ``batch_sharding`` (a ``NamedSharding`` over the leading axis, several devices), every input leaf whose
leading axis is the batch is placed with it before the call and the program is exported with those input
shardings (``Exported.nr_devices`` = the device count), so the digest also covers the sharding: a program
exported for one device count is never called with another. Without one (a single device), the inputs are
not placed and the program is exported without input shardings.

``TECVP_COMPILATION_CACHE=0`` turns this cache off together with the compilation cache;
``TECVP_PROGRAM_CACHE_DIR`` moves it.
"""

from __future__ import annotations

import functools
import hashlib
import os

import jax
import numpy as np
from jax import export

from tecvp_jax import _xla
from tecvp_jax.store.atomic import atomic_file
from tecvp_jax.store.fingerprint import source_digest


def cache_dir(environ=None) -> str | None:
    """Where exported programs live.

    Args:
      environ: the environment to read (default: ``os.environ``).

    Returns:
      ``TECVP_PROGRAM_CACHE_DIR`` where set, else the ``programs`` folder of the compilation cache
      (``_xla.cache_folder``); ``None`` when ``TECVP_COMPILATION_CACHE=0`` turns the caches off.
    """
    environ = os.environ if environ is None else environ
    if environ.get("TECVP_COMPILATION_CACHE", "1") == "0":
        return None
    if environ.get("TECVP_PROGRAM_CACHE_DIR"):
        return environ["TECVP_PROGRAM_CACHE_DIR"]
    return _xla.cache_folder(environ, "programs")


def _signature(leaves) -> tuple:
    return tuple((tuple(np.shape(x)), str(x.dtype)) for x in leaves)


def place_batch_leaves(leaves, batch_sharding) -> list:
    """``leaves`` placed on the devices of ``batch_sharding``.

    Args:
      leaves: the flat input arrays; the first leaf's leading axis is the batch (a multiple of the device count).
      batch_sharding: a ``NamedSharding`` over the leading axis.

    Returns:
      The leaves as device arrays: split over the batch where a leaf's leading axis has the batch's length,
      replicated otherwise.
    """
    batch = np.shape(leaves[0])[0]
    replicated = jax.sharding.NamedSharding(batch_sharding.mesh, jax.sharding.PartitionSpec())
    return [jax.device_put(x, batch_sharding if np.ndim(x) >= 1 and np.shape(x)[0] == batch else replicated)
            for x in leaves]


class CachedProgram:
    """``fn`` (a pure function of array pytrees returning a pytree of arrays), jitted, and exported per
    input shape to the program cache. Call it like ``fn``; ``compilations()`` counts the shapes compiled.

    ``fn``'s outputs must be arrays in tuples, lists or dicts (what ``jax.export`` serializes without a
    registry); ``before_trace`` (no arguments), where given, is called before ``fn`` is traced.
    """

    def __init__(self, fn, key: str, batch_sharding=None, before_trace=None):
        self.fn, self.key, self.batch_sharding, self.before_trace = fn, key, batch_sharding, before_trace
        self._compiled: dict = {}
        self.loaded_from_cache = 0  # shapes whose program came from disk (no tracing)

    def compilations(self) -> int:
        """How many input signatures (tree structure, shapes and dtypes) this program has compiled for."""
        return len(self._compiled)

    def compiled_for(self, *args):
        """The compiled program for arguments shaped like ``args`` (built on first use).

        Args:
          *args: the arguments of ``fn`` (array pytrees; non-array leaves become numpy arrays).

        Returns:
          (the compiled program, which takes the flat leaves; the flat leaves, placed with ``batch_sharding``
          where it is given).
        """
        leaves, treedef = jax.tree.flatten(args)
        leaves = [x if hasattr(x, "dtype") else np.asarray(x) for x in leaves]
        if self.batch_sharding is not None:
            leaves = place_batch_leaves(leaves, self.batch_sharding)
        signature = (treedef, _signature(leaves))
        if signature not in self._compiled:
            self._compiled[signature] = self._build(leaves, treedef)
        return self._compiled[signature], leaves

    def __call__(self, *args):
        compiled, leaves = self.compiled_for(*args)
        return compiled(*leaves)

    def _digest(self, leaves, treedef) -> str:
        h = hashlib.sha256()
        parts = [source_digest(), self.key, str(treedef), repr(_signature(leaves)), jax.default_backend(),
                 str(jax.config.jax_enable_x64)]
        if self.batch_sharding is not None:
            parts += [repr(self.batch_sharding.spec), str(self.batch_sharding.mesh.size)]
        for part in parts:
            h.update(part.encode() + b"\0")
        return h.hexdigest()

    def _build(self, leaves, treedef):
        fn = self.fn
        jit = jax.jit
        if self.batch_sharding is not None:
            shardings = tuple(x.sharding for x in leaves)
            jit = functools.partial(jax.jit, in_shardings=shardings)

        def flat_fn(*flat):
            return fn(*jax.tree.unflatten(treedef, flat))

        folder = cache_dir()
        path = None if folder is None else os.path.join(folder, self._digest(leaves, treedef) + ".jaxexport")
        exported = None
        if path is not None and os.path.exists(path):
            try:
                with open(path, "rb") as handle:
                    exported = export.deserialize(bytearray(handle.read()))
                self.loaded_from_cache += 1
            except Exception:  # unreadable or from another format: trace afresh and replace it
                exported = None
        if exported is None:
            if self.before_trace is not None:
                self.before_trace()
            structs = [jax.ShapeDtypeStruct(np.shape(x), x.dtype) for x in leaves]
            try:
                exported = export.export(jit(flat_fn))(*structs)
                if path is not None:
                    _write_atomic(path, exported.serialize())
            except Exception:  # a construct jax.export cannot serialize: plain jit, no cache
                return jit(flat_fn).lower(*leaves).compile()
        return jax.jit(exported.call).lower(*leaves).compile()


def _write_atomic(path: str, payload: bytes) -> None:
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with atomic_file(path) as tmp, open(tmp, "wb") as out:
            out.write(payload)
    except OSError:  # a read-only or full cache folder only costs the next run its tracing
        pass
