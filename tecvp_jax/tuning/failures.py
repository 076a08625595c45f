"""Why the exported gains fail where a tune's verdict says they do: each failing scenario's dominant failure.

A scenario (a config entry at one slope) fails when its share of ok test draws is below the bound
(``selection.test_verdict``'s ``success_met``). Its **dominant failure** is the status most of its failing test
rollouts of the exported set end in (a tie goes to the more severe status, ``objective.STATUSES``' order), and
its **first event** that of one rollout with that status, the first test draw that ends so: that one rollout
runs again on C MuJoCo, recorded every control step, as ``tecvp simulate`` runs it (``sim/simulate.py``), and
``sim/events.py`` finds its first joint stop (leg and joint), first slip (foot or wheel) and first non-finite
value; the fall is the first step the metrics stop counting (``survival_fraction``). One rollout per failing
scenario, so the cost is bounded by the config's scenarios, each one rollout long.

The replay line runs in the tune's folder: ``--gains best_gains.json`` and ``--perturbations TEST_DRAWS``, the
test draws' spec (samples, seed, ranges) that the tune writes beside it, with ``--robot`` for a robot file.
"""

from __future__ import annotations

import os

import jax
import numpy as np

from tecvp_jax.control import gains as gains_lib
from tecvp_jax.sim import events as events_lib
from tecvp_jax.sim import scenarios
from tecvp_jax.sim import simulate as sim_lib
from tecvp_jax.tuning import objective as obj
from tecvp_jax.tuning import replay

TEST_DRAWS = "test_draws.json"  # the test draws' spec, for --perturbations (written by the tune beside its gains)
REPLAY_BACKEND = "mujoco"  # where the first events are found, and what the replay line says
EVENT_WORDS = {"joint_stop": "the joint stop of {where}", "slip": "a slip of {where}", "fall": "the fall",
               "nonfinite": "a non-finite state"}  # a first event, in words
STATUS_EVENT = {"joint_limit": "joint_stop", "fell": "fall", "nonfinite": "nonfinite"}  # the event a status names


def failing_scenarios(test, verdict) -> list[dict]:
    """The dominant failure of each scenario the verdict finds below the bound, before any replay.

    Args:
      test: the ``scoring.Scored`` of the exported set (row 0), the start and the reference on the test draws.
      verdict: its ``selection.TestVerdict``.

    Returns:
      Per failing scenario, in the verdict's order: ``scenario`` (label), ``scenario_index`` (its entry in the
      config's ``scenarios``), ``slope_deg`` [deg], ``status`` (the dominant one), ``count`` (test draws that end
      so), ``failing`` (test draws that end in any other status than ok), ``trials`` (test draws) and ``draw``
      (the first draw that ends in ``status``).
    """
    e = test.evaluation
    status = np.asarray(test.rollout_status)
    out = []
    for k, row in enumerate(verdict.scenarios):
        if row["success_met"] is not False:
            continue
        mine = np.flatnonzero((e.gain_set == 0) & (test.scenario_of_rollout == k))
        failed = [int(i) for i in mine if status[i] != 0]
        counts = {code: sum(status[i] == code for i in failed) for code in set(status[failed].tolist())}
        code = max(counts, key=lambda c: (counts[c], c))
        first = min(failed, key=lambda i: (status[i] != code, int(e.draw[i])))
        ref = test.scenarios[k]
        out.append({"scenario": row["scenario"], "scenario_index": ref.entry, "slope_deg": ref.slope_deg,
                    "status": obj.STATUSES[code], "count": int(counts[code]), "failing": len(failed),
                    "trials": int(len(mine)), "draw": int(e.draw[first])})
    return out


def first_events(events: dict, fall_s: float | None) -> list[dict]:
    """A rollout's events in the order they happened.

    Args:
      events: its ``events.find_events`` dict.
      fall_s: when it fell [s], or None.

    Returns:
      ``{kind, time_s, where}`` per event that happened (``kind`` a key of ``EVENT_WORDS``; ``where`` the joint
      or the foot or wheel, None for the fall and a non-finite state), earliest first.
    """
    found = [("joint_stop", events["first_joint_stop_s"], events["first_joint_stop_joint"]),
             ("slip", events["first_slip_s"], events["first_slip_contact"]), ("fall", fall_s, None),
             ("nonfinite", events["first_nonfinite_s"], None)]
    return sorted(({"kind": k, "time_s": t, "where": w} for k, t, w in found if t is not None),
                  key=lambda x: x["time_s"])


def fall_time_s(metrics: dict, steps: int, dt_s: float) -> float | None:
    """When a rollout fell: the start of the first step the metrics no longer count.

    Args:
      metrics: its metrics (``fell``, ``survival_fraction``: standing steps / all steps).
      steps: its control steps.
      dt_s: its control period [s].

    Returns:
      The time [s], or None where it did not fall.
    """
    if not metrics["fell"]:
        return None
    return events_lib.step_time(int(round(metrics["survival_fraction"] * steps)), dt_s)


def replay_robot_path(robot_file: str, folder: str) -> str:
    """The robot file's path as a replay line run in ``folder`` names it: relative to ``folder``, so the line
    works wherever the folder and the robot file stand together (a repository's committed results).

    Args:
      robot_file: the robot file, as the config or ``--robot`` gave it (relative to the working directory).
      folder: the output folder the line runs in.

    Returns:
      The path from ``folder`` to the robot file.
    """
    return os.path.relpath(os.path.abspath(robot_file), os.path.abspath(folder))


def replay_failure(exp, flat: np.ndarray, failure: dict, draw_spec, folder: str = ".") -> dict:
    """``failure`` with its rollout run again on C MuJoCo: its status there, its events and its replay line.

    Args:
      exp: the tune's experiment.
      flat: (n,) the exported set's full flat gains (as best_gains.json holds them).
      failure: a ``failing_scenarios`` entry.
      draw_spec: the test draws' ``PerturbationSpec``.
      folder: the tune's output folder: the line's ``--robot`` is the robot file's path from there.

    Returns:
      ``failure`` and ``replay_status`` (the replay's status), ``events`` (``first_events``) and ``replay`` (the
      ``tecvp simulate`` line, run in the tune's folder).
    """
    cfg = exp.config
    entry = cfg.scenarios[failure["scenario_index"]].model_dump()
    options = replay.simulate_options(entry, failure["slope_deg"])
    model = sim_lib.replay_model(draw_spec, exp.robot)
    scenario = scenarios.make_scenario(entry["name"], cfg.controller, mj_model=model, robot=exp.robot, **options)
    gains = jax.tree.map(gains_lib.gain_vector, exp.space.layout.unflatten(np.asarray(flat, np.float64)))
    result = sim_lib.simulate(scenario, gains, record_every=1, mj_model=model, backend=REPLAY_BACKEND,
                              perturbations=draw_spec, draw_index=failure["draw"])
    dt_s = exp.robot_value.control_dt_s
    fall_s = fall_time_s(result.metrics, len(result.trajectory.time), dt_s)
    robot_file = None if exp.robot is None else replay_robot_path(cfg.robot, folder)
    command = replay.replay_command({"slope_deg": failure["slope_deg"], "draw": failure["draw"]}, entry,
                                    REPLAY_BACKEND, TEST_DRAWS, "--gains best_gains.json", cfg.controller, robot_file)
    return {**failure, "replay_status": result.metrics["status"], "events": first_events(result.events, fall_s),
            "replay": command}


def dominant_failures(exp, test, verdict, flat: np.ndarray, draw_spec, note=None, folder: str = ".") -> list[dict]:
    """The dominant failure of every scenario the verdict finds below the bound, each with its first events.

    Args:
      exp: the tune's experiment.
      test: the ``scoring.Scored`` on the test draws.
      verdict: its ``selection.TestVerdict``.
      flat: (n,) the exported set's full flat gains.
      draw_spec: the test draws' ``PerturbationSpec``.
      note: ``note(text)`` progress callback, or None.
      folder: the tune's output folder, where the replay lines run.

    Returns:
      ``replay_failure``'s entries, one per failing scenario.
    """
    found = failing_scenarios(test, verdict)
    if found and note is not None:
        note(f"[verdict] the first events of {len(found)} failing scenario(s), one test draw each on C MuJoCo")
    return [replay_failure(exp, flat, f, draw_spec, folder) for f in found]


def event_text(event: dict) -> str:
    """``the joint stop of MF_hip at 0 s``: one event in words.

    Args:
      event: a ``first_events`` entry.

    Returns:
      The text.
    """
    return EVENT_WORDS[event["kind"]].format(where=event["where"]) + f" at {event['time_s']:g} s"


def failure_text(failure: dict) -> str:
    """One failing scenario's dominant failure in words, with its replay line.

    Args:
      failure: a ``dominant_failures`` entry (or the same in best_gains.json's ``test.failures``).

    Returns:
      ``tripod: fell on 2 of 2 test draws (draw 0: first the fall at 0.178 s; replay `tecvp simulate ...`)``;
      the event the status names follows where another came first, and the replay's status where C MuJoCo ends
      the draw otherwise.
    """
    events, status = failure["events"], failure["status"]
    if events:
        what = "first " + event_text(events[0])
        own = next((e for e in events if e["kind"] == STATUS_EVENT.get(status)), None)
        if own is not None and own is not events[0]:
            what += ", then " + event_text(own)
    else:
        what = "no joint stop, slip or fall"
    if failure["replay_status"] != status:
        what += f"; on C MuJoCo it ends {failure['replay_status']}"
    return (f"{failure['scenario']}: {status} on {failure['count']} of {failure['trials']} test draws "
            f"(draw {failure['draw']}: {what}; replay `{failure['replay']}`)")


def failures_sentence(failures: list[dict]) -> str:
    """The verdict's words on why: each failing scenario's ``failure_text``.

    Args:
      failures: ``dominant_failures``' entries.

    Returns:
      ``Why: ...; ....``, or the empty string without any.
    """
    return "" if not failures else "Why: " + "; ".join(failure_text(f) for f in failures) + "."
