"""A tune's state as values, and its checkpoint: each tuner's run (``Phase``), its pool of candidates
(``Pool``, ``pooled``), the Sobol screen's state, and ``checkpoint.npz`` (numeric arrays and one JSON text, loaded
without pickle and rebuilt on the structure of a fresh tuner ``init``)."""

from __future__ import annotations

import os
from typing import Any, NamedTuple

import numpy as np

from tecvp_jax._errors import TecvpError
from tecvp_jax.sim.metrics import STATUSES
from tecvp_jax.store import checkpoint as checkpoint_file
from tecvp_jax.store import fingerprint, outputs
from tecvp_jax.tuning import tuners

CHECKPOINT = "checkpoint.npz"


LEGACY_CHECKPOINT = "checkpoint.pkl"  # written by versions before issue 14; never unpickled


CHECKPOINT_FORMAT = "tecvp-tune-checkpoint/5"


POOL_FIELDS = ("thetas", "objective", "status", "iteration", "shortfall")


class ResumeError(TecvpError, ValueError):
    """A tune's output folder or checkpoint that this run cannot start in or resume from (one line)."""
    pass


class Pool(NamedTuple):
    """A tuner's best evaluated points by tuning objective (status first), best first: its candidates for
    the validation draws."""

    thetas: np.ndarray  # (k, d)
    objective: np.ndarray  # (k,)
    status: np.ndarray  # (k,) int64
    iteration: np.ndarray  # (k,) int64
    shortfall: np.ndarray | None = None  # (k,) the worst scenario's success rate below the minimum (None: 0s)


def empty_pool(ndim: int) -> Pool:
    """A pool without points.

    Args:
      ndim: d, the searched dimensions.

    Returns:
      A ``Pool`` of length 0: thetas (0, d), the other fields (0,).
    """
    return Pool(np.zeros((0, ndim)), np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))


def pooled(pool: Pool, thetas, fitness: tuners.Fitness, iteration: int, size: int) -> Pool:
    """The ``size`` best distinct points of ``pool`` and the newly evaluated ``thetas``.

    Points rank by status, then objective (non-finite last), ties to the earlier; with feasibility ranking the
    success-rate shortfall comes first. Rows that did not see every draw (``fitness.full`` False) are left out.

    Args:
      pool: the pool so far.
      thetas: (P, d) the evaluated theta rows.
      fitness: their ``tuners.Fitness``.
      iteration: the iteration that evaluated them.
      size: the most points kept.

    Returns:
      The new ``Pool``, best first, its shortfall filled (0s where none was given).
    """
    new = np.ones(len(fitness.objective), bool) if fitness.full is None else np.asarray(fitness.full, bool)
    shortfall = np.zeros(len(new)) if fitness.shortfall is None else np.asarray(fitness.shortfall, np.float64)
    thetas = np.concatenate([pool.thetas, np.asarray(thetas, np.float64)[new]])
    objective = np.concatenate([pool.objective, np.asarray(fitness.objective, np.float64)[new]])
    status = np.concatenate([pool.status, np.asarray(fitness.status, np.int64)[new]])
    its = np.concatenate([pool.iteration, np.full(int(new.sum()), iteration, np.int64)])
    earlier = np.zeros(len(pool.objective)) if pool.shortfall is None else pool.shortfall
    short = np.concatenate([earlier, np.round(shortfall[new], 9)])
    clean = np.where(np.isfinite(objective), objective, np.inf)
    keep = []
    for i in np.lexsort((np.arange(len(clean)), clean, status, short)):
        if len(keep) == size:
            break
        if not any(np.array_equal(thetas[i], thetas[j]) for j in keep):
            keep.append(i)
    keep = np.array(keep, np.int64)
    return Pool(thetas[keep], objective[keep], status[keep], its[keep], short[keep])


class Phase(NamedTuple):
    """One tuner's run: its state, budget, history rows (dicts) and candidates."""

    method: str
    state: Any  # tuners.EsState | tuners.CmaesState | tuners.GradientState
    rollouts_used: int
    history: tuple
    finished: bool
    pool: Pool

    @property
    def iteration(self) -> int:
        """Iterations the tuner has run (its state's ``iteration``)."""
        return self.state.iteration

    @property
    def best(self) -> tuners.Best:
        """The tuner's best point so far (its state's ``best``)."""
        return self.state.best


_WHAT_DIFFERS = {"config_sha256": "another config",
                 "robot_sha256": "another robot",
                 "inputs_sha256": "other inputs",
                 "backend": "another backend",
                 "batch_size": "another batch size",
                 "source_digest": "another version of the package code"}


def _identity(key) -> dict:
    """A checkpoint's identity as a dict (a bare string is a config's sha256)."""
    return {"config_sha256": key} if isinstance(key, str) else dict(key)


def checkpoint_identity(exp, sha: str) -> dict:
    """What a tune's checkpoint must match to be resumed: everything that shapes its rollouts' numbers.

    Args:
      exp: the tune's ``Experiment`` (its tuning space in place).
      sha: the config file's sha256.

    Returns:
      ``{"config_sha256", "robot_sha256", "inputs_sha256", "backend", "batch_size", "source_digest"}``.
    """
    cfg = exp.config
    return {"config_sha256": sha, "robot_sha256": exp.robot_value.sha256, "inputs_sha256": exp.inputs_sha256,
            "backend": cfg.backend, "batch_size": cfg.batch_size, "source_digest": fingerprint.source_digest()}


def checkpoint_contents(key, phases: dict) -> tuple[dict, dict]:
    """(JSON metadata, numeric arrays) of the tuning state ``phases``, as ``checkpoint.save`` writes them.

    Each phase's tuner state is stored as its leaves, its pool as arrays, the rest (budget, history) as JSON.

    Args:
      key: the checkpoint's identity (``checkpoint_identity``; a bare string is a config's sha256).
      phases: name -> ``Phase``.

    Returns:
      (meta, arrays): meta holds ``format`` (``CHECKPOINT_FORMAT``), ``identity``, ``config_sha256``,
      ``versions`` and per phase its method, budget, history, finished flag and leaf count; arrays are keyed
      ``<phase>/state/<i>`` and ``<phase>/pool/<field>``.
    """
    identity = _identity(key)
    meta = {"format": CHECKPOINT_FORMAT, "config_sha256": identity["config_sha256"], "identity": identity,
            "versions": fingerprint.numeric_versions(), "phases": {}}
    arrays = {}
    for name, phase in phases.items():
        leaves = tuners.leaves(phase.state)
        arrays.update({f"{name}/state/{i}": leaf for i, leaf in enumerate(leaves)})
        pool = phase.pool if phase.pool.shortfall is not None else phase.pool._replace(
            shortfall=np.zeros(len(phase.pool.objective)))
        arrays.update({f"{name}/pool/{key}": np.asarray(getattr(pool, key)) for key in POOL_FIELDS})
        meta["phases"][name] = {"method": phase.method, "rollouts_used": phase.rollouts_used,
                                "history": list(phase.history), "finished": phase.finished,
                                "state_leaves": len(leaves)}
    return meta, arrays


# leaves that may hold inf or NaN: a point's objective (a diverged rollout's is not finite; no point yet: +inf),
# the shortfall of no point yet (+inf), the ES's gradient norm before its first estimate (NaN), and the objective
# values IPOP-CMA-ES was told (NaN where a generation was smaller than the largest)
_NONFINITE_LEAVES = ("objective", "shortfall", "grad_norm", "told")


def _leaf_name(path) -> str:
    """The field name that holds a leaf (its last attribute or key on ``path``)."""
    for entry in reversed(path):
        name = getattr(entry, "name", getattr(entry, "key", None))
        if isinstance(name, str):
            return name
    return "?"


def _check_values(name: str, phase: Phase, bounds) -> None:
    """Refuse a restored phase whose numbers no tune could have written: a non-finite search state, a point
    outside the gain space, a status that does not exist, a negative count.

    Args:
      name: the phase's name.
      phase: the restored ``Phase``.
      bounds: (log_low, log_high), each (d,), of the tuner's theta, or None (not checked).

    Raises:
      ResumeError: one line naming the phase and the field.
    """
    import jax  # lazy: the tuners import it already; kept out of this module's import

    def refuse(field, what):
        raise ResumeError(f"--resume: the checkpoint's {name} phase holds {what} in {field}: no tune writes that; "
                          "run without --resume (--overwrite)")

    for path, leaf in jax.tree_util.tree_flatten_with_path(phase.state)[0]:
        field = _leaf_name(path)
        value = np.asarray(leaf)
        if field == "rows" and value.ndim == 2 and value.shape[1] == len(SCREEN_COLUMNS):  # the screen's table
            value = value[:, [i for i, c in enumerate(SCREEN_COLUMNS) if c not in _NONFINITE_LEAVES]]
        if value.dtype.kind == "f" and field not in _NONFINITE_LEAVES and not np.all(np.isfinite(value)):
            refuse(field, "a value that is not finite")
        if field in ("iteration", "sigma") and np.any(value < 0) or field == "sigma" and np.any(value == 0):
            refuse(field, f"{value.ravel()[0]!r}")
    thetas = [("best.theta", np.asarray(phase.state.best.theta, np.float64)[None]),
              ("pool.thetas", np.asarray(phase.pool.thetas, np.float64))]
    for field, rows in thetas:
        if not np.all(np.isfinite(rows)):
            refuse(field, "a value that is not finite")
        if bounds is not None and rows.size:
            low, high = (np.asarray(b, np.float64) for b in bounds)
            if rows.shape[-1] != low.shape[0]:
                refuse(field, f"points of {rows.shape[-1]} dimensions (the gain space has {low.shape[0]})")
            slack = 1e-9 * np.maximum(1.0, np.abs(high - low))
            if np.any(rows < low - slack) or np.any(rows > high + slack):
                refuse(field, "a point outside the gain space's bounds")
    statuses = np.concatenate([np.asarray(phase.pool.status, np.int64).ravel(), [int(phase.state.best.status)]])
    unknown = statuses[((statuses < 0) | (statuses >= len(STATUSES))) & (statuses != tuners.NO_STATUS)]
    if unknown.size:
        refuse("status", f"the status {int(unknown[0])} (statuses are 0-{len(STATUSES) - 1})")
    if phase.pool.shortfall is not None and not np.all(np.isfinite(np.asarray(phase.pool.shortfall, np.float64))):
        refuse("pool.shortfall", "a value that is not finite")
    if len({len(np.asarray(field)) for field in phase.pool if field is not None}) > 1:
        refuse("pool", "fields of different lengths")


def restored_phase(name: str, meta: dict, arrays: dict, fresh_state, bounds=None) -> Phase:
    """Phase ``name`` of a checkpoint, its tuner state rebuilt on the structure of ``fresh_state`` and its
    numbers checked before use.

    Args:
      name: the phase's name.
      meta: the checkpoint's metadata (``load_checkpoint``).
      arrays: its arrays.
      fresh_state: the tuner's ``init`` state, which gives the structure.
      bounds: (log_low, log_high) of theta, each (d,): the evaluated points must lie inside (None: unchecked).

    Returns:
      The ``Phase``.

    Raises:
      ResumeError: the stored state or pool does not fit ``fresh_state`` (count, shapes, dtypes), or holds
        numbers no tune writes (non-finite search state, points outside ``bounds``, unknown statuses).
    """
    entry = meta["phases"][name]
    try:
        stored = [arrays[f"{name}/state/{i}"] for i in range(entry["state_leaves"])]
        state = tuners.from_leaves(fresh_state, stored)
        pool = Pool(*[arrays[f"{name}/pool/{key}"] for key in POOL_FIELDS])
    except (KeyError, ValueError, TypeError, IndexError):
        raise ResumeError(f"--resume: the checkpoint's {name} state does not fit this config's tuner; run "
                          "without --resume") from None
    phase = Phase(entry["method"], state, int(entry["rollouts_used"]), tuple(entry["history"]),
                  bool(entry["finished"]), pool)
    _check_values(name, phase, bounds)
    return phase


def save_checkpoint(out, key, phases):
    """Write ``phases`` to ``out``/checkpoint.npz and claim it in the folder's record.

    The file is written atomically (whole or absent).

    Args:
      out: the output folder.
      key: the checkpoint's identity (``checkpoint_identity``).
      phases: name -> ``Phase``.
    """
    checkpoint_file.save(os.path.join(out, CHECKPOINT), *checkpoint_contents(key, phases))
    outputs.claim(out, [CHECKPOINT])  # the folder's record of what tecvp wrote (store/outputs.py)


def load_checkpoint(out, key) -> tuple[dict, dict]:
    """(meta, arrays) of the folder's checkpoint, refused in one line unless this run wrote it.

    Args:
      out: the output folder.
      key: the identity the checkpoint must carry (``checkpoint_identity``; a bare string: only its
        ``config_sha256``), entry by entry.

    Returns:
      (meta, arrays) as ``checkpoint_contents`` made them.

    Raises:
      ResumeError: there is no checkpoint.npz (a pickled checkpoint.pkl is named, never loaded), it cannot be
        read, its format differs, an entry of its identity differs (named), the package versions that shape a
        rollout's numbers (``fingerprint.NUMERIC``) differ from this environment's, or its phases are malformed.
    """
    identity = _identity(key)
    path = os.path.join(out, CHECKPOINT)
    if not os.path.lexists(path):
        legacy = os.path.exists(os.path.join(out, LEGACY_CHECKPOINT))
        raise ResumeError(f"--resume: {out} holds no checkpoint ({CHECKPOINT})"
                          + (f"; its {LEGACY_CHECKPOINT} of an older version is a pickle, which is never loaded "
                             "(unpickling runs code)" if legacy else "") + "; run without --resume")
    try:
        meta, arrays = checkpoint_file.load(path)
    except checkpoint_file.CheckpointError as error:
        raise ResumeError(f"--resume: {error}") from None
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else None
        raise ResumeError(f"--resume: the checkpoint in {out} was written by another version of tecvp tune (format "
                          f"{str(found)[:40]!r}, this one reads {CHECKPOINT_FORMAT!r}); run without --resume")
    saved = meta.get("identity") if isinstance(meta.get("identity"), dict) else {}
    for name, value in identity.items():
        if saved.get(name) != value:
            what = _WHAT_DIFFERS.get(name, f"another {name}")
            raise ResumeError(f"--resume: the checkpoint in {out} belongs to a tune of {what} ({name} "
                              f"{str(saved.get(name, '?'))[:12]} there, {str(value)[:12]} here"
                              + ("; the robot file, a gains file or identified ranges it reads changed"
                                 if name == "inputs_sha256" else "")
                              + "): resuming would mix two runs; run without --resume (--overwrite) or pick another "
                              "--out")
    differences = fingerprint.version_differences(meta.get("versions"))
    if differences:
        raise ResumeError(f"--resume: the checkpoint in {out} was written with other versions ({'; '.join(differences)}):"
                          " the resumed tune would mix two versions' numbers; run without --resume (--overwrite), or "
                          "reinstall those versions")
    phases = meta.get("phases")
    fields = {"method": str, "rollouts_used": int, "history": list, "finished": bool, "state_leaves": int}
    if not isinstance(phases, dict) or not all(
            isinstance(entry, dict) and all(isinstance(entry.get(k), t) for k, t in fields.items())
            and entry["rollouts_used"] >= 0 and entry["state_leaves"] >= 0
            for entry in phases.values()):
        raise ResumeError(f"--resume: the checkpoint in {out} is malformed (its phases are not a tune's); run "
                          "without --resume (--overwrite)")
    return meta, arrays


SCREEN = "screen"
SCREEN_COLUMNS = ("draws", "objective", "shortfall", "status", "place")  # ScreenState.rows (in the checkpoint)


class ScreenState(NamedTuple):
    """The Sobol screen's state: done (1) or not (0), its best point, and per raced row (the start first)
    ``SCREEN_COLUMNS``."""

    iteration: int
    best: tuners.Best
    rows: np.ndarray  # (count + 1, 5)


STAGE_PREFIX = "stage_"  # a tune.stages entry's phase: stage_<name>
