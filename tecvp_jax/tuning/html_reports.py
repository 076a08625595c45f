"""report.html of a sweep, a tune, a robustness run and a comparison, built from the files of the finished
folder alone (so that ``tecvp report DIR`` rebuilds it, and so that a run writes it the same way).

- sweep (results.csv, summary.json): the front of objective against success rate, against the worst
  active-wheel contact force and against the effort, one point per gain set, coloured by status, hover showing
  the gains; the per-scenario success table with 95 % Wilson intervals; filters by status and scenario; the
  failing draws with the command that replays each.
- tune (history.csv, best_gains.json): convergence on the validation draws (each candidate's validation
  objective at the iteration that proposed it) beside the tuning objective (on each iteration's own draws under
  ``resample: every_iteration``); the population of every iteration (population.csv); the constraints met
  or not; the test verdict per scenario.
- robustness (robustness.json) and comparison (comparison.json and one robustness folder per gains file):
  success per scenario with Wilson intervals, the delay and gain scans, the failing draws with their replay
  commands.

Each builder returns the page's sections; ``write(folder)`` picks the kind from the folder's files and writes
``report.html``. Inputs are data: CSV and JSON read with the standard library, sizes bounded (``MAX_BYTES``).
"""

from __future__ import annotations

import array
import csv
import json
import math
import os
import stat

from bokeh.layouts import gridplot
from bokeh.models import CDSView, ColumnDataSource, FactorRange, IndexFilter
from bokeh.palettes import Category10
from bokeh.plotting import figure

from tecvp_jax._errors import TecvpError
from tecvp_jax._files import check_input_file
from tecvp_jax.report import html as page_lib
from tecvp_jax.report import wording
from tecvp_jax.sim.metrics import STATUSES
from tecvp_jax.tuning import failures, replay
from tecvp_jax.tuning.risk import wilson_interval

__all__ = ["KINDS", "MAX_BYTES", "ReportError", "bounded", "read_json", "provenance_records", "kind_of", "sweep_sections", "tune_sections",
           "robustness_sections", "comparison_sections", "compare_sections", "kinds_in", "page_name", "write"]

REPORT = "report.html"
COMPARE_JSON, COMPARE_HTML = "compare.json", "compare.html"  # tecvp compare --out
MAX_BYTES = 512 * 2 ** 20  # a JSON document or a tune's CSV larger than this is refused before it is read
# A sweep's report: results.csv read row by row (only the columns it needs), its figures summed per gain set and
# scenario as they come; what it holds is bounded by a budget, each figure's cost measured on the whole report
# (its page included: tests/test_bounded_inputs.py), and a results.csv beyond it refused as soon as it is.
MEMORY_BUDGET_BYTES = 4 << 30  # a sweep's report [bytes]: a sweep of 1,000,001 gain sets on one scenario fits
GAIN_SET_BYTES = 2000  # one gain set: its figures, gains and point on the page
CELL_BYTES = 1000  # one (gain set, scenario) pair: its figures and values on the page
ROLLOUT_BYTES = 32  # one rollout: its contact force and effort, kept for their means
MAX_RESULTS_BYTES = 16 << 30  # a sweep's results.csv (10,000,000 rollouts of 100 gains: about 14 GB)
TABLE_ROWS = 100  # gain sets in a sweep's per-scenario table (by rank; the reference is always there)
KINDS = ("sweep", "tune", "robustness", "comparison", "compare")
# the columns a page reads from each CSV table (the rest are optional or found by name)
RESULTS_COLUMNS = ("gain_set", "rank", "scenario", "variant", "slope_deg", "status", "gain_set_objective",
                   "gain_set_status")
POPULATION_COLUMNS = ("method", "iteration", "draws", "objective", "status")


class ReportError(TecvpError, ValueError):
    """A folder that holds no finished run of a known kind, or a file in it that is not what its run writes."""


def bounded(path: str, max_bytes: int = MAX_BYTES) -> str:
    """``path``, once it is checked to be a regular file (a symbolic link to one is followed) of at most
    ``max_bytes``.

    Args:
      path: a file of a run's folder.
      max_bytes: the largest size allowed [bytes].

    Returns:
      ``path``.

    Raises:
      ReportError: one line naming ``path``: it cannot be stat'ed (a link to nothing, say), is not a regular
        file (a FIFO, a device such as ``/dev/zero``, a folder: named, and the link's target where it is one),
        or is larger than ``max_bytes``.
    """
    link = f"a symbolic link to {os.readlink(path)}, " if os.path.islink(path) else ""
    try:
        info = os.stat(path)
    except OSError as problem:
        raise ReportError(f"{path}: {link}cannot be read ({problem.strerror})") from None
    if not stat.S_ISREG(info.st_mode):  # never opened: a FIFO blocks, /dev/zero never ends
        try:
            check_input_file(path, "regular file", ReportError, info.st_size)
        except ReportError as problem:  # "PATH: a FIFO, not a regular file": _files names the kind
            raise ReportError(f"{path}: {link}{str(problem).removeprefix(f'{path}: ')}; a report reads only regular "
                              "files") from None
    if info.st_size > max_bytes:
        raise ReportError(f"{path}: {info.st_size} bytes, more than the {max_bytes} a report reads")
    return path


def read_json(path: str, max_bytes: int = MAX_BYTES) -> dict:
    """The JSON object in ``path``, its size checked first.

    Args:
      path: a JSON file.
      max_bytes: the largest size allowed [bytes].

    Returns:
      The parsed object.

    Raises:
      ReportError: not a regular file, larger than ``max_bytes`` (``bounded``), not JSON, or not an object.
    """
    try:
        with open(bounded(path, max_bytes), encoding="utf-8") as handle:
            doc = json.load(handle)
    except (OSError, ValueError) as problem:
        raise ReportError(f"{path}: not a JSON document ({problem})") from None
    if not isinstance(doc, dict):
        raise ReportError(f"{path}: a JSON object expected")
    return doc


def _csv_rows(path: str, required: tuple = (), integers: tuple = ()) -> list[dict]:
    """The rows of a CSV table of a run, every row checked against its header.

    Args:
      path: the CSV file.
      required: columns the header must name.
      integers: columns whose every cell must be an integer.

    Returns:
      One dict per row, header name -> cell text.

    Raises:
      ReportError: one line naming ``path`` (and the line and column where one is at fault): not a regular file
        or too large (``bounded``), not UTF-8 CSV, a required column missing, a row with fewer or more cells than
        the header (a truncated or edited file), or a cell of ``integers`` that is no integer.
    """
    rows = []
    with open(bounded(path), newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        try:
            header = reader.fieldnames or []
            missing = [c for c in required if c not in header]
            if missing:
                raise ReportError(f"{path}: line 1: the header has no column {missing[0]!r} (a {len(header)}-column "
                                  "header; is this the file the run wrote?)")
            for row in reader:
                line = reader.line_num
                if None in row:  # cells past the header's last column
                    raise ReportError(f"{path}: line {line}: {len(header) + len(row[None])} cells, where the header "
                                      f"(line 1) names {len(header)} columns")
                short = [c for c in header if row[c] is None]
                if short:  # the row ends before the header does: DictReader fills the rest with None
                    raise ReportError(f"{path}: line {line}: the row ends at column {len(header) - len(short)} of "
                                      f"{len(header)}: no cell for column {short[0]!r} (a truncated or edited file?)")
                for c in integers:
                    try:
                        int(row[c])
                    except ValueError:
                        raise ReportError(f"{path}: line {line}, column {c!r}: must be an integer, got "
                                          f"{row[c][:40]!r}") from None
                rows.append(row)
        except csv.Error as problem:
            raise ReportError(f"{path}: line {reader.line_num}: not a CSV table ({problem})") from None
        except UnicodeDecodeError as problem:
            raise ReportError(f"{path}: not UTF-8 text (byte {problem.start} of a block after line "
                              f"{reader.line_num}: a binary or truncated file?)") from None
    return rows


def _float(text) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def provenance_records(folder: str) -> list[dict]:
    """The records of ``folder``/provenance.json.

    Args:
      folder: a run's output folder.

    Returns:
      Its ``records`` list; empty without a provenance.json.

    Raises:
      ReportError: provenance.json is too large, not JSON or not an object.
    """
    path = os.path.join(folder, "provenance.json")
    return read_json(path).get("records", []) if os.path.lexists(path) else []


def kinds_in(folder: str) -> list[str]:
    """The kinds of finished run whose outputs ``folder`` holds, each with a page of its own.

    Args:
      folder: a folder.

    Returns:
      At most one of sweep, tune, comparison or robustness (report.html), in that order of precedence, then
      compare (compare.html) where compare --out wrote here; empty for none.
    """
    # any entry of the name: one that is no regular file is refused by name when it is read (``bounded``)
    has = lambda name: os.path.lexists(os.path.join(folder, name))  # noqa: E731
    kinds = []
    if has("results.csv") and has("summary.json"):
        kinds.append("sweep")
    elif has("history.csv") and has("best_gains.json"):
        kinds.append("tune")
    elif has("comparison.json"):
        kinds.append("comparison")
    elif has("robustness.json"):
        kinds.append("robustness")
    if has(COMPARE_JSON):
        kinds.append("compare")
    return kinds


def kind_of(folder: str) -> str:
    """The kind of run whose report.html ``folder`` holds (``kinds_in``'s first).

    Args:
      folder: a folder.

    Returns:
      One of ``KINDS``.

    Raises:
      ReportError: ``folder`` holds no finished run.
    """
    kinds = kinds_in(folder)
    if not kinds:
        raise ReportError(f"{folder}: no finished run here (a sweep's results.csv and summary.json, a tune's "
                          "history.csv and best_gains.json, comparison.json, robustness.json or compare.json)")
    return kinds[0]


# ---------------------------------------------------------------- plots


def _figure(title: str, x_label: str, y_label: str, y_log: bool = False, x_log: bool = False, width: int = 410,
            height: int = 340, tooltips=None, x_range=None):
    fig = figure(title=title, width=width, height=height, x_axis_label=x_label, y_axis_label=y_label,
                 y_axis_type="log" if y_log else "linear",
                 x_axis_type="auto" if x_range is not None else ("log" if x_log else "linear"),
                 tools="pan,wheel_zoom,box_zoom,box_select,tap,reset,save", tooltips=tooltips,
                 active_scroll="wheel_zoom", **({"x_range": x_range} if x_range is not None else {}))
    fig.toolbar.logo = None
    return fig


def _all_positive(values) -> bool:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return bool(finite) and min(finite) > 0


def _gains_text(values: dict) -> str:
    return ", ".join(f"{k} {v:.4g}" for k, v in values.items())


# ---------------------------------------------------------------- sweep


def _scenario_labels(scenarios: list[dict], slopes: list[float]) -> list[str]:
    """The label of every (scenario entry, slope) of a config: a wheeled entry at each slope, a flat one once."""
    return [replay.scenario_label(s["name"], s.get("variant"), float(slope))
            for s in scenarios for slope in (slopes if s["name"] == "wheeled_slope" else [0.0])]


# the columns of results.csv a report reads (with the gains' labels; the first eight it needs): every other
# column is skipped unread
RESULTS_COLUMNS = ("gain_set", "rank", "reference", "gain_set_status", "gain_set_objective", "gain_set_success_rate",
                   "scenario", "variant", "slope_deg", "scenario_objective", "scenario_success_rate", "status",
                   "objective", "active_wheel_min_fz_n", "torque_rms_nm")
RESULTS_REQUIRED = ("gain_set", "rank", "gain_set_status", "gain_set_objective", "scenario", "variant", "slope_deg",
                    "status")


def _is_gain_label(name: str) -> bool:
    """A results.csv column that is a searched gain's label (``Kds``, not an element ``K0`` nor ``Kd0``)."""
    return name[:1] == "K" and not name[1:].isdigit() and not name[-1].isdigit()


def _sweep_gain_sets(path: str, labels: list[str]) -> tuple[list[str], dict]:
    """Per gain set of the sweep's results.csv at ``path``: its rank, status, objective, success rate, gains and
    per-scenario figures, read row by row (only ``RESULTS_COLUMNS`` and the gains), summed per gain set and
    scenario as they come. A nominal sweep's results.csv (no gain_set_success_rate, scenario_* columns) gets them
    from its rollouts: the share of ok rollouts, the mean objective.

    Memory: per gain set, (gain set, scenario) pair and rollout its figures (``GAIN_SET_BYTES``, ``CELL_BYTES``,
    ``ROLLOUT_BYTES``: a rollout's contact force and effort, for their means), within ``MEMORY_BUDGET_BYTES``,
    whatever the file's size.

    Args:
      path: results.csv.
      labels: the searched gains' labels (summary.json's dimensions); empty: the header's gain labels.

    Returns:
      (the labels, gain set -> its entry).

    Raises:
      ReportError: the file is larger than ``MAX_RESULTS_BYTES``, not UTF-8 CSV, has no rows, or holds more than
        ``MEMORY_BUDGET_BYTES`` of figures.
    """
    sets: dict = {}
    places: dict = {}  # (scenario, variant, slope_deg) as written -> its label
    cells = rollouts = cost = 0  # (gain set, scenario) pairs, rollouts, the bytes they hold (the budget's)
    try:
        with open(bounded(path, MAX_RESULTS_BYTES), newline="", encoding="utf-8") as handle:
            reader = csv.reader(handle)
            header = next(reader, [])
            index = {name: i for i, name in enumerate(header)}  # the last of a repeated name, as csv.DictReader
            missing = [n for n in RESULTS_REQUIRED if n not in index]
            if missing and header:
                raise ReportError(f"{path}: no column {', '.join(missing)} (the columns a sweep writes: "
                                  "docs/files.md)")
            labels = labels or [k for k in dict.fromkeys(header) if _is_gain_label(k)]
            picks = [(n, index[n]) for n in dict.fromkeys([*RESULTS_COLUMNS, *labels]) if n in index]

            def integer(r, column):
                try:
                    return int(r[column])
                except ValueError:
                    raise ReportError(f"{path}: line {reader.line_num}, column {column!r}: must be an integer, got "
                                      f"{r[column][:40]!r}") from None

            for row in reader:
                if not row:  # a blank line, skipped as csv.DictReader skips it
                    continue
                if len(row) < len(header):
                    raise ReportError(f"{path}: line {reader.line_num}: the row ends at column {len(row)} of "
                                      f"{len(header)}: no cell for column {header[len(row)]!r} (a truncated or "
                                      "edited file?)")
                if len(row) > len(header):
                    raise ReportError(f"{path}: line {reader.line_num}: {len(row)} cells, where the header (line 1) "
                                      f"names {len(header)} columns")
                r = {n: row[i] for n, i in picks}
                g = integer(r, "gain_set")
                entry = sets.get(g)
                if entry is None:
                    cost += GAIN_SET_BYTES
                    entry = sets[g] = {
                        "gain_set": g, "rank": integer(r, "rank"), "reference": r.get("reference") in ("1", "true", "True"),
                        "status": r["gain_set_status"], "objective": _float(r["gain_set_objective"]),
                        "success": _float(r.get("gain_set_success_rate")),
                        "gains": {k: _float(r[k]) for k in labels if k in r}, "scenarios": {}, "ok": 0, "rollouts": 0}
                place = (r["scenario"], r["variant"], r["slope_deg"])
                label = places.get(place)
                if label is None:
                    label = places[place] = replay.scenario_label(r["scenario"], r["variant"] or None,
                                                                  _float(r["slope_deg"]))
                s = entry["scenarios"].get(label)
                if s is None:
                    cells += 1
                    cost += CELL_BYTES
                    s = entry["scenarios"][label] = {
                        "ok": 0, "draws": 0, "objective": _float(r.get("scenario_objective")),
                        "success": _float(r.get("scenario_success_rate")), "objectives": array.array("d"),
                        "contact": array.array("d"), "effort": array.array("d")}
                rollouts += 1
                cost += ROLLOUT_BYTES
                if cost > MEMORY_BUDGET_BYTES:
                    raise ReportError(f"{path}: {len(sets)} gain sets, {cells} (gain set, scenario) pairs and "
                                      f"{rollouts} rollouts by line {reader.line_num}: more than the "
                                      f"{MEMORY_BUDGET_BYTES / 2**30:g} GiB a report holds ({GAIN_SET_BYTES} bytes a gain set, {CELL_BYTES} a pair, "
                                      f"{ROLLOUT_BYTES} a rollout)")
                ok = r["status"] == "ok"
                s["draws"] += 1
                s["ok"] += ok
                entry["rollouts"] += 1
                entry["ok"] += ok
                if not math.isfinite(s["objective"]):  # a nominal sweep's: the mean of its rollouts'
                    s["objectives"].append(_float(r.get("objective")))
                s["contact"].append(_float(r.get("active_wheel_min_fz_n")))
                s["effort"].append(_float(r.get("torque_rms_nm")))
    except (OSError, csv.Error, UnicodeDecodeError) as problem:
        raise ReportError(f"{path}: not a CSV table ({problem})") from None
    if not sets:
        raise ReportError(f"{path}: no rollout rows")
    for entry in sets.values():
        if not math.isfinite(entry["success"]):
            entry["success"] = entry["ok"] / entry["rollouts"]
        for s in entry["scenarios"].values():
            if not math.isfinite(s["success"]):
                s["success"] = s["ok"] / s["draws"]
            if not math.isfinite(s["objective"]):
                s["objective"] = _mean_finite(s["objectives"])
    return labels, sets


def _mean_finite(values):
    finite = [v for v in values if math.isfinite(v)]
    return sum(finite) / len(finite) if finite else math.nan


def _front_layout(sets: list[dict], scenario_labels: list[str], reference_name: str | None, wheeled: bool = True):
    """Objective against success rate, the active-wheel contact force (``wheeled``: a scenario drives on it)
    and effort; one point per gain set."""
    data = {"gain_set": [], "rank": [], "status": [], "colour": [], "gains": [], "kind": []}
    per = {c: {"": []} | {s: [] for s in scenario_labels} for c in ("objective", "success", "contact", "effort")}
    for e in sets:
        data["gain_set"].append(e["gain_set"])
        data["rank"].append(e["rank"])
        data["status"].append(e["status"])
        data["colour"].append(page_lib.status_colour(e["status"]))
        data["gains"].append(_gains_text(e["gains"]))
        data["kind"].append(f"reference {reference_name}" if e["reference"] else ("best" if e["rank"] == 1 else ""))
        scen = e["scenarios"]
        per["objective"][""].append(e["objective"])
        per["success"][""].append(e["success"])
        per["contact"][""].append(_mean_finite([v for s in scen.values() for v in s["contact"]]))
        per["effort"][""].append(_mean_finite([v for s in scen.values() for v in s["effort"]]))
        for label in scenario_labels:
            s = scen.get(label)
            per["objective"][label].append(s["objective"] if s else math.nan)
            per["success"][label].append(s["success"] if s else math.nan)
            per["contact"][label].append(_mean_finite(s["contact"]) if s else math.nan)
            per["effort"][label].append(_mean_finite(s["effort"]) if s else math.nan)
    for column, values in per.items():
        for label, v in values.items():
            data[f"{column}@{label}"] = [None if not math.isfinite(x) else x for x in v]
    source, view = page_lib.filtered_source(data, 0, switch=("objective", "success", "contact", "effort"))
    tooltips = [("gain set", "@gain_set @kind"), ("rank", "@rank"), ("status", "@status"),
                ("objective", "@objective{0.000}"), ("success rate", "@success{0.000}"),
                ("active-wheel contact force [N]", "@contact{0.0}"), ("effort [N m]", "@effort{0.00}"), ("gains", "@gains")]
    y_log = _all_positive(per["objective"][""])
    figures = []
    axes = [("success", "success rate (share of rollouts ok)", "objective vs success rate"),
            ("contact", "active-wheel contact force [N] (mean of each rollout's minimum)", "objective vs contact force"),
            ("effort", "effort: joint torque RMS [N m] (mean over rollouts)", "objective vs effort")]
    if not wheeled:  # no scenario drives on an active wheel: no contact force to plot
        axes.pop(1)
    for x, x_label, title in axes:
        fig = _figure(title, x_label, "objective (lower is better)", y_log=y_log, tooltips=tooltips,
                      x_log=x == "effort" and _all_positive(per["effort"][""]))
        legend = {"legend_group": "status"} if x == "success" else {}
        fig.scatter(x, "objective", source=source, view=view, size=7, fill_color="colour", line_color="colour",
                    fill_alpha=0.65, **legend)
        best = [i for i, e in enumerate(sets) if e["rank"] == 1 or e["reference"]]
        if best:
            fig.scatter(x, "objective", source=source, view=CDSView(filter=IndexFilter(best)), size=15,
                        marker="circle", fill_alpha=0, line_color="#000000", line_width=1.5)
        figures.append(fig)
    figures[0].legend.location = "top_right"  # high objective at full success: the emptiest corner
    figures[0].legend.label_text_font_size = "8pt"
    return gridplot([figures], toolbar_location="right")


def _label(entry: dict) -> str:
    """The scenario label (``replay.scenario_label``) of a document's entry: a failing draw, a per-scenario row,
    a rollout."""
    return replay.scenario_label(entry["scenario"], entry.get("variant"), entry.get("slope_deg", 0.0))


def _wilson_cell(ok: int, draws: int) -> str:
    low, high = wilson_interval(ok, draws)
    return f"{ok}/{draws} [{low:.2f}, {high:.2f}]"


def sweep_sections(folder: str) -> tuple[str, list[page_lib.Section]]:
    """(title, sections) of the sweep in ``folder`` (results.csv, summary.json).

    Args:
      folder: the run's output folder.

    Returns:
      (page title, ``report.html.Section`` list).

    Raises:
      ReportError: summary.json, results.csv or provenance.json is too large or unreadable, or results.csv has
        no rows.
    """
    summary = read_json(os.path.join(folder, "summary.json"))
    labels = [d["label"] for d in summary.get("dimensions", [])]
    results = os.path.join(folder, "results.csv")
    labels, sets = _sweep_gain_sets(results, labels)
    counted = sum(e["rollouts"] for e in sets.values())
    if isinstance(summary.get("rollouts"), int) and summary["rollouts"] != counted:
        raise ReportError(f"{results}: {counted} rollout rows, where summary.json counts {summary['rollouts']} (a "
                          "truncated or edited file?)")
    sets = sorted(sets.values(), key=lambda e: e["rank"])
    scen_labels = _scenario_labels(summary["scenarios"], summary.get("slopes_deg", []))
    reference = (summary.get("reference") or {}).get("name")
    statuses = [s for s in STATUSES if any(e["status"] == s for e in sets)]
    counts = summary.get("status_counts", {})
    best = summary.get("best") or {}
    intro = page_lib.table(
        ["gain sets", "rollouts", "scenarios", "draws per scenario", "aggregate", "best (rank 1)",
         "best objective", "best success rate", "gain sets at the success bound", "status counts (gain sets)"],
        [[summary.get("gain_sets"), summary.get("rollouts"), ", ".join(scen_labels),
          (summary.get("perturbations") or {}).get("samples", 1),
          _aggregate_text(summary.get("aggregate")), best.get("gain_set"), best.get("objective"),
          best.get("success_rate"),
          (f"{summary.get('gain_sets_meeting_min_success_rate')} (>= {summary.get('min_success_rate')})"
           if summary.get("min_success_rate") is not None else "-"),
          ", ".join(f"{k} {v}" for k, v in counts.items() if v)]])
    controls = page_lib.filter_controls(statuses, scen_labels, "a scenario puts its own objective, success rate "
                                        "and forces on the front")
    front = page_lib.Section(
        "Front", "<p>One point per gain set, coloured by its status (the worst over its rollouts). Drag to zoom or "
        "select (linked across the plots), scroll to zoom, hover for the gains; the ringed points are the "
        "best and the reference.</p>" + controls,
        (_front_layout(sets, scen_labels, reference,
                       any(sc["name"] == "wheeled_slope" for sc in summary["scenarios"])),))
    shown = [e for e in sets if e["rank"] <= TABLE_ROWS or e["reference"]]
    headers = ["rank", "gain set", "status", "objective", "success rate", *scen_labels, "gains"]
    body_rows = [[e["rank"], f"{e['gain_set']}" + (f" (reference {reference})" if e["reference"] else ""),
                  e["status"], e["objective"], e["success"],
                  *[(_wilson_cell(e["scenarios"][s]["ok"], e["scenarios"][s]["draws"])
                     if s in e["scenarios"] else "-") for s in scen_labels],
                  _gains_text(e["gains"])] for e in shown]
    column_data = [None] * 5 + [{"scenario-column": s} for s in scen_labels] + [None]
    success = page_lib.Section(
        "Success per scenario",
        f"<p>Each scenario's ok rollouts of its draws with the 95 % Wilson interval; the {min(TABLE_ROWS, len(sets))} "
        "best gain sets by rank and the reference. The filters above act here too.</p>",
        after='<div class="scroll">' + page_lib.table(
            headers, body_rows, table_id="success", row_data=[{"status": e["status"]} for e in shown],
            highlight=[e["rank"] == 1 for e in shown], column_data=column_data) + "</div>")
    if "failing_draws" in summary:
        failing = _failing_section(summary["failing_draws"], summary["scenarios"], summary.get("backend", "mujoco"),
                                   summary.get("controller", "tecvp"), "summary.json",
                                   {"best": "--gains best_gains.json",
                                    "reference": replay.reference_option(reference, summary.get("controller", "tecvp"))})
    else:
        failing = page_lib.Section("Failing draws", "<p>A nominal sweep (no perturbations): one rollout per gain set "
                                   "and scenario, whose status the table above shows.</p>")
    title = f"Sweep {summary.get('config', '')}"
    return title, [page_lib.Section("Run", intro), front, success, failing,
                   page_lib.provenance_section(provenance_records(folder))]


def _aggregate_text(aggregate: dict | None) -> str:
    if not aggregate:
        return "one nominal rollout per scenario"
    alpha, method = aggregate.get("alpha"), aggregate.get("method", "-")
    return method + (f" (alpha {alpha:g})" if alpha and method == "cvar" else "")


def _failing_rows(failing: list[dict], scenarios: list[dict], backend: str, controller: str,
                  perturbations_file: str, option: str) -> tuple[list[list], list[dict]]:
    """(rows, their filter data) of failing draws: scenario, draw, status and the replay line (run in the
    report's folder) of each."""
    rows, data = [], []
    for entry in failing:
        label = _label(entry)
        command = replay.replay_command(entry, scenarios[entry["scenario_index"]], backend, perturbations_file,
                                        option, controller)
        rows.append([label, entry["draw"], entry["status"], f'<code class="cmd">{page_lib.number(command)}</code>'])
        data.append({"status": entry["status"], "scenario": label})
    return rows, data


def _failing_section(failing: dict, scenarios: list[dict], backend: str, controller: str, perturbations_file: str,
                     options: dict) -> page_lib.Section:
    """The failing draws of each named gain set, one row per draw with the command that replays it (run in the
    report's folder)."""
    rows, data = [], []
    for key, option in options.items():
        mine, their_data = _failing_rows(failing.get(key, []), scenarios, backend, controller, perturbations_file,
                                         option)
        rows += [[key, *row] for row in mine]
        data += their_data
    names = " and the ".join(options)
    if not rows:
        return page_lib.Section("Failing draws", f"<p>None for the {names}: every one of their rollouts ended ok "
                                "(the success table above shows the other gain sets).</p>")
    return page_lib.Section(
        "Failing draws",
        f"<p>Each rollout of the {names} that did not end ok; the command, run in this folder, replays it with its "
        "plots and events.</p>",
        after='<div class="scroll">' + page_lib.table(["gain set", "scenario", "draw", "status", "replay"], rows,
                                                      table_id="failing", row_data=data, raw_columns=(4,)) + "</div>")


# ---------------------------------------------------------------- tune


def _histories(folder: str) -> dict[str, list[dict]]:
    out = {}
    for name in sorted(os.listdir(folder)):
        if name == "history.csv" or name.endswith("_history.csv"):
            for row in _csv_rows(os.path.join(folder, name), ("method", "iteration", "objective", "status"),
                                 ("iteration",)):
                out.setdefault(row["method"], []).append(row)
    return out


def _convergence_layout(histories: dict, candidates: list[dict], resampled: bool, chosen: str | None):
    colours = dict(zip(sorted(histories), Category10[10]))
    objective_values = [_float(r["objective"]) for rows in histories.values() for r in rows]
    objective_values += [c.get("objective") or math.nan for c in candidates]
    y_log = _all_positive(objective_values)
    tuning_label = "tuning objective (each iteration on its own draws)" if resampled else "tuning objective"
    title = "convergence on the validation draws" if candidates else "convergence (tuning objective)"
    fig = _figure(title, "iteration", "objective (lower is better)", y_log=y_log,
                  width=640, height=380, tooltips=[("", "@what"), ("iteration", "@iteration"),
                                                   ("objective", "@objective{0.000}"), ("status", "@status")])
    for method, rows in histories.items():
        src = ColumnDataSource({"iteration": [int(r["iteration"]) for r in rows],
                                "objective": [_float(r["objective"]) for r in rows],
                                "status": [r["status"] for r in rows],
                                "what": [f"{method}: {tuning_label}"] * len(rows)})
        fig.line("iteration", "objective", source=src, color=colours[method], line_dash="dashed", alpha=0.6,
                 legend_label=f"{method}: {tuning_label}")
        fig.scatter("iteration", "objective", source=src, color=colours[method], size=4, alpha=0.6)
    valid = [c for c in candidates if c.get("objective") is not None and c.get("iteration") is not None]
    if valid:
        valid.sort(key=lambda c: (c["iteration"], c["label"]))
        src = ColumnDataSource({"iteration": [c["iteration"] for c in valid],
                                "objective": [c["objective"] for c in valid],
                                "status": [c["status"] for c in valid],
                                "colour": [page_lib.status_colour(c["status"]) for c in valid],
                                "what": [f"{c['label']} on the validation draws" + (" (chosen)" if c["label"] == chosen
                                                                                   else "") for c in valid]})
        fig.scatter("iteration", "objective", source=src, size=12, fill_color="colour", line_color="#000000",
                    marker="diamond", legend_label="candidates on the validation draws (colour: status)")
        best, running = [], math.inf
        for c in valid:
            running = min(running, c["objective"])
            best.append(running)
        fig.step([c["iteration"] for c in valid], best, mode="after", color="#000000", line_width=2,
                 legend_label="best so far on the validation draws")
    legend = fig.legend[0]  # below the plot: the lines stay visible
    fig.center.remove(legend)
    fig.add_layout(legend, "below")
    legend.label_text_font_size = "8pt"
    fig.height += 90
    return gridplot([[fig]], toolbar_location="right")


def _population_layout(rows: list[dict]):
    data = {"iteration": [], "objective": [], "status": [], "colour": [], "method": [], "draws": [], "gains": []}
    labels = [k for k in rows[0] if k not in ("method", "iteration", "member", "draws", "objective", "status",
                                               "shortfall")]
    for r in rows:
        data["iteration"].append(int(r["iteration"]))
        data["objective"].append(_float(r["objective"]))
        data["status"].append(r["status"])
        data["colour"].append(page_lib.status_colour(r["status"]))
        data["method"].append(r["method"])
        data["draws"].append(int(r["draws"]))
        data["gains"].append(", ".join(f"{k} {_float(r[k]):.4g}" for k in labels))
    data["objective@"] = data["objective"]
    source, view = page_lib.filtered_source(data, 0, switch=("objective",))
    fig = _figure("every candidate of every iteration", "iteration", "objective on the draws it reached",
                  y_log=_all_positive(data["objective"]), width=640, height=380,
                  tooltips=[("method", "@method"), ("iteration", "@iteration"), ("status", "@status"),
                            ("objective", "@objective{0.000}"), ("draws reached", "@draws"), ("gains", "@gains")])
    fig.scatter("iteration", "objective", source=source, view=view, size=6, fill_color="colour", line_color="colour",
                alpha=0.6, legend_group="status")
    fig.legend.label_text_font_size = "8pt"
    return gridplot([[fig]], toolbar_location="right")


def tune_sections(folder: str) -> tuple[str, list[page_lib.Section]]:
    """(title, sections) of the tune in ``folder`` (best_gains.json, the histories, population.csv).

    Args:
      folder: the run's output folder.

    Returns:
      (page title, ``report.html.Section`` list).

    Raises:
      ReportError: a file of the tune is too large or unreadable.
    """
    doc = read_json(os.path.join(folder, "best_gains.json"))
    histories = _histories(folder)
    source = doc.get("source") or {}
    validation = doc.get("validation") or {}
    candidates = validation.get("candidates", [])
    resampled = _resampled(folder, doc)
    chosen = source.get("candidate")
    objective = doc.get("objective") or {}
    test = doc.get("test") or {}
    verdict = test.get("verdict")
    sections = []
    head = page_lib.table(
        ["config", "method", "rollouts used", "exported", "selected by", "objective (tuning draws)",
         "success rate (all rollouts)", "status"],
        [[source.get("config"), source.get("method"), source.get("rollouts_used"), chosen,
          source.get("selected_by"), objective.get("value"), objective.get("success_rate"), objective.get("status")]])
    if verdict:
        head = f'<p class="verdict{" met" if test.get("constraints_met") else ""}">{page_lib.number(verdict)}</p>' + head
    sections.append(page_lib.Section("Result", head))
    note = "<p>The dashed lines are each iteration's reported point on the draws it was evaluated on" + {
        True: ": under <code>resample: every_iteration</code> these are fresh draws every iteration, so the line "
              "does not compare iterations.",
        False: " (the same draws every iteration).", None: "."}[resampled]
    if candidates:
        note += (f" The diamonds are the candidates re-evaluated on the same {validation.get('samples')} validation "
                 f"draws (seed {validation.get('seed')}), which tuning never saw, at the iteration that proposed "
                 "each; the black steps are the best of them so far.</p>")
    else:
        note += ("</p><p class=\"note\">This tune has no validation draws (<code>tune.validation</code>): only the "
                 "tuning objective is plotted.</p>")
    sections.append(page_lib.Section("Convergence", note, (_convergence_layout(histories, candidates, resampled,
                                                                               chosen),)))
    population = os.path.join(folder, "population.csv")
    if os.path.lexists(population) and (pop_rows := _csv_rows(population, POPULATION_COLUMNS, ("iteration", "draws"))):
        statuses = [s for s in STATUSES if any(r["status"] == s for r in pop_rows)]
        sections.append(page_lib.Section(
            "Population", "<p>Every point each iteration asked for, on the draws its race let it reach (a point "
            "dropped at a rung has its objective on fewer draws).</p>" + page_lib.filter_controls(statuses),
            (_population_layout(pop_rows),)))
    else:
        sections.append(page_lib.Section("Population", "<p class=\"note\">population.csv is not in this folder (a "
                                         "tune before the population was recorded): only each iteration's reported "
                                         "point is plotted above.</p>"))
    if candidates:
        rows = [[c["label"], c.get("iteration"), c.get("tuning_objective"), c.get("objective"), c.get("success_rate"),
                 c.get("status"), c.get("routh_margin_tripod"),
                 wording.delay_margin_text(c.get("delay_margin_ms")) if c.get("finalist") else "not measured",
                 c.get("violation"), c.get("rank")] for c in candidates]
        sections.append(page_lib.Section("Candidates", page_lib.table(
            ["candidate", "iteration", "tuning objective", "validation objective", "worst scenario's success rate",
             "status", "Routh margin (tripod)", "delay margin", "violation", "rank"], rows,
            row_data=[{"status": c.get("status", "")} for c in candidates],
            highlight=[c["label"] == chosen for c in candidates])))
    constraints = doc.get("constraints")
    if constraints:
        names = {"min_success_rate": ("worst scenario's success rate", "success_rate"),
                 "min_routh_margin": ("Routh margin (tripod)", "routh_margin_tripod"),
                 "min_delay_margin_ms": ("delay margin [ms]", "delay_margin_ms")}
        rows = []
        for bound, limit in constraints.get("bounds", {}).items():
            if limit is None:
                continue
            label, value_key = names.get(bound, (bound, bound))
            shortfall = constraints.get("shortfalls", {}).get(bound)
            value = constraints.get("values", {}).get(value_key)
            if bound == "min_delay_margin_ms" and value is None:
                value = wording.NO_DELAY_MARGIN
            rows.append([label, f">= {limit:g}", value,
                         "yes" if shortfall is not None and shortfall <= 0 else "no"])
        sections.append(page_lib.Section(
            "Constraints", ("<p>Met: every constraint.</p>" if constraints.get("met")
                            else "<p class=\"verdict\">Not every constraint is met by the exported set.</p>")
            + page_lib.table(["constraint", "bound", "exported set", "met"], rows)))
    if test.get("scenarios"):
        bound = test.get("delay_bound_ms")
        rows = []
        for r in test["scenarios"]:
            label = r["scenario"]  # the test block's rows carry their scenario's label (selection.test_verdict)
            margin = r.get("nominal_delay_margin_ms")
            if margin is not None and bound is not None and margin >= bound:
                margin = f"{margin:g}+"
            elif margin is None and "nominal_delay_margin_ms" in r:
                margin = wording.NO_DELAY_MARGIN
            rows.append([label, f"{r.get('ok')}/{r.get('trials')}", r.get("success_rate"),
                         f"[{_float(r.get('wilson_low')):.3f}, {_float(r.get('wilson_high')):.3f}]",
                         r.get("success_met"), margin, r.get("delay_met")])
        sections.append(page_lib.Section(
            "Test", f"<p>Once, on {test.get('samples')} held-out test draws (seed {test.get('seed')}) that neither "
            f"tuning nor selection saw: worst scenario's success rate {page_lib.number(test.get('success_rate'))}, "
            "objective "
            f"{page_lib.number(test.get('objective'))}, status {page_lib.number(test.get('status'))}. Per scenario, "
            "the share of ok draws with its 95 % Wilson interval, and the nominal robot's delay margin"
            + (f" up to the bound, {bound:g} ms" if bound is not None else "") + ".</p>"
            + page_lib.table(["scenario", "ok", "success rate", "95 % interval", "met", "nominal delay margin [ms]",
                              "met"], rows) + _failures_table(test.get("failures") or [])))
    sections.append(page_lib.provenance_section(provenance_records(folder)))
    return f"Tune {source.get('config', '')}", sections


def _failures_table(found: list[dict]) -> str:
    """The Test section's table of the dominant failure of each scenario below the bound (best_gains.json's
    ``test.failures``): its status, how many test draws end so, the first events of one of them and its replay
    line (run in the tune's folder); nothing without any."""
    if not found:
        return ""
    rows = [[f["scenario"], f["status"], f"{f['count']} of {f['trials']}", f["draw"],
             "; ".join(failures.event_text(e) for e in f["events"]) or "no joint stop, slip or fall",
             f["replay_status"], f'<code class="cmd">{page_lib.number(f["replay"])}</code>'] for f in found]
    return ("<h3>Why the failing scenarios fail</h3><p>Each scenario below the bound: the status most of its failing "
            "test draws end in, and the events of its first draw that ends so, in order, run again on C MuJoCo "
            "(the line replays it with its plots and events; run it in this folder).</p>"
            + page_lib.table(["scenario", "dominant status", "test draws", "draw", "events, in order",
                              "status on C MuJoCo", "replay (run in this folder)"], rows, raw_columns=(6,)))


def _resampled(folder: str, doc: dict) -> bool | None:
    """Whether the tune drew fresh draws every iteration: best_gains.json's ``source.resample``, or (a tune
    that did not record it there) its report.md's line saying so; None when neither tells."""
    recorded = (doc.get("source") or {}).get("resample")
    if recorded is not None:
        return recorded == "every_iteration"
    path = os.path.join(folder, "report.md")
    if os.path.isfile(path):
        with open(bounded(path), encoding="utf-8", errors="replace") as handle:
            return "resample: every_iteration" in handle.read()
    return None


# ---------------------------------------------------------------- robustness and comparison


def _robustness_part(doc: dict, label: str, replay_prefix: str = "") -> list[page_lib.Section]:
    """The sections of one robustness document; its replay lines name ``replay_prefix``robustness.json."""
    per = doc.get("per_scenario", [])
    searched = bool(doc.get("gain_scan"))  # the stance-gain factor scan ran (a TeCVP gain set)
    rows, data = [], []
    for r in per:
        s = _label(r)
        rows.append([s, f"{r['ok']}/{r['draws']}", r["success_rate"],
                     f"[{r['success_rate_low95']:.3f}, {r['success_rate_high95']:.3f}]", r.get("x_rmse_m_cvar"),
                     r.get("z_rmse_m_cvar"), wording.delay_margin_text(r.get("delay_margin_ms")),
                     wording.gain_margin_text(r.get("gain_margin_low"), r.get("gain_margin_high"), searched)])
        data.append({"scenario": s})
    metrics = doc.get("metrics", {})
    summary = page_lib.table(
        ["gains", "success rate", "draws", "x RMS CVaR [m]", "objective CVaR", "nominal status",
         "delay margin", "gain margin", "Routh margin (tripod)"],
        [[label, doc.get("success_rate"), doc.get("samples"), metrics.get("x_rmse_m", {}).get("cvar"),
          metrics.get("objective", {}).get("cvar"), doc.get("nominal_status"),
          wording.delay_margin_text(doc.get("delay_margin_ms")),
          wording.gain_margin_text(doc.get("gain_margin_low"), doc.get("gain_margin_high"), searched),
          (doc.get("analytic") or {}).get("routh_margin_tripod")]])
    table = page_lib.table(["scenario", "ok", "success rate", "95 % Wilson interval", "x RMS CVaR [m]",
                            "z RMS CVaR [m]", "delay margin", "gain margin"], rows, row_data=data)
    plots = []
    if doc.get("delay_scan") or doc.get("gain_scan"):
        figs = []
        for key, x, x_label, title, x_log in (("delay_scan", "delay_ms", "added control delay [ms]",
                                               "nominal robot against delay", False),
                                              ("gain_scan", "factor", "every gain scaled by", "nominal robot against "
                                               "a gain factor", True)):
            scan = doc.get(key) or []
            if not scan:
                continue
            src = ColumnDataSource({x: [e[x] for e in scan], "objective": [e["objective"] for e in scan],
                                    "status": [e["status"] for e in scan],
                                    "colour": [page_lib.status_colour(e["status"]) for e in scan]})
            fig = _figure(title, x_label, "objective (worst scenario)",
                          y_log=_all_positive([e["objective"] for e in scan]), x_log=x_log, width=420, height=300,
                          tooltips=[(x_label, f"@{x}"), ("status", "@status"), ("objective", "@objective{0.000}")])
            fig.line(x, "objective", source=src, color="#555555")
            fig.scatter(x, "objective", source=src, size=8, fill_color="colour", line_color="colour")
            figs.append(fig)
        plots.append(gridplot([figs], toolbar_location="right"))
    failing_rows, failing_data = _failing_rows(doc.get("failing_draws", []), doc["scenarios"], doc["backend"],
                                               doc.get("controller", "tecvp"), replay_prefix + "robustness.json",
                                               replay.gains_option(doc["gains_file"]))
    failing = ("<p>none: every draw ended ok</p>" if not failing_rows else
               '<div class="scroll">' + page_lib.table(["scenario", "draw", "status", "replay (run in this folder)"],
                                                       failing_rows, row_data=failing_data, raw_columns=(3,))
               + "</div>")
    return [page_lib.Section(f"{label}: success per scenario", summary + table, tuple(plots)),
            page_lib.Section(f"{label}: failing draws", failing)]


def robustness_sections(folder: str) -> tuple[str, list[page_lib.Section]]:
    """(title, sections) of the robustness run in ``folder`` (one gains file).

    Args:
      folder: the run's output folder.

    Returns:
      (page title, ``report.html.Section`` list).

    Raises:
      ReportError: robustness.json or provenance.json is too large or unreadable.
    """
    doc = read_json(os.path.join(folder, "robustness.json"))
    # the gains' label, as the run recorded it (never the folder's name: a run builds its page in a temporary folder)
    label = str(doc.get("label") or os.path.splitext(os.path.basename(str(doc.get("gains_file", ""))))[0])
    statuses = [s for s in STATUSES if s == "ok" or any(e["status"] == s for e in doc.get("failing_draws", []))]
    scen = [_label(r) for r in doc.get("per_scenario", [])]
    controls = page_lib.Section("Filters", page_lib.filter_controls(statuses, scen))
    return (f"Robustness of {label} ({doc.get('config', '')})",
            [controls, *_robustness_part(doc, label), page_lib.provenance_section(provenance_records(folder))])


def comparison_sections(folder: str) -> tuple[str, list[page_lib.Section]]:
    """(title, sections) of a comparison in ``folder``: the table of gains files, then each one's robustness.

    Args:
      folder: the run's output folder.

    Returns:
      (page title, ``report.html.Section`` list).

    Raises:
      ReportError: comparison.json, a robustness.json or provenance.json is too large or unreadable.
    """
    comp = read_json(os.path.join(folder, "comparison.json"))
    rows = comp.get("rows", [])
    searched = comp.get("controller") != "vmc"  # a comparison before the controller was recorded: TeCVP's scan ran
    table_rows = [[r["label"], r.get("success_rate"), r.get("x_rmse_m_cvar"), r.get("z_rmse_m_cvar"),
                   r.get("objective_cvar"), wording.delay_margin_text(r.get("delay_margin_ms")),
                   wording.gain_margin_text(r.get("gain_margin_low"), r.get("gain_margin_high"), searched),
                   r.get("nominal_status"), len(r.get("failing_draws", []))] for r in rows]
    overview = page_lib.table(["gains", "success rate", "x RMS CVaR [m]", "z RMS CVaR [m]", "objective CVaR",
                               "delay margin", "gain margin", "nominal status", "failing draws"], table_rows)
    docs, scen = {}, []
    for r in rows:
        path = os.path.join(folder, r["label"], "robustness.json")
        if os.path.isfile(path):
            docs[r["label"]] = read_json(path)
            for e in docs[r["label"]].get("per_scenario", []):
                s = _label(e)
                if s not in scen:
                    scen.append(s)
    plots = ()
    if docs:
        factors = [(s, label) for s in scen for label in docs]
        values, colours, lows, highs = [], [], [], []
        palette = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"]
        for s, label in factors:
            entry = next((e for e in docs[label].get("per_scenario", [])
                          if _label(e) == s), None)
            values.append(entry["success_rate"] if entry else math.nan)
            lows.append(entry["success_rate_low95"] if entry else math.nan)
            highs.append(entry["success_rate_high95"] if entry else math.nan)
            colours.append(palette[list(docs).index(label) % len(palette)])
        src = ColumnDataSource({"x": factors, "success": values, "low": lows, "high": highs, "colour": colours,
                                "label": [f[1] for f in factors], "scenario": [f[0] for f in factors]})
        fig = _figure("success rate per scenario, with 95 % Wilson intervals", "", "success rate", width=1180,
                      height=380, tooltips=[("scenario", "@scenario"), ("gains", "@label"),
                                            ("success rate", "@success{0.000}"), ("95 %", "[@low{0.000}, @high{0.000}]")],
                      x_range=FactorRange(*factors))
        fig.xaxis.major_label_orientation = 1.0
        fig.vbar(x="x", top="success", width=0.8, source=src, fill_color="colour", line_color="colour", alpha=0.8)
        fig.segment(x0="x", x1="x", y0="low", y1="high", source=src, color="#000000")
        fig.y_range.start = max(0.0, min([v for v in lows if math.isfinite(v)] or [0.0]) - 0.05)
        plots = (gridplot([[fig]], toolbar_location="right"),)
    statuses = ["ok", *[s for s in STATUSES[1:] if any(e["status"] == s for d in docs.values()
                                                             for e in d.get("failing_draws", []))]]
    sections = [page_lib.Section("Comparison", f"<p>{comp.get('samples')} draws (seed "
                                 f"{(comp.get('perturbations') or {}).get('seed')}) of config "
                                 f"<code>{page_lib.number(comp.get('config'))}</code> for every gains file.</p>"
                                 + overview, plots),
                page_lib.Section("Filters", page_lib.filter_controls(statuses, scen))]
    for label, doc in docs.items():
        sections += _robustness_part(doc, label, replay_prefix=f"{label}/")
    sections.append(page_lib.provenance_section(provenance_records(folder)))
    return f"Robustness comparison ({comp.get('config', '')})", sections


def compare_sections(folder: str) -> tuple[str, list[page_lib.Section]]:
    """(title, sections) of ``tecvp compare``'s compare.json in ``folder``.

    The gains element by element against the reference, then both re-simulated.

    Args:
      folder: the run's output folder.

    Returns:
      (page title, ``report.html.Section`` list).

    Raises:
      ReportError: compare.json or provenance.json is too large or unreadable.
    """
    doc = read_json(os.path.join(folder, COMPARE_JSON))
    ref = doc.get("reference", "reference")
    elements = doc.get("elements", [])
    sections = [page_lib.Section(
        "Gains", f"<p>{page_lib.number(os.path.basename(str(doc.get('file', ''))))} against <code>"
        f"{page_lib.number(ref)}</code>, element by element (robot {page_lib.number((doc.get('robot') or {}).get('name'))}"
        f", backend {page_lib.number(doc.get('backend'))}).</p>"
        + page_lib.table(["gain", "file", str(ref), "ratio file/reference"],
                         [[e["gain"], e["file"], e["reference"], e["ratio"]] for e in elements]))]
    for res in doc.get("results", []):
        mine, theirs = res["rollouts"]
        factors, values, colours, statuses = [], [], [], []
        rows = []
        for a, b in zip(mine, theirs):
            label = _label(a)
            if a.get("draw") is not None:  # perturbed (compare --perturbations): one bar per draw
                label += f", draw {a['draw']}"
            for who, r, colour in (("file", a, "#1f77b4"), (str(ref), b, "#ff7f0e")):
                factors.append((label, who))
                values.append(r.get("objective"))
                colours.append(colour)
                statuses.append(r.get("status"))
                rows.append([label, who, r.get("status"), r.get("objective"), r.get("x_rmse_m"), r.get("z_rmse_m"),
                             r.get("pitch_max_abs_rad"), r.get("roll_max_abs_rad"), r.get("active_wheel_min_fz_n"),
                             r.get("survival_fraction")])
        src = ColumnDataSource({"x": factors, "objective": values, "colour": colours, "status": statuses,
                                "who": [f[1] for f in factors], "scenario": [f[0] for f in factors]})
        fig = _figure(f"objective per rollout, {res.get('slopes')} slopes", "", "objective (lower is better)",
                      width=1180, height=340, x_range=FactorRange(*factors),
                      tooltips=[("scenario", "@scenario"), ("gains", "@who"), ("status", "@status"),
                                ("objective", "@objective{0.000}")])
        fig.vbar(x="x", top="objective", width=0.8, source=src, fill_color="colour", line_color="colour")
        fig.xaxis.major_label_orientation = 1.0
        fig.y_range.start = 0
        objective = res.get("objective") or [None, None]
        status = res.get("status") or [None, None]
        sections.append(page_lib.Section(
            f"Re-simulated on the {res.get('slopes')} slopes",
            f"<p>Slopes {page_lib.number(res.get('slopes_deg'))} deg: objective {page_lib.number(objective[0])} "
            f"({page_lib.number(status[0])}) against {page_lib.number(objective[1])} ({page_lib.number(status[1])}) "
            f"for <code>{page_lib.number(ref)}</code>.</p>",
            (gridplot([[fig]], toolbar_location="right"),),
            page_lib.table(["scenario", "gains", "status", "objective", "x RMS [m]", "z RMS [m]", "pitch max [rad]",
                            "roll max [rad]", "active wheel min force [N]", "survival"], rows)))
    sections.append(page_lib.provenance_section(provenance_records(folder)))
    return f"Compare {os.path.basename(str(doc.get('file', '')))} with {ref}", sections


_BUILDERS = {"sweep": sweep_sections, "tune": tune_sections, "robustness": robustness_sections,
             "comparison": comparison_sections, "compare": compare_sections}


# under the title (not the folder's name: a run writes its page in a temporary folder that is renamed after)
_SUBTITLES = {"sweep": "tecvp sweep: every gain set on every scenario and draw, ranked",
              "tune": "tecvp tune: the search, the choice on the validation draws, the test",
              "robustness": "tecvp robustness: one gains file under perturbations",
              "comparison": "tecvp robustness: gains files side by side on the same draws",
              "compare": "tecvp compare: a gains file beside a reference, both re-simulated"}


def page_name(kind: str) -> str:
    """The file a report of ``kind`` goes to: compare.html beside compare.md, report.html beside report.md.

    Args:
      kind: one of ``KINDS``.

    Returns:
      The file name.
    """
    return COMPARE_HTML if kind == "compare" else REPORT


def write(folder: str, kind: str | None = None) -> str:
    """Write the report of the run of ``kind`` in ``folder``: report.html, or compare.html for compare.json.

    Args:
      folder: the run's output folder.
      kind: one of ``KINDS``; None: ``kind_of(folder)``.

    Returns:
      The path written.

    Raises:
      ReportError: no known run in ``folder``, or a file of it unreadable or not what its run writes.
    """
    kind = kind or kind_of(folder)
    try:
        title, sections = _BUILDERS[kind](folder)
    except (KeyError, TypeError, IndexError, AttributeError, ValueError) as problem:
        if isinstance(problem, ReportError):
            raise
        raise ReportError(f"{folder}: its {kind} files lack what a report needs ({type(problem).__name__}: "
                          f"{problem})") from None
    path = os.path.join(folder, page_name(kind))
    page_lib.write_page(path, title, sections,
                        subtitle=_SUBTITLES[kind])
    return path
