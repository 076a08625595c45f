"""The ``tecvp record`` and ``tecvp identify`` commands: their options checked (one line, exit 2, nothing
written), the job run, the outputs written atomically (``store.atomic``) with a provenance record.

``identified.json`` holds no timestamp or path of this machine beyond the logs' given paths: the same logs
and options write it byte for byte again (``provenance.json`` beside it has the time and the command).

A log records the robot it was recorded on (metadata ``robot_record``, ``{name, sha256}``, written by
``tecvp record``); ``tecvp identify`` refuses a log of another robot than the one it fits (``--robot``, default
the paper's) unless ``--any-robot``. While either command runs, MuJoCo's warnings (``mju_warning``: an
unstable simulation, ...) are routed to this process (``mujoco_warnings``): none writes ``MUJOCO_LOG.TXT`` into
the working directory, and a run that had some ends with one ``tecvp: warning:`` line on stderr.
"""

from __future__ import annotations

import os

from tecvp_jax import _files
from tecvp_jax._errors import TecvpError
from tecvp_jax._quiet import mujoco_warnings  # noqa: F401  (record and identify run inside it)
from tecvp_jax.identify import bag, export, fit, html_report, keys, record
from tecvp_jax.identify import log as log_lib
from tecvp_jax.identify.settings import Settings
from tecvp_jax.model import robot as robot_lib
from tecvp_jax.model.robot import resolve
from tecvp_jax.store import outputs, provenance
from tecvp_jax.store.gains_io import gains_or_named_set
from tecvp_jax.store.outputs import atomic_folder
from tecvp_jax.tuning import config as config_lib
from tecvp_jax.tuning import replay


class CommandError(TecvpError, ValueError):
    """A bad option or input of record / identify: one line."""


def check_log_robot(log, robot_value, any_robot: bool, robot_file: str | None = None) -> None:
    """Refuse ``log`` when its metadata names another robot than ``robot_value``, the robot the fit replays.

    The log is checked by its ``robot_record`` sha256, or, without a record, by its ``robot`` file (accepted only
    when it is ``robot_file``, the ``--robot`` given); nothing is checked with ``any_robot``.

    Args:
      log: a ``RobotLog``.
      robot_value: the fitted ``Robot``; None: the paper's.
      any_robot: accept a log of any robot (``--any-robot``).
      robot_file: the ``--robot`` file, or None.

    Raises:
      CommandError: the log was recorded on another robot, or names a robot file that cannot be checked.
    """

    if any_robot:
        return
    robot = resolve(robot_value)
    name = os.path.basename(os.path.normpath(log.path))
    record, named = log.metadata.get("robot_record"), log.metadata.get("robot")
    if record is not None:
        if record["sha256"] != robot.sha256:
            raise CommandError(f"{name}: recorded on robot {record['name']} (sha256 {record['sha256'][:12]}), not on "
                               f"{robot.name} (sha256 {robot.sha256[:12]}), the robot fitted; give its robot file with "
                               "--robot FILE, or pass --any-robot to fit it anyway")
        return
    if named is not None and not (robot_file and os.path.abspath(named) == os.path.abspath(robot_file)):
        raise CommandError(f"{name}: metadata.robot names robot file {named[:200]} but the log has no robot_record "
                           f"{{name, sha256}} to check against {robot.name}, the robot fitted; pass --any-robot to "
                           "fit it anyway")


def cmd_record(args, argv) -> int:
    """``tecvp record``: simulate one run and write it as a log (``.npz`` or ``.csv``, module docstring).

    Args:
      args: the parsed options (scenario, gains, perturb, seed, duration, variant, slope_deg, periods, no_torso,
        robot, out, overwrite).
      argv: the command line, recorded in the log's ``source``.

    Returns:
      0, the exit status.

    Raises:
      CommandError: a bad option (the file type of ``--out``, a value out of range, an option of another
        scenario, a bad ``--perturb``), or scenario options the scenario refuses.
      RobotError: a refused ``--robot`` file.
      GainsFileError: ``--gains`` is neither a readable gains file nor a named gain set.
      OutputError: ``--out`` cannot be written (its folder missing, an input, or existing without ``--overwrite``).
    """

    robot_value = robot_lib.robot_option(args.robot)
    out = args.out
    if not out.lower().endswith((".npz", ".csv")):
        raise CommandError(f"--out: {out} must end in .npz or .csv")

    outputs.check_file(out, flag="--out", inputs=[args.robot, args.gains], overwrite=args.overwrite)
    if args.duration is not None and not 0.05 <= args.duration <= 600:
        raise CommandError(f"--duration: must be in [0.05, 600] s, got {args.duration:g}")
    if args.periods is not None and args.periods < 1:
        raise CommandError(f"--periods: must be at least 1, got {args.periods}")
    if not 0 <= args.seed <= 2**31 - 1:
        raise CommandError(f"--seed: must be in [0, {2**31 - 1}], got {args.seed}")
    gains, name = gains_or_named_set(args.gains, "tecvp", robot_value)[0], args.gains
    try:
        if args.perturb:
            replay.perturb_spec(args.perturb, args.seed)
    except replay.ReplayError as error:
        raise CommandError(str(error)) from None
    if args.slope_deg is not None and args.scenario != "wheeled_slope":
        raise CommandError("--slope-deg: applies to wheeled_slope only")
    if args.variant is not None and args.scenario != "wheeled_slope":
        raise CommandError("--variant: applies to wheeled_slope only")
    if args.periods is not None and args.scenario != "tripod":
        raise CommandError("--periods: applies to tripod only")

    try:
        with mujoco_warnings():
            log, metrics = record.record_log(args.scenario, gains, name, args.perturb or "", args.seed, args.duration,
                                             args.variant, args.slope_deg, args.periods, torso=not args.no_torso,
                                             robot_file=args.robot, robot_value=robot_value)
    except ValueError as error:  # scenario options out of range (scenarios.check_name and the plans)
        raise CommandError(str(error)) from None
    log = log._replace(metadata={**log.metadata, "robot_record": resolve(robot_value).record,
                                 "source": {**log.metadata["source"], "command": provenance.command_line(argv)}})
    suffix = os.path.splitext(out)[1].lower()
    with outputs.output_file(out, suffix=suffix) as tmp:  # recorded as tecvp's: --overwrite may replace it later
        (log_lib.write_npz if suffix == ".npz" else log_lib.write_csv)(tmp, log)
    print(f"wrote {out}: {log.steps} steps ({log.steps * 1e-3:g} s) of {args.scenario}, status {metrics['status']}")
    return 0


def read_log(path: str, topics: dict | None = None, dt_s: float | None = None, robot_value=None,
             max_rows: int | None = None):
    """The log at ``path``: ``.npz``, ``.csv``, or a ROS 2 bag.

    Anything but a folder must be a regular file of at most ``log.MAX_BYTES`` (a device or FIFO is refused
    without being opened).

    Args:
      path: a ``.npz`` or ``.csv`` file, or a bag (a folder or an ``.mcap`` / ``.db3`` file, ``bag.read_bag``).
      topics: the bag's topic mapping (``parse_topics``), or None.
      dt_s: the control period [s], as ``log.from_columns``'s ``dt``.
      robot_value: as for ``log.from_columns``.
      max_rows: as for ``log.from_columns`` (the rows the logs read before it left).

    Returns:
      The checked ``RobotLog``.

    Raises:
      LogError: no such file, an unknown format, or a log refused (one line).
    """

    if not os.path.exists(path):
        raise log_lib.LogError(f"{path}: no such file")
    if not os.path.isdir(path):
        _files.check_input_file(path, "log", log_lib.LogError, log_lib.MAX_BYTES)
    lower = path.lower()
    if lower.endswith(".npz"):
        return log_lib.read_npz(path, dt_s, robot_value, max_rows)
    if lower.endswith(".csv"):
        return log_lib.read_csv(path, dt_s, robot_value, max_rows)
    if os.path.isdir(path) or lower.endswith((".mcap", ".db3")):

        return bag.read_bag(path, topics, dt_s, robot_value, max_rows)
    raise log_lib.LogError(f"{os.path.basename(path)}: unknown log format; give .npz, .csv or a ROS 2 bag (folder, .mcap, .db3)")


def parse_topics(text: str | None) -> dict | None:
    """``--topics``: ``joint_states=/joint_states,command=/cmd,imu=/imu,pose=/pose`` or a YAML file of that mapping.

    A YAML file may hold ``{topics: {ROLE: /topic}, metadata: {...}}``; its metadata is returned as
    ``__metadata__``.

    Args:
      text: the option's value (an existing file is read as YAML), or None.

    Returns:
      Role -> topic (unchecked roles: ``bag.check_topics`` checks them), or None without the option.

    Raises:
      CommandError: an item that is not ROLE=/topic, a role given twice, more roles than ``bag.ROLES``, or a file
        that is not such a mapping.
    """

    if text is None:
        return None
    if os.path.exists(text):
        data = _files.read_input_bytes(text, "topic mapping", CommandError, 1 << 20)
        raw = bag.load_yaml(data, f"--topics: {text}", CommandError)
        doc = raw.get("topics", raw) if isinstance(raw, dict) else raw
        if not isinstance(doc, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in doc.items()):
            raise CommandError(f"--topics: {text} must be a mapping of role: topic ({', '.join(bag.ROLES)})")
        out = dict(doc)
        meta = raw.get("metadata") if isinstance(raw, dict) and "topics" in raw else None
        if meta is not None:
            if not isinstance(meta, dict):
                raise CommandError(f"--topics: {text}: metadata must be a mapping (gains_file, terrain, ...)")
            out["__metadata__"] = meta
        return out
    out = {}
    for item in text.split(",")[:len(bag.ROLES) + 1]:
        key, sep, value = (p.strip() for p in item.partition("="))
        if not sep or not key or not value:
            raise CommandError(f"--topics: {item[:80]!r} must be ROLE=/topic")
        if key in out:
            raise CommandError(f"--topics: role {key[:80]!r} is given twice")
        out[key] = value
    if text.count(",") >= len(bag.ROLES):
        raise CommandError(f"--topics: at most {len(bag.ROLES)} roles ({', '.join(bag.ROLES)})")
    return out


def cmd_identify(args, argv) -> int:
    """``tecvp identify``: fit ``--params`` to the logs and write identified.json, perturbations.yaml and the report.

    The folder ``--out`` is written atomically with its provenance record; the fit's warnings go to stdout as
    ``tecvp: warning:`` lines.

    Args:
      args: the parsed options (logs, params, out, robot, topics, widen, window_s, stride_s, coarse_window_s,
        max_latency_steps, residual_every, max_iters, per_leg, samples, seed, quiet, overwrite, any_robot).
      argv: the command line, for the provenance.

    Returns:
      0, the exit status.

    Raises:
      CommandError: an option out of range, a bad ``--topics``, or a log of another robot.
      IdentifyError: ``mujoco.sysid``'s extra missing, bad ``--params``, logs that cannot serve the fit, or nothing
        identifiable.
      LogError: a log refused.
      RobotError: a refused ``--robot`` file.
      OutputError: ``--out`` cannot be written (``store.outputs.check_folder``).
    """

    fit.check_available()
    robot_value = robot_lib.robot_option(args.robot)
    outputs.check_folder(args.out, inputs=[*args.logs, args.robot, args.topics], overwrite=args.overwrite)
    checks = [("--widen", args.widen, 0.0, 100.0), ("--window-s", args.window_s, 0.02, 2.0),
              ("--stride-s", args.stride_s, 0.02, 100.0)]
    for flag, value, lo, hi in checks:
        if not lo <= value <= hi:
            raise CommandError(f"{flag}: must be in [{lo:g}, {hi:g}], got {value:g}")
    if not 0 <= args.max_latency_steps <= 50:
        raise CommandError(f"--max-latency-steps: must be in [0, 50], got {args.max_latency_steps}")
    if not 1 <= args.residual_every <= int(round(args.window_s * 1000)):
        raise CommandError(f"--residual-every: must be in [1, {int(round(args.window_s * 1000))}] (steps of the window)")
    if not 1 <= args.max_iters <= 500:
        raise CommandError(f"--max-iters: must be in [1, 500], got {args.max_iters}")
    if not 1 <= args.samples <= config_lib.MAX_SAMPLES:
        raise CommandError(f"--samples: must be in [1, {config_lib.MAX_SAMPLES}], got {args.samples}")
    if args.stride_s < args.window_s:
        raise CommandError(f"--stride-s: must be at least --window-s ({args.window_s:g} s): windows must not overlap")
    asked = keys.parse_params(args.params)
    topics = parse_topics(args.topics)
    logs = []  # all of them together within log.MAX_ROWS rows (the memory budget)
    for path in args.logs:
        logs.append(read_log(path, topics, resolve(robot_value).control_dt_s, robot_value,
                             log_lib.MAX_ROWS - sum(log.steps for log in logs)))
    for log in logs:
        check_log_robot(log, robot_value, getattr(args, "any_robot", False), args.robot)
    for log in logs:
        if log.alignment:
            topics_text = "; ".join(f"{role} every {a['median_period_s'] * 1e3:.3g} ms, starts {a['first_stamp_offset_s'] * 1e3:+.3g} ms,"
                                    f" largest gap {a['largest_gap_s'] * 1e3:.3g} ms"
                                    for role, a in log.alignment.items() if isinstance(a, dict))
            print(f"{os.path.basename(os.path.normpath(log.path))}: {log.steps} steps on the 1 ms grid; {topics_text}")
    if not (args.coarse_window_s == 0 or 0.005 <= args.coarse_window_s <= args.window_s):
        raise CommandError(f"--coarse-window-s: must be 0 or in [0.005, --window-s], got {args.coarse_window_s:g}")
    settings = Settings(dt_s=resolve(robot_value).control_dt_s, window_s=args.window_s, stride_s=args.stride_s,
                        max_latency_steps=args.max_latency_steps, max_iters=args.max_iters, per_leg=args.per_leg,
                        coarse_window_s=args.coarse_window_s, residual_every=args.residual_every, robot=robot_value)
    with mujoco_warnings():
        found = fit.identify(logs, asked, settings, progress=None if args.quiet else print)
    doc = export.identified_document(found)
    correlation = export.correlation_block(found.free, found.fit)
    if correlation is not None:
        doc["correlation"] = correlation
    doc["logs_sha256"] = [provenance.file_digest(p) if os.path.isfile(p) else None for p in args.logs]
    for line in doc["warnings"]:
        print(f"tecvp: warning: {line}")
    with atomic_folder(args.out) as tmp:
        written = export.write_outputs(tmp, doc, args.widen, {"held_out": found.held_out}, args.samples,
                                       args.seed)
        block = provenance.record(provenance.digest({"logs": doc["logs_sha256"], "params": asked}), args.seed,
                                  "mujoco", argv, robot=robot_value)
        provenance.write_folder_record(tmp, block, [*written, html_report.REPORT])
        html_report.write(tmp)
    _print_summary(doc, args.out)
    return 0


def _print_summary(doc: dict, out: str) -> None:
    print(f"{'key':<24} {'value':>12} {'low95':>12} {'high95':>12}")
    for name, entry in doc["parameters"].items():
        if entry.get("identifiable"):
            print(f"{name:<24} {entry['value']:>12.6g} {entry['low95']:>12.6g} {entry['high95']:>12.6g}")
        else:
            print(f"{name:<24} {'not identifiable':>12}")
    r = doc["residual"]
    print(f"residual RMS: fitted windows {r['fitted']['before']:.4g} -> {r['fitted']['after']:.4g}, held-out "
          f"{r['held_out']['before']:.4g} -> {r['held_out']['after']:.4g} (nominal -> fitted)")
    print(f"wrote {out}/identified.json, perturbations.yaml, report.html")
