"""The ``tecvp`` command. Subcommands: ``simulate``, ``sweep``, ``tune``, ``compare``, ``robustness``, ``bench``,
``schema``, ``robot``, ``record``, ``identify``.

Bad input gets one line naming the field and what is allowed, exit status 2, and nothing written.
Outputs are written to a temporary folder beside the destination and renamed into place at the end
(``store.outputs.atomic_folder``), which replaces only a folder this package wrote; what a command writes is built
by the job modules (``tuning``, ``report``, ``identify``).

Each ``cmd_*`` imports its job's modules when it runs (the one place in the package that imports inside
functions as a rule): a command loads only what it uses, so ``tecvp schema``, ``robot`` and ``export`` never load
MJX, bokeh or the tuners, and a refused option costs no more than the parser.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import json
import os
import signal
import sys

from tecvp_jax import __version__, _xla
from tecvp_jax._errors import TecvpError
from tecvp_jax._files import DISK_FULL, os_error_text
from tecvp_jax.identify.settings import Settings
from tecvp_jax.sim import perturbation_keys
from tecvp_jax.store import gains_export

GAINS = gains_export.GAINS_SCHEMA

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # Ctrl-C or SIGTERM (128 + SIGINT, as shells report it)


class InputError(TecvpError):
    """A refusal of a command-line option (its message names the option): one line, exit status 2."""


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default: argparse's "(default: X)" unless the help text already says what the
    default is (or the option is a plain flag)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default in (None, False, argparse.SUPPRESS) or action.nargs == 0:
            return text
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        self.exit(EXIT_BAD_INPUT, f"tecvp: error: {message}\n")


def _build_parser():
    from tecvp_jax.control import gains
    from tecvp_jax.model import terrain
    from tecvp_jax.sim import scenarios

    parser = _Parser(prog="tecvp", description="Batch simulator for tuning TeCVP gains (Sun et al., Sensors 2023).",
                     formatter_class=_HelpFormatter)
    parser.add_argument("--version", action="version", version=f"tecvp-jax {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sim = sub.add_parser("simulate", help="run one closed-loop scenario, write metrics.json and plots",
                         formatter_class=_HelpFormatter)
    sim.add_argument("scenario", choices=scenarios.SCENARIOS, help="which of the paper's simulations (Section 5)")
    sim.add_argument("--controller", choices=scenarios.CONTROLLERS, default="tecvp", help="stance controller")
    sim.add_argument("--gains", metavar="FILE.json", default=None,
                     help=f"gains file (schema {GAINS}); default: the named --gain-set")
    sim.add_argument("--gain-set", default=None,
                     help=f"named gain set: TeCVP {sorted(gains.TECVP_GAIN_SETS)} (default "
                          f"{gains.DEFAULT_TECVP_GAINS}), VMC {sorted(gains.VMC_GAIN_SETS)}")
    tripod, wheeled = scenarios.default_config("tripod"), scenarios.default_config("wheeled_slope")
    sim.add_argument("--slope-deg", type=float, default=wheeled.slope_deg,
                     help=f"slope of wheeled_slope's ramp, 0-{terrain.MAX_SLOPE_DEG:g} degrees")
    sim.add_argument("--variant", choices=scenarios.WHEELED_VARIANTS, default=wheeled.variant,
                     help="wheeled_slope terrain")
    sim.add_argument("--periods", type=int, default=tripod.periods, help="tripod gait periods (2 s each)")
    sim.add_argument("--duration-s", type=float, default=None,
                     help="cut the horizon short [s], as a config scenario's duration_s does (default: the whole "
                          "plan)")
    sim.add_argument("--perturbations", metavar="FILE.yaml", default=None,
                     help="replay draw --draw of this file's perturbations: a config, a file with only a "
                          "perturbations section, or a perturbed run's summary.json / robustness.json "
                          "(default: the ideal robot)")
    sim.add_argument("--draw", type=int, default=None,
                     help="which draw of --perturbations to replay, 0 to samples - 1 (results.csv's draw column); no "
                          "default: --perturbations needs it")
    sim.add_argument("--perturb", metavar="KEY=VALUE,...", default=None,
                     help="one draw by hand: each perturbations key (push.force_n, push.duration_s, push.time_s for "
                          "the push) at that value (default: none)")
    sim.add_argument("--seed", type=int, default=None,
                     help="with --perturb: the seed of what the values leave random (push direction, noise, payload "
                          "direction, terrain phases); the draw is draw 0 of a spec with this seed (default 0)")
    sim.add_argument("--record-every", type=int, default=10, help="trajectory decimation for plots [steps]")
    sim.add_argument("--out", default="out/simulate", help="output folder")
    _overwrite_option(sim)
    sim.add_argument("--video", metavar="FILE.gif|FILE.mp4", default=None,
                     help="also render the rollout offscreen to this file (MuJoCo's renderer, the side camera; "
                          "MUJOCO_GL=egl unless set; .mp4 needs the [video] extra) (default: no video)")
    sim.add_argument("--video-fps", type=float, default=25.0, help="frames per second of the video (real time)")
    _backend_option(sim, "mjx")
    _robot_options(sim)

    sw = sub.add_parser("sweep", help="evaluate sampled gain sets on scenarios x slopes, rank, export the best",
                        formatter_class=_HelpFormatter)
    sw.add_argument("config", nargs="?", default=None, metavar="CONFIG.yaml",
                    help="experiment config (default: the embedded defaults.default_sweep_config(), a 5 x 5 grid "
                         "over stance K and Kk on one tripod period under 4 perturbation draws)")
    sw.add_argument("--out", default=None, help="output folder (default: the config's output)")
    _overwrite_option(sw)
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.add_argument("--resume", action="store_true",
                    help="finish an interrupted sweep: read back the chunks saved in OUT.partial/ and run only the "
                         "rest (the results equal an uninterrupted run's)")
    _backend_option(sw)
    _executor_options(sw)
    _robot_options(sw)

    tu = sub.add_parser("tune", help="robust gains for a robot (the mission recipe), or a config's tune; "
                                     "checkpointed", formatter_class=_HelpFormatter)
    tu.add_argument("config", metavar="CONFIG.yaml", nargs="?", default=None,
                    help="experiment config with a tune section (`extends: mission` changes the recipe); default: "
                         "the mission recipe (configs/mission.yaml) for --robot")
    tu.add_argument("--out", default=None, help="output folder (default: the config's output)")
    _overwrite_option(tu)
    tu.add_argument("--resume", action="store_true", help="continue from the folder's last checkpoint")
    tu.add_argument("--quiet", action="store_true", help="no progress lines")
    _backend_option(tu)
    _executor_options(tu)
    _robot_options(tu)

    cp = sub.add_parser("compare", help="a gains file beside the paper's Table 3, both re-simulated",
                        formatter_class=_HelpFormatter)
    cp.add_argument("gains_file", metavar="FILE.json", help=f"gains file (schema {GAINS}), e.g. best_gains.json")
    cp.add_argument("--markdown", action="store_true", help="print Markdown tables instead of plain text")
    cp.add_argument("--slopes-deg", default=None,
                    help="comma-separated slopes to re-simulate on (default: the file's slopes_deg and "
                         "held_out_slopes_deg)")
    cp.add_argument("--reference", default="table3", help="named gain set to compare against")
    cp.add_argument("--out", default=None,
                    help="also write the comparison (compare.json, compare.md) here (default: print it only)")
    _overwrite_option(cp)
    cp.add_argument("--batch-size", type=int, default=None,
                    help="rollouts per compiled batch (default: the file's batch_size, at most one group's rollouts)")
    cp.add_argument("--perturbations", metavar="FILE.yaml", default=None,
                    help="re-simulate both gain sets under the same perturbation draws: a YAML with a "
                         "perturbations section (and optionally objective.aggregate), as in a config "
                         "(default: the draws the file records, as a perturbed run's best_gains.json does; the "
                         "ideal robot for a file without them)")
    _backend_option(cp, None, "the backend recorded in the file (mjx for files without one)")
    _executor_options(cp, "local")
    _robot_options(cp)

    ro = sub.add_parser("robustness", help="success rate, delay and gain margins of a gains file under "
                        "perturbations; robustness.json, report.md and a plot", formatter_class=_HelpFormatter)
    ro.add_argument("gains_files", metavar="GAINS.json", nargs="+",
                    help=f"gains file(s) (schema {GAINS}) or named gain sets (tuned, table3); with several, "
                         "each gets a sub-folder of --out and comparison.md / comparison.json set them side by side "
                         "on the same draws")
    ro.add_argument("--config", metavar="FILE.yaml", default=None,
                    help="scenarios, perturbations, objective and batch size (default: one tripod period under a "
                         "realistic set, tuning/defaults.py default_robustness_config)")
    ro.add_argument("--samples", type=int, default=None,
                    help="random draws per scenario and slope (default: the config's perturbations.samples)")
    ro.add_argument("--axis-samples", type=int, default=None,
                    help="draws of each perturbation key alone at its range's end (default 8; 0 leaves the per-axis "
                         "part out)")
    ro.add_argument("--out", default="out/robustness", help="output folder")
    _overwrite_option(ro)
    ro.add_argument("--json", metavar="FILE", default=None,
                    help="also write robustness.json to this file (default: only into --out)")
    ro.add_argument("--quiet", action="store_true", help="no progress lines")
    _backend_option(ro, None, "the config's backend (mujoco for the default config)")
    _executor_options(ro)
    _robot_options(ro)

    sc = sub.add_parser("schema", help="print the JSON Schema of a config file (editors: yaml-language-server)",
                        formatter_class=_HelpFormatter)
    sc.add_argument("--robot", action="store_true",
                    help="the schema of a robot file (schema: tecvp-robot/1) instead of a config's")

    rb = sub.add_parser("robot", help="check a robot file (schema: tecvp-robot/1): mass, standing heights, reach and "
                        "joint-limit margins, tripod torques, Routh margin of tuned; optionally write its MJCF",
                        formatter_class=_HelpFormatter)
    rb.add_argument("robot_file", metavar="FILE.yaml", help="robot file, e.g. configs/robots/paper_hexapod.yaml")
    rb.add_argument("--mjcf", metavar="OUT.xml", default=None,
                    help="also write the robot's MJCF (every number exact) to this file (default: write nothing)")
    _overwrite_option(rb)

    ex = sub.add_parser("export", help="hand a gains file to the robot: a ROS 2 parameter file (every gain with its "
                        "unit in its name, the robot and the run's provenance), or the plain JSON / YAML gains file",
                        formatter_class=_HelpFormatter)
    ex.add_argument("gains", metavar="GAINS.json", help="a gains file: a run's best_gains.json, or a file this "
                                                        "command wrote (any of its formats)")
    ex.add_argument("--format", choices=gains_export.FORMATS, default="ros2",
                    help="ros2: NODE: ros__parameters: ... (ros2 run ... --params-file); json, yaml: the plain gains "
                         f"file ({GAINS}: the gains, the robot, the provenance) (default: ros2)")
    ex.add_argument("--node", default=gains_export.DEFAULT_NODE,
                    help="--format ros2: the node the parameters are for: a ROS 2 node name, /ns/name, /** (every "
                         "node) or /**/name (default: tecvp_controller)")
    ex.add_argument("--out", required=True, metavar="FILE", help="the file to write, refused if it exists "
                                                                 "unless --overwrite (no default: required)")
    _overwrite_option(ex)

    rp = sub.add_parser("report", help="(re)build report.html of a finished run's folder: a sweep, tune, robustness "
                        "run, comparison or identification (and compare.html of compare --out); one offline page",
                        formatter_class=_HelpFormatter)
    rp.add_argument("folder", metavar="DIR", help="the run's folder (--out of the command that wrote it); a "
                                                  "report.html there is replaced only if tecvp wrote it (no default)")

    _identify_parsers(sub, scenarios)

    be = sub.add_parser("bench", help="speed of MJX, the mujoco backend and a NumPy peer, side by side; "
                        "controller cost and operation counts against the paper",
                        formatter_class=_HelpFormatter)
    be.add_argument("--quick", action="store_true",
                    help="smaller batches and shorter horizons (about 2 min instead of about 8 on 2 cores)")
    be.add_argument("--json", metavar="FILE", default=None,
                    help="also write every measurement to this JSON file (default: print the table only)")
    _overwrite_option(be)
    return parser


def _identify_parsers(sub, scenarios):
    """``record`` and ``identify`` (issue 21; the jobs: ``tecvp_jax/identify/commands.py``)."""
    rc = sub.add_parser("record", help="write a log of a simulated robot variant (sensor noise included)",
                        formatter_class=_HelpFormatter)
    rc.add_argument("scenario", choices=scenarios.SCENARIOS)
    rc.add_argument("--gains", default="tuned", help=f"gains file ({GAINS}) or a named gain set")
    rc.add_argument("--perturb", metavar="KEY=VALUE,...", default=None,
                    help="the hidden robot: perturbation keys at one value each, as tecvp simulate --perturb "
                         "(default: the ideal robot, no noise)")
    rc.add_argument("--robot", metavar="FILE", default=None,
                    help="robot file (schema tecvp-robot/1; default: the built-in robot)")
    rc.add_argument("--duration", type=float, default=None, help="seconds to record (default: the whole scenario)")
    rc.add_argument("--seed", type=int, default=0, help="seeds the noise stream and what the values leave random (default 0)")
    rc.add_argument("--variant", choices=scenarios.WHEELED_VARIANTS, default=None, help="wheeled_slope only (default: the scenario's)")
    rc.add_argument("--slope-deg", type=float, default=None, help="wheeled_slope only (default: the scenario's)")
    rc.add_argument("--periods", type=int, default=None, help="tripod only (default: the scenario's)")
    rc.add_argument("--no-torso", action="store_true",
                    help="leave out the torso position and velocity columns (a robot without motion capture)")
    rc.add_argument("--out", required=True, metavar="LOG.npz|LOG.csv", help="the log to write (required: no default)")
    _overwrite_option(rc)
    idf = sub.add_parser("identify", help="fit perturbation keys to robot logs (mujoco.sysid); write "
                                          "identified.json and perturbations.yaml", formatter_class=_HelpFormatter)
    idf.add_argument("logs", nargs="+", metavar="LOG", help=".npz, .csv or a ROS 2 bag (folder, .mcap, .db3)")
    idf.add_argument("--params", required=True, metavar="KEY[,KEY...]", help="keys to fit, docs/identify.md (required: no default)")
    idf.add_argument("--robot", metavar="FILE", default=None,
                     help="robot file (schema tecvp-robot/1; default: the built-in robot)")
    idf.add_argument("--any-robot", action="store_true",
                     help="fit logs recorded on another robot than --robot's (default: refuse them)")
    idf.add_argument("--out", required=True, metavar="DIR", help="output folder (required: no default)")
    _overwrite_option(idf)
    idf.add_argument("--widen", type=float, default=perturbation_keys.IDENTIFIED_WIDEN,
                     help="perturbations.yaml: value +- widen x half-width of the 95 %% interval")
    idf.add_argument("--per-leg", action="store_true", help="one thigh and one shank error per leg")
    idf.add_argument("--topics", metavar="ROLE=TOPIC,...|FILE.yaml", default=None,
                     help="a bag's topic mapping: joint_states, command, imu, pose (default: /joint_states, "
                          "/joint_commands, /imu, /pose)")
    fit = Settings._field_defaults
    idf.add_argument("--window-s", type=float, default=fit["window_s"], help="length of each replayed window [s]")
    idf.add_argument("--coarse-window-s", type=float, default=fit["coarse_window_s"],
                     help="with a longer --window-s: a first fit on windows this long [s] (0: none)")
    idf.add_argument("--residual-every", type=int, default=fit["residual_every"],
                     help="compare every k-th step of a window")
    idf.add_argument("--stride-s", type=float, default=fit["stride_s"], help="one window every this many seconds")
    idf.add_argument("--max-latency-steps", type=int, default=fit["max_latency_steps"],
                     help="latencies profiled: 0 to this [1 ms steps]")
    idf.add_argument("--max-iters", type=int, default=fit["max_iters"], help="optimizer iterations per fit")
    idf.add_argument("--samples", type=int, default=perturbation_keys.IDENTIFIED_SAMPLES,
                     help="perturbations.yaml's samples")
    idf.add_argument("--seed", type=int, default=0, help="perturbations.yaml's seed (default 0)")
    idf.add_argument("--quiet", action="store_true", help="no progress lines")


def _identify_command(name, args, argv) -> int:
    from tecvp_jax.identify import commands

    return (commands.cmd_record if name == "record" else commands.cmd_identify)(args, argv)


def _overwrite_option(parser):
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the outputs of an earlier run: only files tecvp wrote, unchanged since "
                             "(store/outputs.py); without it an existing output is refused")


def _check_out_folder(out, args, inputs=(), mode="replace", flag="--out", writes=()):
    """Refuse, before any work, an output folder that would cost the user a file (``store.outputs``)."""
    from tecvp_jax.store import outputs

    outputs.check_folder(out, flag=flag, inputs=inputs, overwrite=args.overwrite, mode=mode, writes=writes)


def _backend_option(parser, default=None, default_text="the config's backend (mjx unless it says otherwise)"):
    from tecvp_jax.tuning.config import BACKENDS

    parser.add_argument("--backend", choices=BACKENDS, default=default,
                        help="physics engine: mjx (JAX; differentiable) or mujoco (C MuJoCo, one thread per core, "
                             "the same JAX controller)" + ("" if default else f"; default: {default_text}"))


def _executor_options(parser, default_text="the config's executor (local unless it says otherwise)"):
    parser.add_argument("--executor", choices=("local", "ray"), default=None,
                        help="where chunks of rollouts run: local (this process) or ray (worker actors on a Ray "
                             f"cluster, the extra [ray]; docs/cluster.md); default: {default_text}")
    parser.add_argument("--ray-address", metavar="HOST:PORT", default=None,
                        help="the Ray cluster's head (ray start --head --port PORT); default: the config's "
                             "ray.address, else a local Ray instance started for this run")


def _robot_options(parser):
    parser.add_argument("--robot", metavar="FILE.yaml", default=None,
                        help="robot file (schema tecvp-robot/1, docs/robot.md); wins over a config's robot: (default: "
                             "the config's, else the paper's robot, configs/robots/paper_hexapod.yaml)")
    parser.add_argument("--any-robot", action="store_true",
                        help="accept gains files tuned for another robot than the one simulated (default: refuse them)")


SCENARIO_FIELDS = ("scenario", "controller", "variant", "slope_deg", "periods", "duration_s")  # make_scenario's


def _option_error(error: Exception) -> str:
    """A scenario's refusal ``field: why`` as the option's (``--slope-deg: why``); any other text as it is, in
    one line (the error path cannot itself fail)."""
    text = " ".join(str(error).split()) or type(error).__name__
    field, sep, message = text.partition(":")
    if sep and field in SCENARIO_FIELDS:
        return f"--{field.replace('_', '-')}:{message}"
    return text


def _naming(path: str, error: Exception) -> str:
    """``error``'s line, led by ``path`` unless it already names it (the reader's refusals of the file itself do)."""
    text = str(error)
    return text if text.startswith(path) else f"{path}: {text}"


def _load_robot(args):
    """The ``Robot`` of ``--robot`` (None: the paper's); a refused file is one line (``robot.robot_option``)."""
    from tecvp_jax.model import robot

    return robot.robot_option(args.robot)


def _check_executor(args, cfg=None) -> dict:
    """The executor the command line and config ask for, checked before any work (Ray installed, a
    well-formed address): ``{kind, address, address_field, cpus_per_worker, max_chunk_retries}``, where
    ``address_field`` names where the address came from, for error lines."""
    from tecvp_jax.tuning import executor as executor_lib
    from tecvp_jax.tuning.config import ConfigError, check_ray_address

    ray_cfg = None if cfg is None else cfg.ray
    kind = args.executor or (None if cfg is None else cfg.executor) or "local"
    if args.ray_address is not None:
        if kind != "ray":
            raise InputError("--ray-address: applies to --executor ray only (the executor is local)")
        try:
            check_ray_address(args.ray_address)
        except (ConfigError, ValueError) as error:
            raise InputError(f"--ray-address: {str(error).split(': ', 1)[-1]}") from None
    executor_lib.check_available(kind)
    return {"kind": kind, "address": args.ray_address or (ray_cfg.address if ray_cfg else None),
            "address_field": "--ray-address" if args.ray_address else "ray.address",
            "cpus_per_worker": ray_cfg.cpus_per_worker if ray_cfg else 1,
            "max_chunk_retries": ray_cfg.max_chunk_retries if ray_cfg else 3}


def _open_executor(choice: dict):
    """The executor of ``_check_executor``'s choice, started (a Ray connection): a context that yields it and
    closes it when the block ends."""
    from tecvp_jax.tuning import executor as executor_lib

    return contextlib.closing(executor_lib.make(choice["kind"], choice["address"], choice["cpus_per_worker"],
                                                choice["max_chunk_retries"], choice["address_field"]))


def _resolve_gains(args, robot=None):
    from tecvp_jax.control import gains as gains_lib
    from tecvp_jax.store.gains_io import GainsFileError, load_gains

    if args.gains is not None and args.gain_set is not None:
        raise InputError("--gains and --gain-set: give one of them, not both")
    if args.gains is not None and not os.path.lexists(args.gains):  # a named gain set given as a file?
        for controller, sets in (("tecvp", gains_lib.TECVP_GAIN_SETS), ("vmc", gains_lib.VMC_GAIN_SETS)):
            if args.gains in sets:
                other = "" if controller == args.controller else f" --controller {controller}"
                raise InputError(f"--gains: {args.gains} is not a file; did you mean --gain-set {args.gains}{other}?")
    if args.gains is not None:
        try:
            return (load_gains(args.gains, args.controller, robot=robot, any_robot=args.any_robot),
                    os.path.abspath(args.gains))
        except GainsFileError as error:
            raise InputError(f"--gains {error}") from None
    try:
        return gains_lib.named_gain_set(args.controller, args.gain_set, robot)
    except ValueError as error:
        raise InputError(f"--gain-set: {error}") from None


# the options of `simulate` that only some scenarios read: (option, the scenarios it applies to)
SCENARIO_OPTIONS = {"variant": ("wheeled_slope",), "slope_deg": ("wheeled_slope",), "periods": ("tripod",)}


def simulate_inputs(args, gains: dict, perturbations: dict | None = None) -> dict:
    """The resolved inputs of `simulate` as metrics.json records them: only the options that apply to the
    scenario (a tripod has no slope, a switching run neither slope nor periods), the horizon if cut short,
    and the perturbation draw if any (``_resolve_perturbations``)."""
    inputs = {"scenario": args.scenario, "controller": args.controller}
    if getattr(args, "robot", None) is not None:
        inputs["robot"] = os.path.abspath(args.robot)
    inputs.update({key: getattr(args, key) for key, scenarios in SCENARIO_OPTIONS.items()
                   if args.scenario in scenarios})
    if getattr(args, "duration_s", None) is not None:
        inputs["duration_s"] = args.duration_s
    inputs.update({"record_every": args.record_every, "gains": gains})
    return {**inputs, "perturbations": perturbations} if perturbations is not None else inputs


def _resolve_perturbations(args, robot=None):
    """(spec, draw index, description for metrics.json) of `simulate`'s --perturbations/--draw or
    --perturb/--seed; (None, None, None) for the ideal robot. Checked before anything runs."""
    from tecvp_jax.tuning import replay
    from tecvp_jax.tuning.scoring import perturbation_summary

    if args.perturbations is not None and args.perturb is not None:
        raise InputError("--perturb: give --perturbations FILE --draw N (a run's draw) or --perturb KEY=VALUE,... "
                         "(one by hand), not both")
    if args.draw is not None and args.perturbations is None:
        raise InputError("--draw: needs --perturbations FILE (the file whose draws it indexes)")
    if args.seed is not None and args.perturb is None:
        raise InputError("--seed: applies to --perturb only (a --perturbations file has its own seed)")
    if args.perturbations is not None:
        spec = replay.read_perturbations(args.perturbations, robot)
        if args.draw is None:
            raise InputError(f"--perturbations: give --draw N, the draw to replay (0-{spec.samples - 1})")
        if not 0 <= args.draw < spec.samples:
            raise InputError(f"--draw: must be in [0, {spec.samples}) (the file's perturbations.samples), "
                             f"got {args.draw}")
        source = {"file": os.path.abspath(args.perturbations)}
        draw = args.draw
    elif args.perturb is not None:
        spec = replay.perturb_spec(args.perturb, 0 if args.seed is None else args.seed)
        source = {"perturb": args.perturb}
        draw = 0
    else:
        return None, None, None
    return spec, draw, {**source, "draw": draw, **perturbation_summary(spec)}


def cmd_simulate(args, argv) -> int:
    from tecvp_jax.model import robot
    from tecvp_jax.sim import scenarios
    from tecvp_jax.sim import simulate as sim_lib

    refusal = scenarios.periods_refusal(args.periods)  # the horizon's bound (MAX_HORIZON_S), before any work
    if refusal is not None:
        raise InputError(f"--periods: {refusal}")
    if args.record_every < 1:
        raise InputError(f"--record-every: {args.record_every} must be a positive integer")
    if not 0 < args.video_fps <= 1000:  # also refuses NaN
        raise InputError(f"--video-fps: must be in (0, 1000], got {args.video_fps}")
    from tecvp_jax.report import video

    if args.video is not None:
        video.check_path(args.video)
    _check_out_folder(args.out, args, [args.gains, args.perturbations, args.robot])
    if args.video is not None:
        _check_output_file("--video", args.video, args, [args.gains, args.perturbations, args.robot])
    robot_value = _load_robot(args)
    gains, gains_source = _resolve_gains(args, robot_value)
    spec, draw_index, perturbed = _resolve_perturbations(args, robot_value)
    model = sim_lib.replay_model(spec, robot_value)
    try:
        scenario = scenarios.make_scenario(args.scenario, args.controller, variant=args.variant,
                                           slope_deg=args.slope_deg, periods=args.periods, mj_model=model,
                                           duration_s=args.duration_s, robot=robot_value)
    except ValueError as error:  # "field: message" -> "--field: message"
        raise InputError(_option_error(error)) from None
    from tecvp_jax.sim import plan_checks

    refusal = plan_checks.scenario_check(args.scenario, robot_value, args.variant, args.slope_deg, args.periods,
                                         scenario.setup.params).refusal
    if refusal is not None:
        raise InputError(f"{'--robot ' + args.robot if args.robot else 'the paper robot'}: {refusal}")
    steps = int(round(scenario.duration_s / robot.resolve(robot_value).control_dt_s))
    if steps % args.record_every:
        raise InputError(f"--record-every: {args.record_every} must divide the {steps} control steps")
    result = sim_lib.simulate(scenario, gains, record_every=args.record_every, mj_model=model, backend=args.backend,
                              perturbations=spec, draw_index=draw_index or 0)
    from tecvp_jax.store import provenance
    from tecvp_jax.store.gains_io import gains_to_dict
    from tecvp_jax.tuning import replay

    # simulate reads no config file: its "config" is the resolved inputs, gain values included
    inputs = simulate_inputs(args, gains_to_dict(gains), perturbed)
    prov = provenance.record(provenance.digest(inputs), None if spec is None else spec.seed, backend=args.backend,
                             argv=argv, robot=robot_value)
    from tecvp_jax.report import simulation
    from tecvp_jax.store.outputs import atomic_folder, output_file

    metrics = simulation.metrics_document(
        result, args.scenario, args.controller, {key: inputs[key] for key in SCENARIO_OPTIONS if key in inputs},
        gains_source, args.backend, scenario.duration_s, prov, inputs, __version__,
        perturbed if spec is not None else None, replay.draw_values(spec, result.draw, draw_index) if spec is not None else None)
    title = f"{args.scenario} ({args.controller})" + ("" if spec is None else
                                                      f", draw {draw_index}" if args.perturbations else
                                                      ", --perturb draw")

    with atomic_folder(args.out) as tmp:
        if args.video is not None:
            # a video named inside --out is written into the new folder, so that publishing it keeps the video
            inside = os.path.realpath(os.path.dirname(os.path.abspath(args.video))) == os.path.realpath(args.out)
            # outside it, a single file of its own, recorded as tecvp's (store/outputs.py)
            place = (contextlib.nullcontext(os.path.join(tmp, os.path.basename(args.video))) if inside else
                     output_file(args.video, suffix=os.path.splitext(args.video)[1].lower()))
            with place as target:
                metrics["video"] = video.record_video(scenario, result.trajectory, target, args.video_fps,
                                                      mj_model=None if spec is None else result.run_model)
            metrics["video"]["file"] = os.path.abspath(args.video)
        simulation.write_simulation(tmp, result.trajectory, result.events, metrics, title, prov, inputs)
    print(json.dumps({k: metrics[k] for k in simulation.SUMMARY_KEYS}))
    print(f"events: {replay.events_text(result.events)}")
    print(f"wrote {os.path.join(args.out, 'metrics.json')} and plots" + (f", and {args.video}" if args.video else ""))
    return 0


def _load_config(path, need_tune=False, backend=None, args=None):
    from tecvp_jax.tuning.config import ConfigError
    from tecvp_jax.tuning.experiment import load_config

    try:
        return load_config(path, need_tune=need_tune, backend=backend, robot_path=getattr(args, "robot", None),
                           any_robot=getattr(args, "any_robot", False))
    except ConfigError as error:
        where = f"{path}: " if path and not str(error).startswith(str(path)) else ""
        raise InputError(f"{where}{error}") from None


def _config_out(args, cfg) -> tuple[str, str]:
    """(the output folder, the option that named it) of a config's command: ``--out``, else the config's
    ``output:`` (relative to the config's folder, and inside it: another's config may not point us at a folder
    of the user's elsewhere), else ``sweeps/<name>`` in the working directory."""
    if args.out is not None:
        return args.out, "--out"
    given = cfg.output
    if args.config is None or given is None:
        return cfg.output_folder, "--out"
    home = os.path.realpath(os.path.dirname(os.path.abspath(args.config)))
    out = os.path.normpath(os.path.join(home, os.path.expanduser(str(given))))
    if os.path.realpath(out) == home or not os.path.realpath(out).startswith(home + os.sep):
        raise InputError(f"{args.config}: output: {given} is not a folder inside the config's folder {home}; a config "
                         "may only name an output beside it (give --out on the command line to write elsewhere)")
    return out, f"{args.config}: output"


def _config_inputs(args, cfg) -> list:
    """The files a config's command reads that an output folder must not hold."""
    robot = args.robot
    if robot is None and cfg.robot and args.config is not None:
        robot = os.path.join(os.path.dirname(os.path.abspath(args.config)), cfg.robot)
    return [args.config, robot]


def cmd_sweep(args, argv) -> int:
    from tecvp_jax.tuning import sweep

    exp, sha = _load_config(args.config, backend=args.backend, args=args)
    out, flag = _config_out(args, exp.config)
    _check_out_folder(out, args, _config_inputs(args, exp.config), flag=flag)
    with _open_executor(_check_executor(args, exp.config)) as executor:
        try:
            summary = sweep.run_resumable(exp, sha, out, resume=args.resume, show_progress=not args.quiet,
                                          argv=argv, executor=executor)
        except sweep.FolderError as error:
            raise InputError(f"--out: {error}") from None
    best = summary["best"]
    print(f"sweep {exp.config.name}: {summary['gain_sets']} gain sets, {summary['rollouts']} rollouts in "
          f"{summary['wall_time_s']:.1f} s ({summary['rollouts_per_s']:.2f} rollouts/s, compile "
          f"{summary['compile_time_s']:.1f} s, compilations {summary['compilations']}); status {summary['status_counts']}"
          + (f"; resumed: {summary['resumed_chunks']} of {summary['chunks']} chunks read back, "
             f"{summary['chunks'] - summary['resumed_chunks']} computed" if args.resume else ""))
    print(f"best: gain set {best['gain_set']} objective {best['objective']:.6g} {best['values']}; reference "
          f"{summary['reference']['name']} objective {summary['reference']['objective']:.6g} "
          f"({summary['reference']['status']})")
    if summary["best_on_bounds_note"]:
        print(f"note: {summary['best_on_bounds_note']}")
    print(f"wrote {out}/results.csv, summary.json, best_gains.json, report.md, report.html (open it in a browser) "
          "and plots")
    return 0


def cmd_tune(args, argv) -> int:
    from tecvp_jax.tuning import tune
    from tecvp_jax.tuning.config import recipe_path

    path = args.config if args.config is not None else recipe_path("mission")
    exp, sha = _load_config(path, need_tune=True, backend=args.backend, args=args)
    cfg = exp.config
    out, flag = _config_out(args, cfg)
    _check_out_folder(out, args, _config_inputs(args, cfg), mode="resume" if args.resume else "tune", flag=flag)
    if args.resume and args.overwrite:
        raise InputError("--overwrite: a new run; --resume continues the earlier one: give one of them, not both")
    choice = _check_executor(args, cfg)
    with _open_executor(choice) as executor:
        result = tune.run_tune(exp, sha, out, resume=args.resume, show_progress=not args.quiet, argv=argv,
                               overwrite=args.overwrite, executor=executor)
    print(f"tune {cfg.name} ({cfg.tune.method}): best objective {result['best_objective']:.6g} after "
          f"{result['rollouts_used']} rollouts; start {result['start_objective']:.6g}")
    if result["best_on_bounds_note"]:
        print(f"note: {result['best_on_bounds_note']}")
    print(f"wrote {out}/history.csv, best_gains.json, report.md, report.html (open it in a browser) and "
          "convergence.png")
    if "verdict" in result:
        print(result["verdict"])
    return 0


def cmd_compare(args, argv) -> int:
    from tecvp_jax.tuning import compare
    from tecvp_jax.tuning import config as config_lib

    slopes = None
    if args.slopes_deg is not None:
        try:
            slopes = [float(x) for x in args.slopes_deg.split(",") if x.strip()]
        except ValueError:
            raise InputError(f"--slopes-deg: must be comma-separated numbers, got {args.slopes_deg!r}") from None
    if args.batch_size is not None and not 1 <= args.batch_size <= config_lib.MAX_BATCH:
        raise InputError(f"--batch-size: must be 1-{config_lib.MAX_BATCH}, got {args.batch_size}")
    if args.out is not None:
        _check_out_folder(args.out, args, [args.gains_file, args.perturbations, args.robot], mode="add",
                          writes=compare.OUTPUTS)
    choice = _check_executor(args)
    with _open_executor(choice) as executor:
        text = compare.run_compare(args.gains_file, reference=args.reference, slopes=slopes,
                                   markdown=args.markdown, out=args.out, argv=argv,
                                   batch_size=args.batch_size, backend=args.backend,
                                   perturbations=args.perturbations, robot_path=args.robot,
                                   any_robot=args.any_robot, executor=executor)
    print(text)
    return 0


def cmd_robustness(args, argv) -> int:
    from tecvp_jax.store.gains_io import gains_or_named_set
    from tecvp_jax.tuning import config as config_lib
    from tecvp_jax.tuning import robustness

    if args.samples is not None and not 1 <= args.samples <= config_lib.MAX_SAMPLES:
        raise InputError(f"--samples: must be 1-{config_lib.MAX_SAMPLES}, got {args.samples}")
    if args.axis_samples is not None and not 0 <= args.axis_samples <= robustness.MAX_AXIS_SAMPLES:
        raise InputError(f"--axis-samples: must be 0-{robustness.MAX_AXIS_SAMPLES}, got {args.axis_samples}")
    inputs = [*args.gains_files, args.config, args.robot]
    _check_out_folder(args.out, args, inputs)
    if args.json is not None:
        _check_output_file("--json", args.json, args, inputs)
    exp, sha = robustness.load_setup(args.config, args.samples, args.backend, args.robot, args.any_robot)

    files = [(path, gains_or_named_set(path, exp.config.controller, exp.robot_value, args.any_robot, flag="")[0])
             for path in args.gains_files]  # a gains file, or a named gain set: tuned, table3, ...
    labels = robustness.labels_of([path for path, _ in files])
    with _open_executor(_check_executor(args, exp.config)) as executor:
        return _robustness_on_executor(args, argv, exp, sha, files, labels, executor)


def _robustness_on_executor(args, argv, exp, sha, files, labels, executor) -> int:
    import time

    from tecvp_jax.report import wording
    from tecvp_jax.store.outputs import atomic_folder, output_json
    from tecvp_jax.tuning import robustness

    started = time.perf_counter()

    def note(text):  # one line per phase, flushed: a log or a pipe sees the run move (tune's progress lines)
        print(f"robustness {text}, {time.perf_counter() - started:.0f} s", flush=True)

    with atomic_folder(args.out) as tmp:
        axis = robustness.AXIS_SAMPLES if args.axis_samples is None else args.axis_samples
        docs = robustness.run_gains_files(files, labels, exp, sha, argv, axis, executor, None if args.quiet else note)
        robustness.write_outputs(tmp, docs, [path for path, _ in files])
    if args.json is not None:
        output_json(args.json, docs[0] if len(docs) == 1 else robustness.comparison(docs))
    for doc in docs:
        gain = wording.gain_margin_text(doc["gain_margin_low"], doc["gain_margin_high"], bool(doc["gain_scan"]))
        print(f"robustness of {doc['label']}: success rate {doc['success_rate']:.3f} over {doc['samples']} draws "
              f"per scenario; delay margin {wording.delay_margin_text(doc['delay_margin_ms'])}; gain margin {gain}; "
              f"nominal {doc['nominal_status']}")
    written = "robustness.json, report.md, report.html and robustness.png" if len(docs) == 1 else \
        "comparison.md, comparison.json, report.html and one folder per gains file"
    print(f"wrote {args.out}/{written}" + (f", and {args.json}" if args.json else ""))
    return 0


def cmd_schema(args, argv) -> int:
    if args.robot:
        from tecvp_jax.model import robot_file

        print(robot_file.robot_schema_text(), end="")
        return 0
    from tecvp_jax.tuning import config

    print(config.schema_text(), end="")
    return 0


def _check_output_file(flag: str, path: str, args, inputs=()) -> None:
    """Refuse, before any work, an output file ``path`` (of option ``flag``) in a missing folder, that is a folder
    or one of the inputs, or that exists without ``--overwrite`` (``store.outputs.check_file``)."""
    from tecvp_jax.store import outputs

    outputs.check_file(path, flag=flag, inputs=inputs, overwrite=args.overwrite)


def cmd_report(args, argv) -> int:
    from tecvp_jax.identify import html_report as identify_report
    from tecvp_jax.store import outputs
    from tecvp_jax.tuning import html_reports

    folder = args.folder
    if os.path.islink(os.path.normpath(folder)):  # report.html is written into DIR: links are refused as outputs
        raise InputError(f"DIR: {folder} is a symbolic link (to {os.readlink(os.path.normpath(folder))}); tecvp "
                         "report writes into the folder and does not follow links: give the folder itself")
    if not os.path.isdir(folder):
        raise InputError(f"DIR: {folder} is not a folder (give the --out folder of a finished run)")
    for root, _, names in os.walk(folder):  # a FIFO or device is never opened (a FIFO blocks, /dev/zero never ends)
        for name in names:
            path = os.path.join(root, name)
            if not os.path.islink(path) and not os.path.isfile(path):
                try:
                    html_reports.bounded(path)  # refuses it in one line naming what it is
                except html_reports.ReportError as error:
                    raise InputError(f"DIR: {error}: move it out of the run's folder") from None
    pages = []  # (kind, folder, file name)
    if identify_report.is_identify_folder(folder):
        pages.append(("identify", folder, identify_report.REPORT))
    for kind in html_reports.kinds_in(folder):
        pages.append((kind, folder, html_reports.page_name(kind)))
        if kind == "comparison":  # each gains file's robustness folder has its page too
            for name in sorted(os.listdir(folder)):
                sub = os.path.join(folder, name)
                if os.path.isdir(sub) and not os.path.islink(sub) and "robustness" in html_reports.kinds_in(sub):
                    pages.append(("robustness", sub, html_reports.REPORT))
    if not pages:
        raise InputError(f"DIR: {folder} holds no finished run (a sweep's results.csv and summary.json, a tune's "
                         "history.csv and best_gains.json, robustness.json, comparison.json, compare.json or "
                         "identified.json)")
    foreign = outputs.foreign_files(folder) or []  # the folder's record (its marker) lists its sub-folders' files
    for _, where, name in pages:  # before any is written: a page that is not ours stops them all
        page = os.path.relpath(os.path.join(where, name), folder)
        if page in foreign:
            raise InputError(f"DIR: {os.path.join(where, name)} was not written by tecvp (or changed since); move it "
                             "away to build the report")
    for kind, where, name in pages:
        try:
            path = identify_report.write(where) if kind == "identify" else html_reports.write(where, kind)
        except html_reports.ReportError as error:  # identify's page raises it too
            raise InputError(f"DIR: {error}") from None
        outputs.claim(folder, [os.path.relpath(path, folder)])
        print(f"wrote {path}")
    return 0


def cmd_export(args, argv) -> int:
    from tecvp_jax._fields import value_text
    from tecvp_jax.store import gains_io, outputs

    node = gains_export.check_node(args.node)
    _check_output_file("--out", args.out, args, [args.gains])  # --overwrite replaces only a file tecvp wrote, unchanged
    doc, data = gains_io.read_gains_file(args.gains)
    controller = doc.get("controller", "tecvp") if isinstance(doc, dict) else "tecvp"
    if controller not in gains_io.SECTIONS:
        raise gains_io.GainsFileError(f"{args.gains}: controller must be one of {sorted(gains_io.SECTIONS)}, "
                                      f"got {value_text(controller)}")
    _, robot = gains_io.checked_gains(doc, args.gains, controller, any_robot=True)  # they keep their own robot
    provenance = gains_export.provenance_of(doc, args.gains, data)
    if isinstance(doc.get("provenance"), dict):  # a file this command wrote: its run's record travels on
        provenance = {**doc["provenance"], "source_file": args.gains, "source_sha256": provenance["source_sha256"]}
    sections = {}  # the file's own numbers (load_gains checked them), not their float32 copies
    for field in gains_io.gains_lib.gain_fields(controller):
        sections.setdefault(field.section, {})[field.name] = [float(v) for v in doc[field.section][field.name]]
    if args.format == "ros2":
        text = gains_export.ros2_text(sections, controller, robot, provenance, node)
    else:
        plain = gains_export.plain_document(sections, controller, robot, provenance, gains_io.SCHEMA)
        text = (json.dumps(plain, indent=2) + "\n" if args.format == "json"
                else "\n".join(gains_export.yaml_lines(plain)) + "\n")
    outputs.output_text(args.out, text)
    print(f"wrote {args.out}: the {controller} gains of {args.gains} as {args.format}"
          + (f" (node {node})" if args.format == "ros2" else ""))
    return 0


def cmd_robot(args, argv) -> int:
    import numpy as np

    from tecvp_jax.control import stability
    from tecvp_jax.model import build, checks, robot_file
    from tecvp_jax.store import outputs

    if args.mjcf is not None:
        _check_output_file("--mjcf", args.mjcf, args, [args.robot_file])
    try:
        robot = robot_file.load_robot(args.robot_file)
    except robot_file.RobotError as error:
        raise InputError(_naming(args.robot_file, error)) from None
    report = checks.design_report(robot)
    model = build.compile_model(robot)
    for line in checks.report_lines(report):
        print(line)
    from tecvp_jax.model.robot import Robot
    from tecvp_jax.sim import plan_checks

    robot_value = Robot.from_file(robot)
    walked = plan_checks.robot_plans(robot_value)
    for line in plan_checks.report_lines(walked, robot_value):
        print(line)
    refusal = plan_checks.robot_refusal(walked)
    if refusal is not None:
        raise InputError(f"{args.robot_file}: {refusal}")
    print(f"compiled model (MjSpec): {model.nbody - 1} bodies, {model.njnt} joints, {model.nu} actuators, "
          f"{model.nsensor} touch sensors, total mass {float(np.sum(model.body_mass)):.3f} kg")
    routh = stability.tuned_margins_on(Robot.from_file(robot), report["total_mass_kg"])
    print(f"Routh margin of the tuned stance gains carried over to it (control/gains.py scaled_gains) at "
          f"{report['total_mass_kg']:.3f} kg (above 1: stable): tripod {float(routh['routh_margin_tripod']):.2f}, "
          f"standing {float(routh['routh_margin_standing']):.2f}")
    if args.mjcf is not None:
        outputs.output_text(args.mjcf, build.mjcf_text(robot, args.robot_file, args.mjcf))
        print(f"wrote {args.mjcf}")
    return 0


def cmd_bench(args, argv) -> int:
    from tecvp_jax.perf import bench
    from tecvp_jax.store import outputs, provenance

    if args.json is not None:
        _check_output_file("--json", args.json, args)
    result = bench.run_bench(quick=args.quick, progress=lambda line: print(line, flush=True))
    result["provenance"]["command"] = provenance.command_line(argv)
    print()
    print(result["markdown"])
    print()
    for name, t in result["targets"].items():
        value = t["value"]
        print(f"target {name}: {value:.4g} (target {t['target']}) {'met' if t['met'] else 'NOT met'}")
    if args.json is not None:
        outputs.output_json(args.json, result)
        print(f"wrote {args.json}")
    return 0


_RESUME_HINT = {"tune": "; the last finished iteration is checkpointed: run the same command with --resume to continue"}


def _terminate(signum, frame):
    raise KeyboardInterrupt  # SIGTERM ends a run the way Ctrl-C does: saved work kept, temporary files removed


def main(argv=None) -> int:
    _xla.configure()  # before any JAX computation: XLA flags, compilation cache, quiet imports
    parser = _build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    commands = {"simulate": lambda: cmd_simulate(args, argv), "sweep": lambda: cmd_sweep(args, argv),
                "tune": lambda: cmd_tune(args, argv), "compare": lambda: cmd_compare(args, argv),
                "robustness": lambda: cmd_robustness(args, argv), "bench": lambda: cmd_bench(args, argv),
                "schema": lambda: cmd_schema(args, argv), "robot": lambda: cmd_robot(args, argv),
                "export": lambda: cmd_export(args, argv), "report": lambda: cmd_report(args, argv),
                "record": lambda: _identify_command("record", args, argv),
                "identify": lambda: _identify_command("identify", args, argv)}
    try:
        previous = signal.signal(signal.SIGTERM, _terminate)
    except ValueError:  # not the main thread: leave SIGTERM alone
        previous = None
    if getattr(args, "video", None) is not None:
        os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo is imported (mujoco_warnings imports it): offscreen
    from tecvp_jax._quiet import mujoco_warnings

    try:
        with mujoco_warnings():  # MuJoCo's warnings: one line on stderr, never MUJOCO_LOG.TXT in the working directory
            return commands[args.command]()
    except TecvpError as error:  # every refusal of the package: one line
        print(f"tecvp: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as error:
        told = f": {error}" if str(error) else _RESUME_HINT.get(args.command, "")  # a resumable sweep says more
        print(f"tecvp: interrupted{told}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as error:  # the file system refused (a full disk, a folder without write permission): one line
        if error.errno not in (*DISK_FULL, errno.EACCES, errno.EROFS, errno.EPERM):
            raise
        print(f"tecvp: error: {os_error_text(error)}{_RESUME_HINT.get(args.command, '')}; nothing half-written "
              "was left", file=sys.stderr)
        return EXIT_BAD_INPUT
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
