"""``tecvp sweep``: sample the gain space, evaluate every gain set on every scenario and slope in vmapped
chunks of one compiled program, rank, and write results.csv, summary.json, best_gains.json, report.md and
plots (objective over 2-D slices of the gain space, Pareto front of tracking error against the minimum
active-wheel force).

The paper's reference gain set (``reference`` in the config, Table 3 by default) is evaluated in the same
run, as one more gain set; it is reported beside the ranking but not ranked.
"""

from __future__ import annotations

import csv
import os
import time
from typing import NamedTuple

import numpy as np

from tecvp_jax._errors import TecvpError
from tecvp_jax._files import DISK_FULL, os_error_text
from tecvp_jax.report import plots
from tecvp_jax.store import chunk_store, fingerprint, provenance
from tecvp_jax.store.atomic import write_json
from tecvp_jax.store.outputs import atomic_folder
from tecvp_jax.tuning import evaluate as ev
from tecvp_jax.tuning import executor as executor_lib
from tecvp_jax.tuning import gain_space as gs
from tecvp_jax.tuning import html_reports, replay
from tecvp_jax.tuning import objective as obj
from tecvp_jax.tuning.experiment import Experiment
from tecvp_jax.tuning.scoring import (
    CVAR_TRACKING,
    MARGIN_COLUMNS,
    METRIC_COLUMNS,
    Scored,
    clean,
    fmt,
    gains_document,
    objective_terms_table,
    perturbation_summary,
    scenario_aggregate_text,
    scenario_table_lines,
    success_fields,
)


def sample_gain_sets(exp: Experiment) -> tuple[np.ndarray, np.ndarray]:
    """The gain sets of the config's sampler.

    Args:
      exp: the experiment.

    Returns:
      (dimension values (N, d), full flat gains (N, n)), float64; deterministic in ``sampler.seed``.
    """
    cfg = exp.config
    space: gs.GainSpace = exp.space
    s = cfg.sampler
    unit = gs.sample_unit(s.type, space.ndim, s.count, s.points, s.seed)
    values = space.from_unit(unit)
    return values, space.to_flat(values)


class ValidationRun(NamedTuple):
    """The sweep's top gain sets (and the reference, last) re-evaluated on the validation draws."""

    gain_sets: np.ndarray  # (k,) the sweep's indices of the re-evaluated gain sets, in sweep rank order
    flat: np.ndarray  # (k + 1, n) their full flat gains, then the reference's
    evaluation: ev.Evaluation
    wall_time_s: float


class SweepRun(NamedTuple):
    """The evaluated gain sets of a sweep, before ranking and writing."""

    values: np.ndarray  # (N, d) sampled dimension values
    all_flat: np.ndarray  # (N + 1, n) full flat gains; the last row is the paper's reference
    evaluation: ev.Evaluation
    wall_time_s: float
    compile_time_s: float
    validation: ValidationRun | None = None  # with a config's validation section


def manifest(exp: Experiment, sha: str) -> dict:
    """What a resumable sweep's partial folder must match to be continued (``chunk_store``).

    Args:
      exp: the experiment.
      sha: the config's sha256.

    Returns:
      A JSON-ready dict: the config's name and sha256, backend, batch size, rollouts and chunks of the plan, the
      source digest, the numeric packages' versions, the robot's sha256 and the digest of the other resolved
      inputs (``Experiment.inputs_sha256``): a resume must match every entry.
    """

    cfg = exp.config
    plan = ev.chunk_plan(cfg.sample_count + 1, cfg.scenarios, cfg.slopes_deg, cfg.batch_size, _samples(exp))
    return {"config": cfg.name, "config_sha256": sha, "backend": cfg.backend, "batch_size": cfg.batch_size,
            "rollouts": sum(len(rows) for _, _, rows in plan), "chunks": len(plan),
            "source_digest": fingerprint.source_digest(), "versions": fingerprint.numeric_versions(),
            "robot_sha256": exp.robot_value.sha256, "inputs_sha256": exp.inputs_sha256}


def evaluate_sweep(exp: Experiment, show_progress: bool = True, store=None, executor=None) -> SweepRun:
    """Sample the gain sets, add the reference, and evaluate every rollout.

    Args:
      exp: the experiment.
      show_progress: print progress.
      store: a ``chunk_store.ChunkFolder`` that chunks are saved to and read back from, or None.
      executor: where the chunks run (``executor.make``; default: a ``LocalExecutor``, this process).

    Returns:
      The ``SweepRun`` (with its ``ValidationRun`` when the config has a ``validation:`` section); times in seconds.
    """
    cfg = exp.config
    space: gs.GainSpace = exp.space
    values, flat = sample_gain_sets(exp)
    reference_flat = space.layout.flatten(exp.reference_gains)
    all_flat = np.concatenate([flat, reference_flat[None]], axis=0)
    rows = ev.rollout_rows(len(all_flat), cfg.scenarios, cfg.slopes_deg, _samples(exp))
    progress = ev.Progress(len(rows), f"sweep {cfg.name}", enabled=show_progress)
    compile_before = ev.compile_seconds()
    start = time.perf_counter()
    evaluation = ev.evaluate(cfg.controller, cfg.scenarios, cfg.slopes_deg, all_flat, cfg.batch_size,
                             progress, backend=cfg.backend, store=store, perturbations=exp.perturbation_spec,
                             executor=executor, robot_value=exp.robot_value, stop_fallen=cfg.early_stop)
    compile_s = ev.compile_seconds() - compile_before
    executor = executor_lib.or_local(executor)
    if executor.kind != "local":  # its workers compiled (each its own, side by side): the longest of them
        compile_s += max(executor.on_every_worker(ev.compile_seconds), default=0.0)
    wall = time.perf_counter() - start
    validation = None if cfg.validation is None else evaluate_validation(exp, all_flat, evaluation, show_progress,
                                                                         executor)
    return SweepRun(values, all_flat, evaluation, wall, compile_s, validation)


def evaluate_validation(exp, all_flat: np.ndarray, evaluation: ev.Evaluation, show_progress: bool = True,
                        executor=None) -> ValidationRun:
    """Rank the sweep, then run its top ``validation.top_k`` gain sets and the reference on the validation draws.

    The validation draws are ``cfg.validation_spec``: the same ranges, ``validation.samples`` draws of
    ``validation.seed``.

    Args:
      exp: an experiment with ``validation:`` and perturbations.
      all_flat: (N + 1, n) the sweep's full flat gains, the reference last.
      evaluation: the sweep's ``Evaluation`` of ``all_flat``.
      show_progress: print progress.
      executor: where the chunks run (default: a ``LocalExecutor``).

    Returns:
      The ``ValidationRun``.
    """
    cfg = exp.config
    n = len(all_flat) - 1
    top = Scored(exp, all_flat, evaluation).order(np.arange(n))[:min(cfg.validation.top_k, n)]
    flats = np.concatenate([all_flat[top], all_flat[n:]], axis=0)
    spec = cfg.validation_spec
    rows = ev.rollout_rows(len(flats), cfg.scenarios, cfg.slopes_deg, spec.samples)
    progress = ev.Progress(len(rows), f"validation {cfg.name}", enabled=show_progress)
    start = time.perf_counter()
    result = ev.evaluate(cfg.controller, cfg.scenarios, cfg.slopes_deg, flats, cfg.batch_size, progress,
                         backend=cfg.backend, perturbations=spec, executor=executor, robot_value=exp.robot_value,
                         stop_fallen=cfg.early_stop)
    return ValidationRun(np.asarray(top, np.int64), flats, result, time.perf_counter() - start)


def _samples(exp) -> int:
    spec = exp.perturbation_spec
    return 0 if spec is None else spec.samples


def run_sweep(exp: Experiment, sha: str, out_dir: str, show_progress: bool = True, argv=None, store=None,
              executor=None) -> dict:
    """Evaluate, rank and write every output into ``out_dir`` (created if missing).

    Args:
      exp: the experiment.
      sha: the config's sha256.
      out_dir: the output folder.
      show_progress: print progress.
      argv: the command line, for the provenance.
      store: a ``chunk_store.ChunkFolder`` for a resumable run, or None.
      executor: where the chunks run (``executor.make``; default: a ``LocalExecutor``, this process); the caller
        closes it.

    Returns:
      The summary (summary.json's document).
    """
    os.makedirs(out_dir, exist_ok=True)
    return write_sweep(exp, sha, out_dir, evaluate_sweep(exp, show_progress, store, executor), argv, executor)


class FolderError(TecvpError):
    """An output folder whose saved chunks refuse this run: a sweep into it still running, or an interrupted
    sweep's chunks and no ``resume``. The message is one line about the folder (the command line names its
    option)."""


class StorageError(TecvpError):
    """The disk filled up during a resumable sweep: one line, with the chunks saved and how to finish."""


def run_resumable(exp: Experiment, sha: str, out: str, resume: bool = False, show_progress: bool = True,
                  argv=None, executor=None) -> dict:
    """A sweep whose finished chunks are saved beside ``out`` as they come (``chunk_store``), so that an
    interrupted run continues where it stopped; ``out`` is written whole at the end (``outputs.atomic_folder``)
    and the saved chunks are then removed.

    Args:
      exp: the experiment.
      sha: the config's sha256 (the saved chunks must match it, ``manifest``).
      out: the output folder.
      resume: continue the interrupted sweep whose chunks are saved for ``out``.
      show_progress: print progress.
      argv: the command line, for the provenance.
      executor: where the chunks run (default: this process).

    Returns:
      The summary (summary.json's document).

    Raises:
      FolderError: saved chunks and no ``resume``, or a sweep into ``out`` still running.
      chunk_store.ResumeError: ``resume`` with no saved chunks, or chunks of another sweep; ``OUT.partial`` is a
        link, a file or another entry that is no folder (left as it is).
      StorageError: the disk filled up, while the chunks ran or while the outputs were written (the chunks finished
        so far stay saved; the message says how many and that ``--resume`` finishes).
      KeyboardInterrupt: the run was interrupted; its message says how many chunks are saved and how to finish.
    """
    partial = chunk_store.partial_folder(out)
    expected = manifest(exp, sha)
    chunk_store.check_partial(partial)  # a link, a file: refused with or without resume, left as it is
    if resume:
        store = chunk_store.ChunkFolder.reopen(partial, expected)
    elif os.path.exists(partial):
        pid = chunk_store.running_pid(partial)  # a folder: check_partial refused anything else
        if pid is not None:
            raise FolderError(f"a sweep into {out} is still running (process {pid}); wait for it to end or choose "
                              "another --out")
        raise FolderError(f"{partial} holds the saved chunks of an interrupted sweep; pass --resume to finish it, "
                          "or delete that folder to start again")
    else:
        store = chunk_store.ChunkFolder.create(partial, expected)
    try:
        try:
            run = evaluate_sweep(exp, show_progress=show_progress, store=store, executor=executor)
        except KeyboardInterrupt:
            raise KeyboardInterrupt(f"{store.finished()} of {expected['chunks']} chunks are saved in {partial}; run the "
                              "same command with --resume to finish the sweep") from None
        except OSError as error:
            if error.errno not in DISK_FULL:
                raise
            raise StorageError(f"{os_error_text(error)}; {store.finished()} of {expected['chunks']} chunks are saved "
                               f"in {partial}: free some space and run the same command with --resume") from None
        try:
            with atomic_folder(out) as tmp:
                summary = write_sweep(exp, sha, tmp, run, argv, executor)
        except OSError as error:  # every chunk is saved (evaluate_sweep returned): only the outputs are missing
            if error.errno not in DISK_FULL:
                raise
            raise StorageError(f"{os_error_text(error)}; {out} is not written, but all {expected['chunks']} chunks "
                               f"are saved in {partial}: free some space and run the same command with --resume to "
                               "write the outputs (nothing is recomputed)") from None
    finally:
        store.close()
    store.discard()
    return summary


# fields of summary.json that describe the run, not its results: they differ between two runs of one sweep
RUN_FIELDS = ("wall_time_s", "compile_time_s", "rollouts_per_s", "env_steps_per_s", "resumed_chunks")


def write_sweep(exp: Experiment, sha: str, out_dir: str, run: SweepRun, argv=None, executor=None) -> dict:
    """Rank the evaluated gain sets and write results.csv, summary.json, best_gains.json, report.md and the plots.

    With validation also validation.csv, and best_gains.json holds the validated best. Every file goes into
    ``out_dir``, with report.html and the folder's provenance record.

    Args:
      exp: the sweep's experiment.
      sha: the config's sha256.
      out_dir: an existing output folder.
      run: the ``SweepRun``.
      argv: the command line, for the provenance.
      executor: the executor the run's chunks ran on (its compilations and provenance); default: a
        ``LocalExecutor``.

    Returns:
      The summary (summary.json's document, schema ``tecvp-sweep-summary/1``).
    """
    cfg = exp.config
    space: gs.GainSpace = exp.space
    values, all_flat, evaluation, wall, compile_s = run[:5]
    n = len(all_flat) - 1
    rows = ev.rollout_rows(len(all_flat), cfg.scenarios, cfg.slopes_deg, _samples(exp))
    scored = Scored(exp, all_flat, evaluation)
    order = scored.order(np.arange(n))
    ranks = np.empty(len(all_flat), np.int64)
    ranks[order] = np.arange(1, n + 1)
    ranks[n] = 0  # the reference row is not ranked
    keys = [ev.scenario_key(cfg.controller, s, exp.robot_value) for s in cfg.scenarios]
    compilations = {f"{k.name}" + (f"/{k.variant}" if k.variant else ""):
                    ev.compilations_of_executor(k, cfg.backend, exp.perturbation_spec, executor) for k in keys}
    best = int(order[0])
    validated = None if run.validation is None else Validated(exp, run.validation, scored, ranks)
    if validated is not None:
        best = int(validated.ids[validated.order[0]])
    prov = provenance.record(sha, cfg.sampler.seed, backend=cfg.backend, argv=argv,
                             executor=executor_lib.record(executor), robot=exp.robot_value)
    status_counts = {name: int(np.sum(scored.status[:n] == i)) for i, name in enumerate(obj.STATUSES)}
    rollout_status_counts = {name: int(np.sum(scored.rollout_status[evaluation.gain_set < n] == i))
                             for i, name in enumerate(obj.STATUSES)}
    top = [_summary_entry(scored, space, int(g), int(ranks[g])) for g in order[:cfg.top_k]]
    on_bounds = gs.bound_hits(space, space.values_of(scored.flat[best]))
    summary = {
        "schema": "tecvp-sweep-summary/1",
        "config": cfg.name,
        "controller": cfg.controller,
        "backend": cfg.backend,
        "scenarios": [s.model_dump() for s in cfg.scenarios],
        "slopes_deg": cfg.slopes_deg,
        "sampler": cfg.sampler.model_dump(),
        "dimensions": [d._asdict() for d in space.dimensions],
        "gain_sets": n,
        "rollouts": len(rows),
        "env_steps": evaluation.env_steps,
        "batch_size": cfg.batch_size,
        "chunks": evaluation.chunks,
        "wall_time_s": wall,
        "compile_time_s": compile_s,
        "rollouts_per_s": evaluation.computed_rollouts / wall,  # of the rollouts this run computed
        "env_steps_per_s": evaluation.computed_env_steps / wall,
        "compilations": compilations,
        "resumed_chunks": evaluation.resumed_chunks,
        "status_counts": status_counts,
        "rollout_status_counts": rollout_status_counts,
        **({"perturbations": perturbation_summary(exp.perturbation_spec),
            "aggregate": cfg.objective.aggregate.model_dump(), "min_success_rate": cfg.objective.min_success_rate,
            "gain_sets_meeting_min_success_rate": int(sum(scored.meets_success_rate(g) for g in range(n)))}
           if scored.perturbed else {}),
        **({"failing_draws": {"best": _failing_draws(exp, scored, best), "reference": _failing_draws(exp, scored, n)}}
           if scored.perturbed else {}),
        "best": top[0] if validated is None else validated.best_entry(),
        "best_on_bounds": [h._asdict() for h in on_bounds],
        "best_on_bounds_note": gs.bound_note(on_bounds),
        "reference": {"name": cfg.reference, **_summary_entry(scored, space, n, 0)},
        "top": top,
        **({"validation": validated.summary(int(order[0]))} if validated is not None else {}),
        "provenance": prov,
    }
    _write_results_csv(os.path.join(out_dir, "results.csv"), exp, scored, ranks, n)
    write_json(os.path.join(out_dir, "summary.json"), summary)
    if validated is None:
        source = {"kind": "sweep", "config": cfg.name, "gain_set": best, "rank": 1}
        document = gains_document(exp, all_flat[best], scored, best, sha, cfg.sampler.seed, source, argv)
    else:
        document = validated.gains_document(sha, argv)
        validated.write_csv(os.path.join(out_dir, "validation.csv"))
    write_json(os.path.join(out_dir, "best_gains.json"), document)

    plot_files = plots.plot_sweep(out_dir, exp, scored, values, n)
    _write_report(os.path.join(out_dir, "report.md"), exp, summary, scored, order, plot_files)
    outputs = ["results.csv", "summary.json", "best_gains.json", "report.md", *(name for _, name in plot_files),
               *(["validation.csv"] if validated is not None else []), html_reports.REPORT]
    provenance.write_folder_record(out_dir, prov, outputs, config=cfg.name)
    html_reports.write(out_dir, "sweep")  # from the files above, the provenance record among them
    return summary


class Validated:
    """A sweep's validation, scored: the re-evaluated gain sets ranked again on the fresh draws.

    Args:
      exp: the sweep's experiment (its documents record the validation draws).
      run: the ``ValidationRun``.
      sweep: the sweep's ``Scored`` (the reference last).
      sweep_ranks: (N + 1,) each sweep gain set's rank (0: the reference).
    """

    def __init__(self, exp, run: ValidationRun, sweep: Scored, sweep_ranks: np.ndarray):
        cfg = exp.config
        self.exp = exp._replace(perturbation_spec=cfg.validation_spec)  # its documents record the fresh draws
        self.run = run
        self.k = len(run.gain_sets)
        self.ids = np.append(run.gain_sets, sweep.num - 1)  # the sweep's index of each row (the reference last)
        self.sweep_ranks, self.sweep_objective = sweep_ranks[self.ids], sweep.objective[self.ids]
        self.scored = Scored(self.exp, run.flat, run.evaluation)
        self.order = self.scored.order(np.arange(self.k))
        self.ranks = np.zeros(self.k + 1, np.int64)  # the reference (last) is not ranked
        self.ranks[self.order] = np.arange(1, self.k + 1)

    def entry(self, j: int) -> dict:
        """Row ``j`` as a summary entry on the validation draws (gain_set and rank: the sweep's).

        Args:
          j: a row of the validation run (k: the reference).

        Returns:
          The entry, with ``validation_rank`` (0: the reference) and ``sweep_objective``.
        """
        out = _summary_entry(self.scored, self.exp.space, j, int(self.sweep_ranks[j]))
        return {**out, "gain_set": int(self.ids[j]), "validation_rank": int(self.ranks[j]),
                "sweep_objective": clean(self.sweep_objective[j])}

    def best_entry(self) -> dict:
        """summary.json's ``best``: the validated best, on the validation draws."""
        return {**self.entry(int(self.order[0])), "selected_by": "validation"}

    def summary(self, sweep_best: int) -> dict:
        """summary.json's ``validation`` block.

        It holds the settings, the ranking on the validation draws, which set was the sweep's rank 1 and which is the
        validated best.

        Args:
          sweep_best: the sweep's index of its rank-1 gain set.

        Returns:
          A JSON-ready dict.
        """
        v, spec = self.exp.config.validation, self.exp.perturbation_spec
        best = int(self.ids[self.order[0]])
        return {"top_k": self.k, "samples": v.samples, "seed": v.seed, "perturbations": perturbation_summary(spec),
                "rollouts": len(self.run.evaluation.gain_set), "wall_time_s": self.run.wall_time_s,
                "sweep_best": sweep_best, "validated_best": best, "best_changed": best != sweep_best,
                "ranking": [self.entry(int(j)) for j in self.order], "reference": self.entry(self.k)}

    def gains_document(self, sha: str, argv=None) -> dict:
        """best_gains.json of the validated best, its numbers on the validation draws.

        Args:
          sha: the config's sha256.
          argv: the command line, for the provenance.

        Returns:
          The document (``scoring.gains_document``), its ``source`` naming the validation.
        """
        j = int(self.order[0])
        v = self.exp.config.validation
        source = {"kind": "sweep", "config": self.exp.config.name, "gain_set": int(self.ids[j]),
                  "rank": int(self.sweep_ranks[j]), "selected_by": "validation",
                  "validation": {"top_k": self.k, "samples": v.samples, "seed": v.seed, "rank": 1},
                  "note": f"the best of the sweep's top {self.k} re-ranked on {v.samples} fresh draws (seed {v.seed}); "
                          "its objective, success rates and metrics are on those draws"}
        return gains_document(self.exp, self.run.flat[j], self.scored, j, sha, self.exp.config.sampler.seed, source, argv)

    def write_csv(self, path: str):
        """validation.csv: the re-evaluation's rows, the columns of results.csv.

        gain_set is the sweep's index; rank and gain_set_* are on the validation draws.

        Args:
          path: the file to write.
        """
        _write_results_csv(path, self.exp, self.scored, self.ranks, self.k, ids=self.ids)


def _summary_entry(scored: Scored, space: gs.GainSpace, g: int, rank: int) -> dict:
    return {"gain_set": g, "rank": rank, "objective": clean(scored.objective[g]),
            "status": obj.STATUSES[scored.status[g]],
            **(success_fields(scored, g) if scored.perturbed else {}),
            "values": {label: clean(v) for label, v in zip(space.labels, space.values_of(scored.flat[g]))},
            "tracking": clean(scored.tracking[g]), "active_wheel_min_fz_n": clean(scored.active_min[g]),
            **{k: clean(v[g]) for k, v in scored.margins.items()}, "scenarios": scored.scenario_table(g)}


SCENARIO_COLUMNS = ("scenario_success_rate", "scenario_objective", "scenario_cvar_x_rmse_m", "scenario_cvar_z_rmse_m")


def _scenario_cells(scored: Scored, g: int, i: int) -> list[str]:
    """The SCENARIO_COLUMNS of rollout ``i`` (of gain set ``g``): the values of its own scenario."""
    k = scored.scenario_of_rollout[i]
    return [f"{scored.scenario_success_rate[g, k]:.6g}", f"{scored.scenario_objective[g, k]:.6g}",
            *(f"{scored.scenario_cvar[m][g, k]:.6g}" for m in CVAR_TRACKING)]


def _write_results_csv(path, exp, scored: Scored, ranks, n, ids=None):
    """One row per rollout; with perturbations, the SCENARIO_COLUMNS at the end. ``ids``: the gain_set
    column's number of each of ``scored``'s gain sets (validation: the sweep's; default: their index)."""
    cfg = exp.config
    space: gs.GainSpace = exp.space
    e = scored.evaluation
    elements = space.layout.element_labels()
    term_names = [*obj.WEIGHT_TERMS, "fall"]
    perturbed = e.draw is not None
    header = (["gain_set", "rank", "reference", "scenario", "variant", "slope_deg"] + (["draw"] if perturbed else [])
              + list(space.labels) + elements + list(METRIC_COLUMNS) + [f"term_{t}" for t in term_names]
              + ["objective", "status", "gain_set_objective", "gain_set_status"]
              + (["gain_set_success_rate"] if perturbed else []) + list(MARGIN_COLUMNS)
              + (list(SCENARIO_COLUMNS) if perturbed else []))
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        for i in range(len(e.gain_set)):
            g = int(e.gain_set[i])
            spec = cfg.scenarios[e.scenario[i]]
            dims = space.values_of(scored.flat[g])
            row = [g if ids is None else int(ids[g]), int(ranks[g]), int(g == n), spec.name, spec.variant or "", f"{e.slope_deg[i]:g}"]
            row += [int(e.draw[i])] if perturbed else []
            row += [f"{v:.6g}" for v in dims] + [f"{v:.6g}" for v in scored.flat[g]]
            for k in METRIC_COLUMNS:
                v = e.metrics[k][i]
                row.append(str(bool(v)).lower() if k in ("fell", "nonfinite") else f"{float(v):.6g}")
            row += [f"{scored.terms[t][i]:.6g}" for t in term_names]
            row += [f"{scored.terms['total'][i]:.6g}", obj.STATUSES[scored.rollout_status[i]],
                    f"{scored.objective[g]:.6g}", obj.STATUSES[scored.status[g]]]
            row += [f"{scored.success_rate[g]:.6g}"] if perturbed else []
            row += [f"{scored.margins[k][g]:.6g}" for k in MARGIN_COLUMNS]
            row += _scenario_cells(scored, g, i) if perturbed else []
            writer.writerow(row)


def validation_lines(exp, summary: dict) -> list[str]:
    """The report's "Validation" section, from summary.json's ``validation`` block.

    Args:
      exp: the sweep's experiment.
      summary: summary.json's document.

    Returns:
      Markdown lines; none without a ``validation`` block.
    """
    cfg = exp.config
    v = summary.get("validation")
    if v is None:
        return []
    lines = ["## Validation", "",
             f"The sweep's top {v['top_k']} gain sets and the reference, re-run on {v['samples']} fresh draws (seed "
             f"{v['seed']}, the same perturbation ranges; the sweep ranked on seed {cfg.perturbations.seed}), "
             f"{v['rollouts']} rollouts in {v['wall_time_s']:.1f} s, ranked again the same way. Sweep rank 1: gain "
             f"set {v['sweep_best']}; best on the validation draws: gain set {v['validated_best']}"
             + (" (a different set)" if v["best_changed"] else " (the same)")
             + ". `best_gains.json` holds the validated best; `validation.csv` every validation rollout.", "",
             "| validation rank | gain set | sweep rank | objective (validation) | objective (sweep) | success rate | "
             "worst scenario's success | status |", "|---|---|---|---|---|---|---|---|"]
    for e in [*v["ranking"], v["reference"]]:
        label = str(e["validation_rank"]) if e["validation_rank"] else "paper"
        name = str(e["gain_set"]) if e["validation_rank"] else f"`{cfg.reference}`"
        cells = [label, name, str(e["rank"] or "-"), fmt(e["objective"]), fmt(e["sweep_objective"]),
                 fmt(e["success_rate"], 3), fmt(e["worst_scenario_success_rate"], 3), e["status"]]
        lines.append("| " + " | ".join(cells) + " |")
    return lines + [""]


def _perturbation_lines(exp, summary) -> list[str]:
    cfg = exp.config
    spec, agg = exp.perturbation_spec, cfg.objective.aggregate
    keys = ", ".join(f"{k} {r.low:g}" + (f"-{r.high:g}" if r.high != r.low else "") for k, r in spec.ranges)
    how = agg.method + (f" (alpha {agg.alpha:g})" if agg.method == "cvar" else "")
    return [f"- perturbations: {spec.samples} draws (seed {spec.seed}) per gain set, scenario and slope, the same "
            f"for every gain set: {keys}",
            f"- objective: {how} over each scenario's (entry and slope's) draws, then "
            f"{scenario_aggregate_text(exp)}; success rate = share of a gain set's rollouts that end ok; "
            f"{summary['gain_sets_meeting_min_success_rate']} of {summary['gain_sets']} gain sets reach the minimum "
            f"{cfg.objective.min_success_rate:g} on every scenario (the others rank after them)",
            "- Routh margin: n Kd (Kd K + Kk) / (m Kk K) of the stance height loop, n = 3 (tripod); stable above 1 "
            "(docs/stability.md)"]


def _failing_draws(exp, scored: Scored, g: int) -> list[dict]:
    """``replay.failing_draws`` of gain set ``g``'s rollouts (with each one's index into ``cfg.scenarios``)."""
    cfg = exp.config
    e = scored.evaluation
    return replay.failing_draws([{"scenario_index": int(e.scenario[i]), "scenario": cfg.scenarios[e.scenario[i]].name,
                                  "variant": cfg.scenarios[e.scenario[i]].variant, "slope_deg": e.slope_deg[i],
                                  "draw": e.draw[i], "status": int(scored.rollout_status[i])}
                                 for i in np.flatnonzero(e.gain_set == g)])


def _failing_lines(exp, summary) -> list[str]:
    """The report's failing draws of the best gain set and the reference, and the command that replays the
    first one (run in the sweep's folder: summary.json holds the draws' spec)."""
    cfg = exp.config
    reference_option = replay.reference_option(cfg.reference, cfg.controller)
    lines = ["Failing draws (scenario, slope: draw index (status)); `tecvp simulate ... --perturbations summary.json "
             "--draw N` replays one with its plots and events (docs/robustness.md):", ""]
    for key, label, option in (("best", "best", "--gains best_gains.json"),
                               ("reference", f"reference `{cfg.reference}`", reference_option)):
        failing = summary["failing_draws"][key]
        lines.append(f"- {label}: failing draws: {replay.failing_text(failing)}")
        if failing:
            first = failing[0]
            command = replay.replay_command(first, cfg.scenarios[first["scenario_index"]].model_dump(), cfg.backend,
                                            "summary.json", option, cfg.controller)
            lines.append(f"  (the first: `{command}`)")
    return lines


def _write_report(path, exp, summary, scored: Scored, order, plot_files):
    cfg = exp.config
    space: gs.GainSpace = exp.space
    n = summary["gain_sets"]
    lines = [f"# Sweep `{cfg.name}`", ""]
    scen = ", ".join(s.name + (f" ({s.variant})" if s.variant else "")
                     + (f", {s.periods} period(s)" if s.periods else "")
                     + (f", first {s.duration_s:g} s" if s.duration_s else "") for s in cfg.scenarios)
    lines += [f"- robot `{exp.robot_value.name}` (sha256 {exp.robot_value.sha256[:12]}), controller `{cfg.controller}`, "
              f"backend `{cfg.backend}`, scenarios: {scen}; slopes {cfg.slopes_deg} deg "
              "(wheeled_slope only; flat scenarios run once)",
              f"- sampler `{cfg.sampler.type}` (seed {cfg.sampler.seed}): {n} gain sets over "
              f"{', '.join(space.labels) or 'no dimension'}; base gain set `{cfg.gain_space.base}`",
              f"- {summary['rollouts']} rollouts ({summary['env_steps']} env steps of 1 ms) in {summary['chunks']} "
              f"chunks of {summary['batch_size']}: {summary['wall_time_s']:.1f} s wall, of which "
              f"{summary['compile_time_s']:.1f} s compiling; {summary['rollouts_per_s']:.2f} rollouts/s, "
              f"{summary['env_steps_per_s']:.0f} env-steps/s; compilations of the rollout program: "
              f"{summary['compilations']}"
              + (f"; {summary['resumed_chunks']} chunks read back from the interrupted run" if summary["resumed_chunks"]
                 else ""),
              f"- gain-set status: {summary['status_counts']} (any status other than ok is ranked last)"
              if not scored.perturbed else
              f"- gain-set status (worst over its draws): {summary['status_counts']}",
              *(_perturbation_lines(exp, summary) if scored.perturbed else []),
              f"- config sha256 `{summary['provenance']['config_sha256']}`, command `{summary['provenance']['command']}`",
              "", f"## Top {min(cfg.top_k, n)} (objective: lower is better), with the paper's reference", ""]
    head = ["rank", "gain set", *space.labels, "objective", *(["success rate"] if scored.perturbed else []),
            "tracking", "min active-wheel F [N]", "status", "Routh margin (tripod)"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    ref = n

    def row(g, rank_label):
        dims = space.values_of(scored.flat[g])
        cells = [rank_label, str(g) if g != ref else f"`{cfg.reference}`", *[fmt(v) for v in dims],
                 fmt(scored.objective[g]), *([fmt(scored.success_rate[g], 3)] if scored.perturbed else []),
                 fmt(scored.tracking[g]), fmt(scored.active_min[g], 4), obj.STATUSES[scored.status[g]],
                 fmt(scored.margins["routh_margin_tripod"][g], 3)]
        return "| " + " | ".join(cells) + " |"

    for rank, g in enumerate(order[:cfg.top_k], start=1):
        lines.append(row(int(g), str(rank)))
    lines.append(row(ref, "paper"))
    best = int(order[0])
    if summary["best_on_bounds_note"]:
        lines += ["", f"**Bound:** {summary['best_on_bounds_note']}."]
    if scored.perturbed:
        lines += ["", *_failing_lines(exp, summary)]
    lines += ["", *objective_terms_table(cfg.objective.as_spec(), scored, best, ref)]
    lines += ["", *scenario_table_lines(exp, scored, [("rank 1", best), (f"`{cfg.reference}`", ref)])]
    lines += ["", "Full gains of the best set: `best_gains.json`; every rollout: `results.csv`.", ""]
    lines += validation_lines(exp, summary)
    for title, name in plot_files:
        lines += [f"## {title}", "", f"![{title}]({name})", ""]
    with open(path, "w", encoding="utf-8") as handle:
        handle.write("\n".join(lines))
