"""``tecvp compare FILE.json``: a gain set beside the paper's table, element by element, then both
re-simulated on the file's scenarios, on its tuning slopes and its held-out slopes (or the slopes given),
with their metrics and objectives side by side.

The scenarios, slopes, objective and perturbations come from the file (best_gains.json records them: a
perturbed run's file holds its draws' spec, its samples, seed and each key's [low, high]); a gains file without
them is compared on one tripod period of the ideal robot and the default objective. ``--perturbations FILE``
replaces the file's perturbations (and its risk settings) with those of another file.
"""

from __future__ import annotations

import json
import os
from typing import Any, NamedTuple

import numpy as np

from tecvp_jax._errors import TecvpError
from tecvp_jax.model.robot import robot_option
from tecvp_jax.model.robot_file import RobotError
from tecvp_jax.store import outputs, provenance
from tecvp_jax.store.atomic import atomic_text
from tecvp_jax.store.gains_io import SCHEMA as GAINS_SCHEMA
from tecvp_jax.store.gains_io import GainsFileError, load_gains, read_document
from tecvp_jax.tuning import config as config_lib
from tecvp_jax.tuning import evaluate as ev
from tecvp_jax.tuning import executor as executor_lib
from tecvp_jax.tuning import experiment, html_reports, replay, scoring
from tecvp_jax.tuning import gain_space as gs
from tecvp_jax.tuning import objective as obj
from tecvp_jax.tuning.experiment import Experiment

SHOWN_METRICS = ("x_rmse_m", "z_rmse_m", "pitch_max_abs_rad", "roll_max_abs_rad", "active_wheel_min_fz_n",
                 "passive_wheel_fz_min_n", "passive_wheel_fz_max_n", "survival_fraction")


class CompareError(TecvpError, ValueError):
    """A gains file, perturbations file or option that ``tecvp compare`` cannot use (one line)."""
    pass


OUTPUTS = ("compare.json", "compare.md", "compare.html")  # what compare --out writes into its folder


def _read(path):
    try:
        doc = read_document(path)
    except GainsFileError as error:
        raise CompareError(str(error)) from None
    if not isinstance(doc, dict):
        raise CompareError(f"{path}: must hold a JSON object (schema {GAINS_SCHEMA})")
    return doc


def read_perturbations(path: str) -> dict:
    """The ``perturbations`` section (and ``objective.aggregate`` / ``min_success_rate``, if any) of a YAML file.

    A config that ``extends:`` a recipe gives the merged sections.

    Args:
      path: a config file.

    Returns:
      {``perturbations``: the raw section, ``risk``: the raw ``aggregate`` and ``min_success_rate`` it sets}.

    Raises:
      CompareError: the file cannot be read or has no perturbations section.
    """
    try:
        raw, digest = config_lib.read_config_file(path)
        raw, _ = config_lib.extended(raw, digest)  # a config that extends a recipe: the merged sections
    except config_lib.ConfigError as error:
        raise CompareError(f"--perturbations: {error}") from None
    if not isinstance(raw, dict) or "perturbations" not in raw:
        raise CompareError(f"--perturbations: {path} has no perturbations section")
    objective = raw.get("objective") or {}
    return {"perturbations": raw["perturbations"],
            "risk": {k: objective[k] for k in ("aggregate", "min_success_rate") if isinstance(objective, dict)
                     and k in objective}}


def _recorded_perturbations(block, path: str) -> dict:
    """The config section of the ``perturbations`` block a perturbed run's gains file records.

    Args:
      block: the file's ``perturbations`` value: {samples, seed, ranges: {key: [low, high]}}
        (``scoring.perturbation_summary``).
      path: the gains file, for the message.

    Returns:
      The ``perturbations:`` section of a config with those draws (``replay``'s reading of a JSON output's block).

    Raises:
      CompareError: the block is not of that form (one line naming the file).
    """
    if not isinstance(block, dict):
        raise CompareError(f"{path}: perturbations: must be a mapping {{samples, seed, ranges}}, got "
                           f"{type(block).__name__}")
    try:
        return replay.config_section_of_block(block)
    except replay.ReplayError as error:
        raise CompareError(f"{path}: {str(error).removeprefix('--perturbations: ')}") from None


class Setup(NamedTuple):
    """What a comparison re-simulates: the file's gains beside ``exp.reference_gains``, on ``exp``'s scenarios,
    slopes, objective and perturbations, on ``backend``."""

    exp: Experiment
    gains: Any  # the file's gain pytree
    backend: str


def comparison_setup(path: str, reference: str = "table3", slopes=None, batch_size: int | None = None,
                     backend: str | None = None, perturbations: str | None = None, robot_path: str | None = None,
                     any_robot: bool = False) -> Setup:
    """The comparison's config, read from the gains file (its scenarios, slopes and objective) and the options, checked.

    Args:
      path: the gains file (schema tecvp-gains/1).
      reference: the named gain set beside it (``table3`` becomes ``table4`` for a VMC file).
      slopes: slopes [deg] in place of the file's tuning slopes (then no held-out slopes), or None.
      batch_size: rollouts per compiled batch; None: the file's, at most one slope group's rollouts.
      backend: ``mjx`` or ``mujoco``; None: the file's ``backend`` key, mjx for a file without one.
      perturbations: a YAML file whose perturbations section both gain sets are re-simulated under (the same draws
        for both), with its ``objective.aggregate`` and ``min_success_rate``; or None: the perturbations the gains
        file records (a perturbed run's best_gains.json: the draws it was scored on), the ideal robot without.
      robot_path: a robot file (``--robot``), or None for the paper robot.
      any_robot: accept a gains file tuned for another robot.

    Returns:
      The ``Setup``.

    Raises:
      CompareError: the gains file, robot file or perturbations file cannot be read or used, the backend or
        controller is unknown, or the resulting config does not validate.
    """
    doc = _read(path)
    backend = backend or doc.get("backend") or "mjx"
    if backend not in config_lib.BACKENDS:
        raise CompareError(f"{path}: backend must be one of {', '.join(config_lib.BACKENDS)}, got {backend!r}")
    controller = doc.get("controller", "tecvp")
    if controller not in ("tecvp", "vmc"):
        raise CompareError(f"{path}: controller must be tecvp or vmc, got {controller!r}")
    try:
        robot_value = robot_option(robot_path)  # None for the paper's robot, as load_gains takes it
        gains = load_gains(path, controller, robot=robot_value, any_robot=any_robot)
    except RobotError as error:  # "--robot: PATH: why"
        raise CompareError(str(error)) from None
    except GainsFileError as error:
        raise CompareError(str(error)) from None
    if controller == "vmc" and reference == "table3":
        reference = "table4"  # the paper's VMC table
    raw = {"controller": controller, "reference": reference,
           "scenarios": doc.get("scenarios") or [{"name": "tripod"}],  # one period: the config default
           "slopes_deg": doc.get("slopes_deg") or [0.0],
           "held_out_slopes_deg": doc.get("held_out_slopes_deg") or [],
           "objective": (doc.get("objective") or {}).get("spec") or {},
           "batch_size": batch_size or 1}
    if slopes is not None:
        raw["slopes_deg"], raw["held_out_slopes_deg"] = slopes, []
    if perturbations is not None:
        extra = read_perturbations(perturbations)
        raw["perturbations"] = extra["perturbations"]
        raw["objective"] = {**{k: v for k, v in raw["objective"].items()
                               if k not in ("aggregate", "min_success_rate")}, **extra["risk"]}
    elif doc.get("perturbations") is not None:  # a perturbed run's file: the draws it was scored on
        raw["perturbations"] = _recorded_perturbations(doc["perturbations"], path)
    raw["scenarios"] = [{k: v for k, v in s.items() if v is not None and not (k == "periods" and s["name"] != "tripod")}
                        for s in raw["scenarios"]] if isinstance(raw["scenarios"], list) else raw["scenarios"]
    try:
        exp = experiment.validate(raw, "compare", os.path.dirname(os.path.abspath(path)), robot_path=robot_path,
                                  any_robot=any_robot)
        cfg = exp.config
    except config_lib.ConfigError as error:
        where = ("--slopes-deg" if slopes is not None and "slopes" in str(error) else
                 f"--perturbations {perturbations}" if perturbations is not None and "perturbations" in str(error)
                 else path)
        raise CompareError(f"{where}: {error}") from None
    samples = 0 if exp.perturbation_spec is None else exp.perturbation_spec.samples
    if batch_size is None:  # no more than one chunk's worth: the rollouts of the larger slope group
        most = max(len(ev.rollout_rows(2, cfg.scenarios, g, samples)) for g in (cfg.slopes_deg,
                                                                              cfg.held_out_slopes_deg or [0.0]))
        exp = exp._replace(config=cfg.model_copy(update={"batch_size": min(int(doc.get("batch_size") or most), most)}))
    return Setup(exp, gains, backend)


def comparison(path: str, reference: str = "table3", slopes=None, batch_size: int | None = None,
               backend: str | None = None, perturbations: str | None = None, robot_path: str | None = None,
               any_robot: bool = False, executor=None) -> dict:
    """The file's gains and the reference re-simulated side by side.

    Args:
      path, reference, slopes, batch_size, backend, perturbations, robot_path, any_robot: as for
        ``comparison_setup``.
      executor: where the chunks run (default: a ``LocalExecutor``, this process).

    Returns:
      A JSON-ready dict: per slope group (tuning, held-out) the two gain sets' objectives, statuses and rollouts
      (with perturbations, success rates and per-scenario groups of draws), and the gains element by element
      (``ratio`` = file / reference, None where the reference is 0).

    Raises:
      CompareError: as ``comparison_setup``.
    """
    exp, gains, backend = comparison_setup(path, reference, slopes, batch_size, backend, perturbations, robot_path,
                                           any_robot)
    cfg = exp.config
    controller = cfg.controller
    layout = gs.GainLayout(controller)
    spec = exp.perturbation_spec
    flats = np.stack([layout.flatten(gains), layout.flatten(exp.reference_gains)])
    groups = [("tuning", cfg.slopes_deg)]
    if cfg.held_out_slopes_deg:
        groups.append(("held-out", cfg.held_out_slopes_deg))
    results = []
    for label, group_slopes in groups:
        if label == "held-out" and not any(ev.uses_slopes(s) for s in cfg.scenarios):
            continue
        evaluation = ev.evaluate(controller, cfg.scenarios, group_slopes, flats, cfg.batch_size,
                                 backend=backend, perturbations=spec, executor=executor, robot_value=exp.robot_value)
        scored = scoring.Scored(exp.with_slopes(group_slopes), flats, evaluation)
        entry = {"slopes": label, "slopes_deg": group_slopes,
                 "objective": [scoring.clean(scored.objective[0]), scoring.clean(scored.objective[1])],
                 "status": [obj.STATUSES[scored.status[0]], obj.STATUSES[scored.status[1]]],
                 "rollouts": [scored.rollouts_of(0), scored.rollouts_of(1)]}
        if spec is not None:
            entry["success_rate"] = [scoring.clean(scored.success_rate[0]), scoring.clean(scored.success_rate[1])]
            entry["groups"] = [_draw_groups(scored.rollouts_of(0)), _draw_groups(scored.rollouts_of(1))]
        results.append(entry)
    elements = []
    for label, mine, theirs in zip(layout.element_labels(), flats[0], flats[1]):
        elements.append({"gain": label, "file": float(mine), "reference": float(theirs),
                         "ratio": float(mine / theirs) if theirs else None})
    return {"file": os.path.abspath(path), "reference": cfg.reference, "controller": controller, "backend": backend,
            "robot": exp.robot_value.record,
            "elements": elements, "results": results, "objective_spec": cfg.objective.as_spec(),
            **({"perturbations": scoring.perturbation_summary(spec),  # the file that holds them: the gains file's own
                "perturbations_file": os.path.abspath(perturbations if perturbations is not None else path)}
               if spec is not None else {})}


def _draw_groups(rollouts: list) -> list:
    """Per (scenario, slope) of a perturbed comparison: draws, success rate, mean and worst objective, and the
    mean of each shown metric over the draws."""
    groups: dict = {}
    for r in rollouts:
        groups.setdefault((r["scenario"], r.get("variant"), r["slope_deg"]), []).append(r)
    out = []
    for (name, variant, slope), mine in groups.items():
        objective = [r["objective"] if r["objective"] is not None else np.inf for r in mine]
        entry = {"scenario": name, "variant": variant, "slope_deg": slope, "draws": len(mine),
                 "success_rate": float(np.mean([r["status"] == "ok" for r in mine])),
                 "objective_mean": float(np.mean(objective)), "objective_worst": float(np.max(objective)),
                 "worst_status": max((r["status"] for r in mine), key=obj.STATUSES.index)}
        for m in SHOWN_METRICS:
            values = [r[m] for r in mine if r[m] is not None]
            entry[m] = float(np.mean(values)) if values else None
        out.append(entry)
    return out


def _table(headers, rows, markdown):
    if markdown:
        lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(headers, widths)), "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(lines)


def render(result: dict, markdown: bool) -> str:
    """The comparison as text tables, or as Markdown.

    Args:
      result: a ``comparison`` dict.
      markdown: Markdown tables and headings; else aligned plain text.

    Returns:
      The text, ending in a newline.
    """
    fmt = scoring.fmt
    ref = result["reference"]
    head = "## " if markdown else ""
    out = [f"{head}Gains of {os.path.basename(result['file'])} against `{ref}`", ""]
    out.append(_table(["gain", "file", ref, "ratio file/ref"],
                      [[e["gain"], fmt(e["file"]), fmt(e["reference"]), fmt(e["ratio"], 3)]
                       for e in result["elements"]], markdown))
    for res in result["results"]:
        out += ["", f"{head}Re-simulated ({result.get('backend', 'mjx')}) on the {res['slopes']} slopes "
                    f"{res['slopes_deg']} deg: objective "
                    f"{fmt(res['objective'][0])} ({res['status'][0]}) against {fmt(res['objective'][1])} "
                    f"({res['status'][1]}) for `{ref}`", ""]
        if "groups" in res:
            out[-2] = out[-2].rstrip() + (f"; success rate {fmt(res['success_rate'][0], 3)} against "
                                          f"{fmt(res['success_rate'][1], 3)} under {result['perturbations']['samples']} "
                                          f"perturbation draws (the same for both)")
            headers = ["scenario", "slope", "gains", "draws", "success rate", "worst status", "mean objective",
                       "worst objective", *(f"mean {m}" for m in SHOWN_METRICS)]
            rows = []
            for mine, theirs in zip(*res["groups"]):
                for label, g in (("file", mine), (ref, theirs)):
                    name = g["scenario"] + (f"/{g['variant']}" if g.get("variant") else "")
                    rows.append([name, f"{g['slope_deg']:g}", label, str(g["draws"]), fmt(g["success_rate"], 3),
                                 g["worst_status"], fmt(g["objective_mean"]), fmt(g["objective_worst"]),
                                 *[fmt(g[m]) for m in SHOWN_METRICS]])
            out.append(_table(headers, rows, markdown))
            continue
        headers = ["scenario", "slope", "gains", "status", "objective", *SHOWN_METRICS]
        rows = []
        for mine, theirs in zip(*res["rollouts"]):
            for label, r in (("file", mine), (ref, theirs)):
                name = r["scenario"] + (f"/{r['variant']}" if r.get("variant") else "")
                rows.append([name, f"{r['slope_deg']:g}", label, r["status"], fmt(r["objective"]),
                             *[fmt(r[m]) for m in SHOWN_METRICS]])
        out.append(_table(headers, rows, markdown))
    return "\n".join(out) + "\n"


def run_compare(path, reference="table3", slopes=None, markdown=False, out=None, argv=None,
                batch_size=None, backend=None, perturbations=None, robot_path=None, any_robot=False,
                executor=None) -> str:
    """``tecvp compare``: the comparison's text, and with ``out`` its files.

    With ``out``: compare.json (with a provenance block), compare.md, compare.html and the folder's provenance record.

    Args:
      path, reference, slopes, batch_size, backend, perturbations, robot_path, any_robot: as for
        ``comparison_setup``.
      markdown: render Markdown instead of plain text.
      out: an output folder, or None.
      argv: the command line, for the provenance.
      executor: where the chunks run (``executor.make``; default: a ``LocalExecutor``, this process); the caller
        closes it.

    Returns:
      The rendered comparison.

    Raises:
      CompareError: as ``comparison_setup``.
    """
    result = comparison(path, reference, slopes, batch_size, backend, perturbations, robot_path, any_robot,
                        executor)
    text = render(result, markdown)
    if out is not None:
        os.makedirs(out, exist_ok=True)
        # the input is the gains file: its digest, and the seed of the run that made it
        result["provenance"] = provenance.record(provenance.file_digest(path), _read(path).get("seed"),
                                                 backend=result["backend"], argv=argv,
                                                 executor=executor_lib.record(executor), robot=result["robot"])
        provenance.write_folder_record(out, result["provenance"], list(OUTPUTS), gains_file=os.path.abspath(path))
        atomic_text(os.path.join(out, "compare.json"), json.dumps(result, indent=2) + "\n")
        atomic_text(os.path.join(out, "compare.md"), render(result, True))
        html_reports.write(out, "compare")
        outputs.claim(out, [*OUTPUTS, provenance.PROVENANCE])
    return text
