"""``tecvp robustness GAINS.json``: how much of the real world a gain set survives, measured in simulation.

For one gain set, on the config's scenarios (default: one tripod period) and perturbations (default:
``defaults.default_robustness_config()``, a realistic set of sensors, bus timing, payload, ground and a push):

- **draws**: ``samples`` random draws of every perturbation; the success rate (share of rollouts ending
  ``ok``) and the mean, CVaR (alpha of the config's ``objective.aggregate``, default 0.2) and worst of each
  metric over them;
- **delay margin**: the largest control delay [ms] up to which every scenario still ends ``ok`` on the nominal
  robot, searched in steps of the robot's control period (``latency_steps`` counts them; 1 ms on the paper's
  robot) from 0 to ``config.MAX_DELAY_MS`` (``max_delay_steps``), reported in ms;
- **gain margin**: the range of one common factor on the stance gains (K, Kd, Kk), over
  ``GAIN_FACTORS`` (0.1x-10x), around 1 in which every scenario still ends ``ok`` on the nominal robot;
- **per axis**: each perturbation key alone at the high end of its range (``axis_samples`` draws of the
  rest of its randomness: noise, directions);
- the analytic margins of ``control.stability`` beside the measured ones.

All rollouts of a scenario go through one compiled program (one perturbation spec covering every part),
chunked by ``batch_size``. Deterministic: the draws are seeded by the config's ``perturbations.seed``.
"""

from __future__ import annotations

import hashlib
import math
import os

import numpy as np

from tecvp_jax._errors import TecvpError
from tecvp_jax.control import stability
from tecvp_jax.model.robot import paper_robot
from tecvp_jax.report import robustness_plots
from tecvp_jax.report.wording import delay_margin_text, gain_margin_text
from tecvp_jax.sim import perturbations as pert
from tecvp_jax.sim.simulate import to_python as clean
from tecvp_jax.store import provenance
from tecvp_jax.store.atomic import write_json
from tecvp_jax.store.gains_io import gains_to_dict
from tecvp_jax.tuning import config as config_lib
from tecvp_jax.tuning import evaluate as ev
from tecvp_jax.tuning import executor as executor_lib
from tecvp_jax.tuning import experiment, html_reports, replay, risk
from tecvp_jax.tuning import gain_space as gs
from tecvp_jax.tuning import objective as obj
from tecvp_jax.tuning.defaults import default_robustness_config, scaled_perturbations
from tecvp_jax.tuning.experiment import Experiment
from tecvp_jax.tuning.risk import wilson_interval

SCHEMA = "tecvp-robustness/1"
GAIN_FACTORS = np.round(np.geomspace(0.1, 10.0, 21), 6)  # 1.0 is the middle one
AXIS_SAMPLES = 8
MAX_AXIS_SAMPLES = 1000  # draws of one key alone (--axis-samples)
# larger is worse for every reported metric but these, where smaller is worse
SMALLER_IS_WORSE = ("survival_fraction", "progress_ratio", "active_wheel_min_fz_n", "active_wheel_contact_fraction",
                    "passive_wheel_fz_min_n")
REPORTED_METRICS = ("objective", "x_rmse_m", "z_rmse_m", "roll_max_abs_rad", "pitch_max_abs_rad", "torque_rms_nm",
                    "survival_fraction", "active_wheel_min_fz_n", "active_wheel_contact_fraction")

# A realistic robot (SI): a 16-bit output encoder (9.6e-5 rad) with a little electrical noise, rates from a
# filtered difference, a MEMS IMU behind an attitude estimator, kinematic odometry for the torso, a bus
# that delivers the torques 0-2 ms late, up to 15 kg of payload anywhere within 10 cm of the centre, ground
# from wet rock to dry regolith, and a 100 N shove for 0.1 s sometime in the gait.
class RobustnessError(TecvpError, ValueError):
    """A robustness config or option that cannot be used (one line)."""
    pass


def load_setup(config_path: str | None, samples: int | None, backend: str | None, robot_path: str | None = None,
               any_robot: bool = False):
    """(config, sha256) of the robustness run: the file's, or ``defaults.default_robustness_config()``.

    A config without perturbations gets the default set, carried over to the robot
    (``defaults.scaled_perturbations``); its ``tune:`` section is dropped.

    Args:
      config_path: a config file (``extends:`` applied), or None for the default config.
      samples: draws per scenario and slope in place of the config's ``perturbations.samples``, or None.
      backend: ``mjx`` or ``mujoco`` in place of the config's, or None.
      robot_path: a robot file (``--robot``) in place of the config's robot, or None.
      any_robot: accept gains files the config names that were tuned for another robot (``--any-robot``).

    Returns:
      (validated ``Config``, its sha256: the file's, or that of the default config's canonical text).

    Raises:
      RobustnessError: the config cannot be read, is not a non-empty mapping, or does not validate with the
        overrides (its robot file included).
    """
    default_ranges = config_path is None
    if config_path is None:
        raw = default_robustness_config()
        sha, name, where = None, raw["name"], "."
    else:
        try:
            raw, sha = config_lib.read_config_file(config_path)
            raw, sha = config_lib.extended(raw, sha)  # `extends: mission`: the recipe with the file's changes
        except config_lib.ConfigError as error:
            raise RobustnessError(str(error)) from None
        if not isinstance(raw, dict) or not raw:
            raise RobustnessError(f"{config_path}: the config: must be a non-empty mapping")
        name, where = os.path.splitext(os.path.basename(config_path))[0], os.path.dirname(os.path.abspath(config_path))
        raw = dict(raw)
        if raw.get("perturbations") is None:
            raw["perturbations"] = default_robustness_config()["perturbations"]
            default_ranges = True
    raw["perturbations"] = dict(raw["perturbations"])
    if samples is not None:
        raw["perturbations"]["samples"] = samples
    if backend is not None:
        raw["backend"] = backend
    raw.pop("tune", None)
    try:
        exp = experiment.validate(raw, name, where, robot_path=robot_path, any_robot=any_robot)
        if default_ranges and exp.robot_value != paper_robot():
            raw["perturbations"] = scaled_perturbations(raw["perturbations"], exp.robot_value)
            exp = experiment.validate(raw, name, where, robot_path=robot_path, any_robot=any_robot)
    except config_lib.ConfigError as error:
        raise RobustnessError(f"{config_path or 'the default robustness config'}: {error}") from None
    if sha is None:
        sha = hashlib.sha256(config_lib.canonical_text(raw).encode()).hexdigest()
    return exp, sha


def max_delay_steps(robot=None) -> int:
    """The last control delay the delay search runs: ``config.MAX_DELAY_MS`` in whole control periods of ``robot``.

    Args:
      robot: a ``model.robot.Robot`` (None: the paper's).

    Returns:
      The delay [steps], rounded down (20 on the paper's 1 ms robot, 10 on a 2 ms one).
    """
    return experiment.delay_steps(config_lib.MAX_DELAY_MS, robot, whole="down")


def delay_ms(steps: int, robot=None) -> float:
    """A control delay of ``steps`` control periods of ``robot`` in ms.

    Args:
      steps: the delay [steps].
      robot: a ``model.robot.Robot`` (None: the paper's).

    Returns:
      The delay [ms], rounded to the nanosecond (no float noise in JSON).
    """
    return round(steps * experiment.control_period_ms(robot), 6)


def search_spec(spec: pert.PerturbationSpec, robot=None) -> pert.PerturbationSpec:
    """``spec`` with its latency range widened to the delay search's (one program for every part).

    Args:
      spec: the run's perturbation spec.
      robot: the robot whose control period the search steps in (None: the paper's).

    Returns:
      The spec with ``latency_steps`` from its low end (0 without one) to at least ``max_delay_steps(robot)``.
    """
    ranges = dict(spec.ranges)
    low = ranges["latency_steps"].low if "latency_steps" in ranges else 0.0
    high = max(ranges["latency_steps"].high if "latency_steps" in ranges else 0.0, max_delay_steps(robot))
    ranges["latency_steps"] = pert.Range(low, high)
    return pert.PerturbationSpec(spec.samples, spec.seed, tuple(sorted(ranges.items())))


def axis_specs(spec: pert.PerturbationSpec, samples: int = AXIS_SAMPLES) -> dict:
    """Per key of ``spec`` (the push as one): a spec of ``samples`` draws with that key alone at one end of its range.

    The key alone is at the high end of its range (the push's force and duration high, its start in the middle of
    its range); as ``KEY@low``, at the low end where the range has one (friction, strength and scale factors are
    harsher there). ``terrain_roughness_m`` carries ``terrain_wavelength_m``'s high end along and is left out at a
    roughness of 0.

    Args:
      spec: the run's perturbation spec.
      samples: draws per key (the rest of its randomness: noise, directions); 0 for none.

    Returns:
      KEY or ``KEY@low`` -> (its value, or the push's {force_n, duration_s, time_s}; its ``PerturbationSpec``);
      empty with ``samples`` 0.
    """
    out = {}
    if samples == 0:
        return out
    ranges = dict(spec.ranges)
    for key, r in ranges.items():
        if key.startswith("push.") or key == "terrain_wavelength_m":
            continue
        for end, value in (("", r.high), ("@low", r.low)):
            if end and r.low == r.high:
                continue
            keys = {key: value}
            if key == "terrain_roughness_m" and "terrain_wavelength_m" in ranges:
                keys["terrain_wavelength_m"] = ranges["terrain_wavelength_m"].high
            if key == "terrain_roughness_m" and value <= 0:
                continue  # no rough ground at all: nothing to report
            out[key + end] = (value, pert.make_spec(samples, spec.seed, keys))
    if "push.force_n" in ranges:
        push = {"force_n": ranges["push.force_n"].high, "duration_s": ranges["push.duration_s"].high,
                "time_s": 0.5 * (ranges["push.time_s"].low + ranges["push.time_s"].high)}
        out["push"] = (push, pert.make_spec(samples, spec.seed, {"push": push}))
    return out


def _scaled_stance(layout: gs.GainLayout, flat: np.ndarray, factor: float) -> np.ndarray:
    gains = layout.unflatten(np.asarray(flat, np.float64))
    stance = gains.stance._replace(K=gains.stance.K * factor, Kd=gains.stance.Kd * factor,
                                   Kk=gains.stance.Kk * factor)
    return layout.flatten(gains._replace(stance=stance))


def _contiguous_ok(values, ok, centre_index):
    """(low, high) of the run of ``ok`` entries around ``centre_index`` (None if the centre is not ok)."""
    if not ok[centre_index]:
        return None, None
    lo = hi = centre_index
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < len(ok) - 1 and ok[hi + 1]:
        hi += 1
    return float(values[lo]), float(values[hi])


def _stats(values, alpha, smaller_is_worse=False):
    values = np.asarray(values, np.float64)
    values = values[np.isfinite(values)]
    if not len(values):
        return {"mean": None, "cvar": None, "worst": None}
    signed = -values if smaller_is_worse else values
    sign = -1.0 if smaller_is_worse else 1.0
    return {"mean": float(np.mean(values)), "cvar": sign * risk.cvar(signed, alpha), "worst": sign * float(np.max(signed))}


def run(gains_path: str, exp: Experiment, gains, axis_samples: int = AXIS_SAMPLES, executor=None, note=None) -> dict:
    """Every part of the module's list for one gain set; the ``robustness.json`` document (without provenance).

    Args:
      gains_path: the gains file's path, or the name of a gain set; recorded as ``gains_file`` (absolute where
        the file exists).
      exp: the run's experiment (``load_setup``).
      gains: the gain set (the ``cfg.controller``'s gains).
      axis_samples: draws per key of the one-at-a-time part (``axis_specs``).
      executor: where the chunks run (default: a ``LocalExecutor``, this process).
      note: ``note(text)`` progress callback (a line before the first scenario and one as each scenario and slope
        ends), or None.

    Returns:
      The document (schema ``tecvp-robustness/1``): success rate and status counts over the draws, failing draws,
      per-scenario rows, metric statistics (mean, CVaR, worst), the control period [ms], the delay margin [ms] and
      scan, the stance gain margin (factors) and scan, per-axis outcomes, analytic margins and the rollouts run.
    """
    cfg = exp.config
    spec = exp.perturbation_spec
    wide = search_spec(spec, exp.robot_value)
    axes = axis_specs(spec, axis_samples)
    layout = gs.GainLayout(cfg.controller)
    flat = layout.flatten(gains)
    alpha = cfg.objective.aggregate.alpha
    parts = {"draws": [], "delay": [], "gain": [], "axis": []}
    compilations = {}
    runs = [(s, slope) for s, scen in enumerate(cfg.scenarios) for slope in (cfg.slopes_deg if ev.uses_slopes(scen)
                                                                             else [0.0])]
    delays = max_delay_steps(exp.robot_value) + 1
    each = (f"{spec.samples} draws, {delays} delays (0-{delay_ms(delays - 1, exp.robot_value):g} ms)"
            + (f", {len(GAIN_FACTORS)} gain factors" if cfg.controller == "tecvp" else "")
            + (f", {sum(one.samples for _, one in axes.values())} draws of one key alone" if axes else ""))
    if note is not None:
        note(f"{len(runs)} scenario run(s) on {cfg.backend}, each {each}")
    for s, scen in enumerate(cfg.scenarios):
        prog = ev.program(ev.scenario_key(cfg.controller, scen, exp.robot_value), cfg.backend, wide)
        spots = prog.start_contacts_xy
        nominal = pert.nominal_draw(wide)
        for slope in (cfg.slopes_deg if ev.uses_slopes(scen) else [0.0]):
            terrain = ev.terrain_for(prog, slope)
            rows = []  # (part, label, gains, draw)
            rows += [("draws", d, flat, pert.draw(spec, d, spots)) for d in range(spec.samples)]
            rows += [("delay", k, flat, nominal._replace(latency_steps=np.asarray(k))) for k in range(delays)]
            if cfg.controller == "tecvp":
                rows += [("gain", f, _scaled_stance(layout, flat, f), nominal) for f in GAIN_FACTORS]
            for key, (_, one) in axes.items():
                rows += [("axis", (key, d), flat, _in_shape(pert.draw(one, d, spots), one, wide)) for d in range(one.samples)]
            draws = pert.as_batch([r[3] for r in rows])
            metrics = ev.evaluate_rows(prog, np.stack([r[2] for r in rows]), [terrain] * len(rows), draws,
                                       cfg.batch_size, executor=executor)
            objective = np.asarray(obj.objective_terms(metrics, cfg.objective.as_spec())["total"], np.float64)
            for i, (part, label, _, _) in enumerate(rows):
                parts[part].append({"scenario": s, "slope_deg": float(slope), "label": label,
                                    "status": int(metrics["status"][i]), "objective": float(objective[i]),
                                    **{k: float(metrics[k][i]) for k in REPORTED_METRICS if k in metrics}})
            if note is not None:
                ok = sum(int(metrics["status"][i]) == 0 for i, r in enumerate(rows) if r[0] == "draws")
                where = replay.scenario_label(scen.name, scen.variant, slope)
                note(f"[{runs.index((s, slope)) + 1}/{len(runs)}] {where}: {len(rows)} rollouts, {ok}/{spec.samples} "
                     "draws ok")
        name = scen.name + (f"/{scen.variant}" if scen.variant else "")
        compilations[name] = ev.compilations_of_executor(prog.key, cfg.backend, wide, executor)
    return _summarise(exp, spec, axes, parts, flat, layout, alpha, compilations, gains_path)


def _in_shape(p: pert.Perturbation, one: pert.PerturbationSpec, wide: pert.PerturbationSpec) -> pert.Perturbation:
    """A draw of the one-key spec ``one`` in the pytree shape of ``wide``'s draws: a flat heightfield where it
    has none, and its heights as fractions of ``wide``'s heightfield (the model's) where it has one."""
    if wide.terrain_on and p.terrain_heights.shape[-1] == 0:
        nrow, ncol = pert.hfield_shape()
        return p._replace(terrain_heights=np.zeros(nrow * ncol))
    if wide.terrain_on:
        return p._replace(terrain_heights=p.terrain_heights * (one.max_roughness_m / wide.max_roughness_m))
    return p


def _searched_delays(parts) -> np.ndarray:
    """The delays [steps] the delay part ran: 0 to its largest label."""
    return np.arange(max(r["label"] for r in parts["delay"]) + 1)


def _scenario_rows(scenarios, parts, alpha, robot=None) -> list[dict]:
    """Per scenario (an entry of ``scenarios``, the config's, at one slope): success rate over its draws with its
    95 % Wilson interval, CVaR (``alpha``) of x and z RMS over its draws, and its own delay margin [ms, in control
    periods of ``robot``] and gain margin (nominal robot)."""
    out = []
    keys = sorted({(r["scenario"], r["slope_deg"]) for r in parts["draws"]})
    delays = _searched_delays(parts)
    centre = int(np.argmin(np.abs(GAIN_FACTORS - 1.0)))
    for s, slope in keys:
        mine = lambda part: [r for r in parts[part] if r["scenario"] == s and r["slope_deg"] == slope]  # noqa: E731
        draws = mine("draws")
        ok = sum(r["status"] == 0 for r in draws)
        low, high = wilson_interval(ok, len(draws))
        delay_rows, gain_rows = mine("delay"), mine("gain")
        delay_ok = np.array([all(r["status"] == 0 for r in delay_rows if r["label"] == k) for k in delays])
        _, delay_high = _contiguous_ok(delays, delay_ok, 0)
        gain_low = gain_high = None
        if gain_rows:
            gain_ok = np.array([all(r["status"] == 0 for r in gain_rows if r["label"] == f) for f in GAIN_FACTORS])
            gain_low, gain_high = _contiguous_ok(GAIN_FACTORS, gain_ok, centre)
        scen = scenarios[s]
        out.append({"scenario": scen.name, "variant": scen.variant, "slope_deg": slope, "draws": len(draws),
                    "ok": int(ok), "success_rate": ok / max(len(draws), 1), "success_rate_low95": low,
                    "success_rate_high95": high,
                    "x_rmse_m_cvar": clean(risk.cvar([r.get("x_rmse_m", np.nan) for r in draws], alpha)),
                    "z_rmse_m_cvar": clean(risk.cvar([r.get("z_rmse_m", np.nan) for r in draws], alpha)),
                    "delay_margin_ms": None if delay_high is None else delay_ms(int(delay_high), robot),
                    "gain_margin_low": gain_low, "gain_margin_high": gain_high})
    return out


def _summarise(exp, spec, axes, parts, flat, layout, alpha, compilations, gains_path):
    cfg = exp.config
    draws = parts["draws"]
    ok = np.array([r["status"] == 0 for r in draws])
    metrics = {k: _stats([r.get(k, np.nan) for r in draws], alpha, k in SMALLER_IS_WORSE) for k in REPORTED_METRICS}
    delays = _searched_delays(parts)
    delay_ok = np.array([all(r["status"] == 0 for r in parts["delay"] if r["label"] == k) for k in delays])
    _, delay_high = _contiguous_ok(delays, delay_ok, 0)
    gain_ok = np.array([all(r["status"] == 0 for r in parts["gain"] if r["label"] == f) for f in GAIN_FACTORS])
    centre = int(np.argmin(np.abs(GAIN_FACTORS - 1.0)))
    gain_low, gain_high = _contiguous_ok(GAIN_FACTORS, gain_ok, centre) if parts["gain"] else (None, None)
    per_axis = {}
    for key, (value, _) in axes.items():
        mine = [r for r in parts["axis"] if r["label"][0] == key]
        per_axis[key] = {"value": value, "samples": len(mine),
                         "success_rate": float(np.mean([r["status"] == 0 for r in mine])),
                         "worst_status": obj.STATUSES[max(r["status"] for r in mine)],
                         "objective_mean": float(np.mean([r["objective"] for r in mine])),
                         "x_rmse_m_mean": float(np.nanmean([r.get("x_rmse_m", np.nan) for r in mine]))}
    analytic = None
    if cfg.controller == "tecvp":
        gains = layout.unflatten(np.asarray(flat, np.float64))
        mass = float(np.sum(ev.mj_model(None, exp.robot_value).body_mass))
        k, kd, kk = (float(np.asarray(x)[1]) for x in (gains.stance.K, gains.stance.Kd, gains.stance.Kk))
        analytic = {**{key: float(v) for key, v in stability.routh_margins(gains.stance, mass).items()},
                    "delay_margin_tripod_ms": 1e3 * stability.delay_margin_s(k, kd, kk, mass, stability.TRIPOD_LEGS),
                    "mass_kg": mass}
    nominal_status = [r["status"] for r in parts["delay"] if r["label"] == 0]
    return {
        "schema": SCHEMA,
        "gains_file": os.path.abspath(gains_path) if os.path.exists(gains_path) else gains_path,
        "config": cfg.name,
        "controller": cfg.controller,
        "backend": cfg.backend,
        "scenarios": [sc.model_dump() for sc in cfg.scenarios],
        "slopes_deg": cfg.slopes_deg,
        "perturbations": {"samples": spec.samples, "seed": spec.seed,
                          "ranges": {k: [r.low, r.high] for k, r in spec.ranges}},
        "samples": spec.samples,
        "success_rate": float(np.mean(ok)),
        "status_counts": {name: int(sum(r["status"] == i for r in draws)) for i, name in enumerate(obj.STATUSES)},
        "failing_draws": replay.failing_draws([{"scenario_index": r["scenario"], "scenario": cfg.scenarios[r["scenario"]].name,
                                                "variant": cfg.scenarios[r["scenario"]].variant, "slope_deg": r["slope_deg"],
                                                "draw": r["label"], "status": r["status"]} for r in draws]),
        "cvar_alpha": alpha,
        "per_scenario": _scenario_rows(cfg.scenarios, parts, alpha, exp.robot_value),
        "metrics": {k: {kk: clean(v) for kk, v in m.items()} for k, m in metrics.items()},
        "nominal_status": obj.STATUSES[max(nominal_status)],
        "control_period_ms": experiment.control_period_ms(exp.robot_value),
        "delay_margin_ms": None if delay_high is None else delay_ms(int(delay_high), exp.robot_value),
        "delay_scan": [{"delay_ms": delay_ms(int(k), exp.robot_value), "delay_steps": int(k), "ok": bool(delay_ok[k]),
                        "status": obj.STATUSES[max(r["status"] for r in parts["delay"] if r["label"] == k)],
                        "objective": float(np.mean([r["objective"] for r in parts["delay"] if r["label"] == k]))}
                       for k in delays],
        "gain_margin_low": gain_low,
        "gain_margin_high": gain_high,
        "gain_scan": [{"factor": float(f), "ok": bool(gain_ok[i]),
                       "status": obj.STATUSES[max(r["status"] for r in parts["gain"] if r["label"] == f)],
                       "objective": float(np.mean([r["objective"] for r in parts["gain"] if r["label"] == f]))}
                      for i, f in enumerate(GAIN_FACTORS)] if parts["gain"] else [],
        "per_axis": per_axis,
        "analytic": analytic,
        "rollouts": sum(len(v) for v in parts.values()),
        "compilations": compilations,
    }


def render(doc: dict) -> str:
    """report.md of a robustness document.

    Args:
      doc: a ``run`` document (with its ``provenance``, if any).

    Returns:
      The Markdown text.
    """
    def fmt(v, digits=4):
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return "-"
        return f"{v:.{digits}g}"

    spec = doc["perturbations"]
    searched = bool(doc["gain_scan"])  # the stance-gain factor scan ran (a TeCVP gain set)
    keys = ", ".join(f"{k} {lo:g}" + (f"-{hi:g}" if hi != lo else "") for k, (lo, hi) in spec["ranges"].items())
    scen = ", ".join(s["name"] + (f" ({s['variant']})" if s.get("variant") else "") for s in doc["scenarios"])
    lines = [f"# Robustness of `{os.path.basename(doc['gains_file'])}`", "",
             f"- robot `{doc.get('provenance', {}).get('robot', {}).get('name', paper_robot().name)}`, config `{doc['config']}`, backend `{doc['backend']}`, "
             f"scenarios: {scen}; {doc['rollouts']} "
             f"rollouts, compilations {doc['compilations']}",
             f"- perturbations: {doc['samples']} draws (seed {spec['seed']}): {keys}",
             f"- **success rate {fmt(doc['success_rate'], 3)}** ({doc['status_counts']}); nominal robot: "
             f"{doc['nominal_status']}",
             *failing_lines(doc),
             f"- **delay margin {delay_margin_text(doc['delay_margin_ms'])}** (every scenario ok up to this control "
             f"delay, searched {delay_search_text(doc)}, nominal robot)",
             f"- **gain margin {gain_margin_text(doc['gain_margin_low'], doc['gain_margin_high'], searched)}** on the "
             "stance gains K, Kd, Kk together (searched 0.1x-10x, nominal robot)"]
    if doc["analytic"]:
        a = doc["analytic"]
        lines.append(f"- analytic (docs/stability.md): Routh margin {fmt(a['routh_margin_tripod'], 3)} (tripod), "
                     f"{fmt(a['routh_margin_standing'], 3)} (standing); continuous-time delay margin of the tripod "
                     f"height loop {fmt(a['delay_margin_tripod_ms'], 3)} ms")
    per = doc.get("per_scenario", [])
    if len(per) > 1:
        lines += ["", "## Per scenario", "", f"Success rate over each scenario's draws with its 95 % Wilson interval; "
                  f"x / z: CVaR (worst {doc['cvar_alpha']:g}) of the x and z RMS over them; margins of that scenario "
                  "alone, nominal robot.", "",
                  "| scenario | ok / draws | success rate [95 %] | x RMS CVaR [mm] | z RMS CVaR [mm] | delay margin "
                  "| gain margin |", "|---|---|---|---|---|---|---|"]
        for p in per:
            margin = gain_margin_text(p["gain_margin_low"], p["gain_margin_high"], searched)
            mm = lambda v: None if v is None else 1e3 * v  # noqa: E731
            lines.append(f"| {scenario_name(p)} | {p['ok']} / {p['draws']} | {fmt(p['success_rate'], 3)} "
                         f"[{p['success_rate_low95']:.2f}-{p['success_rate_high95']:.2f}] | "
                         f"{fmt(mm(p['x_rmse_m_cvar']), 3)} | {fmt(mm(p['z_rmse_m_cvar']), 3)} | "
                         f"{delay_margin_text(p['delay_margin_ms'])} | {margin} |")
    lines += ["", f"## Metrics over the draws (CVaR: mean of the worst {doc['cvar_alpha']:g})", "",
              "| metric | mean | CVaR | worst |", "|---|---|---|---|"]
    for k, m in doc["metrics"].items():
        lines.append(f"| {k} | {fmt(m['mean'])} | {fmt(m['cvar'])} | {fmt(m['worst'])} |")
    if not doc["per_axis"]:
        return "\n".join(lines + ["", "One perturbation at a time: left out (`--axis-samples 0`).", "",
                                  "![delay, gain factor and per-key outcomes](robustness.png)", ""])
    lines += ["", "## One perturbation at a time, at the high end of its range (`@low`: at the low end)", "",
              "| key | value | success rate | worst status | mean objective | mean x RMS [m] |", "|---|---|---|---|---|---|"]
    for k, a in doc["per_axis"].items():
        value = ", ".join(f"{kk} {vv:g}" for kk, vv in a["value"].items()) if isinstance(a["value"], dict) else fmt(a["value"])
        lines.append(f"| {k} | {value} | {fmt(a['success_rate'], 3)} | {a['worst_status']} | "
                     f"{fmt(a['objective_mean'])} | {fmt(a['x_rmse_m_mean'])} |")
    lines += ["", "![delay, gain factor and per-key outcomes](robustness.png)", ""]
    return "\n".join(lines)


def delay_search_text(doc: dict) -> str:
    """``0-20 ms in steps of the 2 ms control period``: the delays a robustness document searched.

    Args:
      doc: a ``run`` document (one written before ``control_period_ms`` was recorded: its scan's ends alone).

    Returns:
      The text.
    """
    scan, period = doc["delay_scan"], doc.get("control_period_ms")
    return (f"{scan[0]['delay_ms']:g}-{scan[-1]['delay_ms']:g} ms"
            + (f" in steps of the {period:g} ms control period" if period is not None else ""))


def failing_lines(doc: dict) -> list[str]:
    """The report's line of failing draws (scenario, slope: draw index (status)) and the command that replays the first.

    The command runs from the report's folder (its robustness.json holds the draws' spec).

    Args:
      doc: a ``run`` document.

    Returns:
      One line, or two with a failing draw.
    """
    failing = doc["failing_draws"]
    lines = [f"- failing draws: {replay.failing_text(failing)}"]
    if failing:
        first = failing[0]
        command = replay.replay_command(first, doc["scenarios"][first["scenario_index"]], doc["backend"],
                                        "robustness.json", replay.gains_option(doc["gains_file"]), doc["controller"])
        lines.append(f"  (replay the first, plots and events: `{command}`)")
    return lines


def labels_of(paths: list[str]) -> list[str]:
    """A short, unique name per gains file: its stem, or its folder's name for a ``best_gains.json``.

    Args:
      paths: the gains files.

    Returns:
      One label per path, in order; a repeated name gets ``-2``, ``-3``, ...
    """
    out = []
    for path in paths:
        stem = os.path.splitext(os.path.basename(path))[0]
        label = os.path.basename(os.path.dirname(os.path.abspath(path))) if stem == "best_gains" else stem
        base, k = label, 2
        while label in out:
            label, k = f"{base}-{k}", k + 1
        out.append(label)
    return out


def comparison(docs: list[dict]) -> dict:
    """Several gain sets' robustness on the same draws, side by side.

    Args:
      docs: ``run`` documents with a ``label``, of the same config and draws.

    Returns:
      The comparison document (schema ``tecvp-robustness-comparison/1``): the first document's config, backend and
      draws, and one row per document.
    """
    rows = []
    for doc in docs:
        x = doc["metrics"]["x_rmse_m"]
        rows.append({"label": doc["label"], "gains_file": doc["gains_file"], "success_rate": doc["success_rate"],
                     "x_rmse_m_mean": x["mean"], "x_rmse_m_cvar": x["cvar"], "x_rmse_m_worst": x["worst"],
                     "z_rmse_m_cvar": doc["metrics"]["z_rmse_m"]["cvar"],
                     "objective_cvar": doc["metrics"]["objective"]["cvar"],
                     "delay_margin_ms": doc["delay_margin_ms"], "gain_margin_low": doc["gain_margin_low"],
                     "gain_margin_high": doc["gain_margin_high"], "nominal_status": doc["nominal_status"],
                     "routh_margin_tripod": (doc["analytic"] or {}).get("routh_margin_tripod"),
                     "failing_draws": doc["failing_draws"], "per_scenario": doc.get("per_scenario", [])})
    first = docs[0]
    return {"schema": "tecvp-robustness-comparison/1", "config": first["config"], "controller": first["controller"],
            "backend": first["backend"], "samples": first["samples"], "perturbations": first["perturbations"], "cvar_alpha": first["cvar_alpha"],
            "rows": rows}


def render_comparison(table: dict) -> str:
    """comparison.md of a comparison document.

    Args:
      table: a ``comparison`` document.

    Returns:
      The Markdown text.
    """
    def fmt(v, digits=4):
        return "-" if v is None else f"{v:.{digits}g}"

    spec = table["perturbations"]
    lines = [f"# Robustness side by side (`{table['config']}`, {table['backend']})", "",
             f"Every gain set on the same {table['samples']} draws (seed {spec['seed']}) of: "
             + ", ".join(f"{k} {lo:g}" + (f"-{hi:g}" if hi != lo else "") for k, (lo, hi) in spec["ranges"].items())
             + f". CVaR: the mean of the worst {table['cvar_alpha']:g} of the draws. Margins on the nominal robot.", "",
             "| gains | success rate | x RMS mean [mm] | x RMS CVaR [mm] | z RMS CVaR [mm] | objective CVaR | "
             "delay margin | gain margin | Routh margin (tripod) | nominal |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in table["rows"]:
        mm = lambda v: None if v is None else 1e3 * v  # noqa: E731
        margin = gain_margin_text(r["gain_margin_low"], r["gain_margin_high"], table["controller"] == "tecvp")
        lines.append(f"| {r['label']} | {fmt(r['success_rate'], 3)} | {fmt(mm(r['x_rmse_m_mean']))} | "
                     f"{fmt(mm(r['x_rmse_m_cvar']))} | {fmt(mm(r['z_rmse_m_cvar']))} | {fmt(r['objective_cvar'])} | "
                     f"{delay_margin_text(r['delay_margin_ms'])} | {margin} | {fmt(r['routh_margin_tripod'], 3)} | "
                     f"{r['nominal_status']} |")
    lines += _scenario_comparison_lines(table, fmt)
    lines += ["", "Failing draws (scenario, slope: draw index (status); replay one with `tecvp simulate ... "
              "--perturbations LABEL/robustness.json --draw N`):", ""]
    lines += [f"- {r['label']}: {replay.failing_text(r['failing_draws'])}" for r in table["rows"]]
    return "\n".join(lines) + "\n"


def scenario_name(row: dict) -> str:
    """A scenario row's label: ``wheeled_slope/all 8 deg``, ``tripod``.

    Args:
      row: a ``per_scenario`` row (scenario, variant, slope_deg).

    Returns:
      The label (``replay.scenario_label``).
    """
    return replay.scenario_label(row["scenario"], row.get("variant"), row["slope_deg"])


def _scenario_comparison_lines(table: dict, fmt) -> list[str]:
    """Per scenario, one row, each gain set's success rate [95 % Wilson interval], CVaR of x / z RMS and
    delay margin side by side (only when some gain set has more than one scenario)."""
    rows = table["rows"]
    if not rows or max(len(r["per_scenario"]) for r in rows) < 2:
        return []
    alpha = table["cvar_alpha"]
    lines = ["", "## Per scenario", "",
             f"Success rate over each scenario's {table['samples']} draws with its 95 % Wilson interval; x / z: the "
             f"CVaR (worst {alpha:g}) of the x and z RMS over those draws [mm]; delay: the delay margin of that "
             "scenario alone, on the nominal robot.", "",
             "| scenario | " + " | ".join(f"{r['label']}: ok [95 %] | x / z CVaR [mm] | delay margin" for r in rows) + " |",
             "|---|" + "---|---|---|" * len(rows)]
    names = [scenario_name(p) for p in rows[0]["per_scenario"]]
    for k, name in enumerate(names):
        cells = [name]
        for r in rows:
            p = r["per_scenario"][k] if k < len(r["per_scenario"]) else None
            if p is None:
                cells += ["-", "-", "-"]
                continue
            mm = lambda v: None if v is None else 1e3 * v  # noqa: E731
            cells += [f"{fmt(p['success_rate'], 3)} [{p['success_rate_low95']:.2f}-{p['success_rate_high95']:.2f}]",
                      f"{fmt(mm(p['x_rmse_m_cvar']), 3)} / {fmt(mm(p['z_rmse_m_cvar']), 3)}",
                      delay_margin_text(p["delay_margin_ms"])]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def run_gains_files(files: list[tuple], labels: list[str], exp: Experiment, sha: str, argv=None,
                    axis_samples: int = AXIS_SAMPLES, executor=None, note=None) -> list[dict]:
    """``run`` on every (path, gains) of ``files``: the documents, each with its ``label`` and a provenance block.

    The provenance holds the config's sha256 and seed, and the gains file's sha256 or, for a named set, its
    values'.

    Args:
      files: (path or name, gains) pairs.
      labels: one label per pair (``labels_of``).
      exp: the run's experiment.
      sha: the config's sha256.
      argv: the command line, for the provenance.
      axis_samples: draws per key of the one-at-a-time part.
      executor: where the chunks run (``executor.make``; default: a ``LocalExecutor``, this process); the caller
        closes it.
      note: ``note(text)`` progress callback (``run``'s lines, each led by the file's label), or None.

    Returns:
      The documents, in the order of ``files``.
    """
    cfg = exp.config
    docs = []
    for (path, gains), label in zip(files, labels):
        doc = run(path, exp, gains, axis_samples, executor,
                  None if note is None else (lambda text, label=label: note(f"{label} {text}")))
        doc["label"] = label
        doc["provenance"] = provenance.record(sha, exp.perturbation_spec.seed, backend=cfg.backend, argv=argv,
                                              executor=executor_lib.record(executor), robot=exp.robot_value)
        doc["provenance"]["gains_sha256"] = (provenance.file_digest(path) if os.path.exists(path) else
                                             provenance.digest(gains_to_dict(gains)))
        docs.append(doc)
    return docs


def write_outputs(folder: str, docs: list[dict], paths: list[str]) -> None:
    """Write the documents' files into ``folder``, each folder with its provenance record.

    Per document: robustness.json, report.md, report.html and robustness.png, in ``folder`` itself for one document
    and in a sub-folder named by its label for several; with several, comparison.json, comparison.md and
    report.html beside them.

    Args:
      folder: the output folder.
      docs: ``run_gains_files`` documents.
      paths: their gains files, in the same order.
    """
    for doc, path in zip(docs, paths):
        sub = folder if len(docs) == 1 else os.path.join(folder, doc["label"])
        os.makedirs(sub, exist_ok=True)
        write_json(os.path.join(sub, "robustness.json"), doc)
        plot = robustness_plots.plot_robustness(doc, sub)
        with open(os.path.join(sub, "report.md"), "w", encoding="utf-8") as handle:
            handle.write(render(doc))
        provenance.write_folder_record(sub, doc["provenance"], ["robustness.json", "report.md", plot,
                                                                html_reports.REPORT],
                                       gains_file=os.path.abspath(path))
        html_reports.write(sub, "robustness")
    if len(docs) > 1:
        table = comparison(docs)
        write_json(os.path.join(folder, "comparison.json"), table)
        with open(os.path.join(folder, "comparison.md"), "w", encoding="utf-8") as handle:
            handle.write(render_comparison(table))
        provenance.write_folder_record(folder, docs[0]["provenance"], ["comparison.json", "comparison.md",
                                                                       html_reports.REPORT],
                                       gains_files=[os.path.abspath(p) for p in paths])
        html_reports.write(folder, "comparison")
