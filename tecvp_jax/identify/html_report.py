"""report.html of ``tecvp identify``, built from the folder's files alone (identified.json, fit_traces.csv or
fit.png, provenance.json), offline like every report (``report/html.py``):

- the parameters: value, 95 % interval, nominal, the change from the nominal (relative only where the nominal
  is not 0), the search range;
- the intervals: one small plot per parameter, its fitted value with the 95 % interval beside the nominal;
- the latency profile: the cost with the other parameters fitted at each latency;
- the correlation of the fitted parameters (identified.json's ``correlation``, where recorded);
- the fit: each log's held-out window, logged against the nominal and the fitted model (fit_traces.csv; a
  folder without it shows fit.png);
- the residuals before and after, in all and per log; the provenance.
"""

from __future__ import annotations

import csv
import os

from bokeh.layouts import gridplot
from bokeh.models import ColumnDataSource, LinearColorMapper
from bokeh.plotting import figure

from tecvp_jax.identify import export
from tecvp_jax.report import html as page_lib
from tecvp_jax.store import identified_io
from tecvp_jax.tuning import html_reports

__all__ = ["REPORT", "MAX_BYTES", "ReportError", "parameter_rows", "sections", "write", "is_identify_folder"]

REPORT = html_reports.REPORT
MAX_BYTES = 256 * 2 ** 20  # identified.json or fit_traces.csv larger than this is refused before it is read


ReportError = html_reports.ReportError  # one error for every report, caught once by tecvp report


def _read_json(path: str) -> dict:
    """identified.json at ``path``: bounded and strict (``html_reports.read_json``), checked as a config checks it
    (``identified_io.check_identified``), with a ``parameters`` mapping; else one ``ReportError`` line."""
    doc = identified_io.check_identified(html_reports.read_json(path, MAX_BYTES), path, ReportError)
    if not isinstance(doc.get("parameters"), dict):
        raise ReportError(f"{path}: not an identified.json (no parameters object)")
    return doc


def parameter_rows(doc: dict) -> list[list]:
    """The parameter table's rows.

    Args:
      doc: an identified.json document.

    Returns:
      Per parameter: key, value, low95, high95, nominal, change (value - nominal), relative change (text in %, None
      where the nominal is 0 or the key was not identified), identifiable, search range (text).
    """
    rows = []
    for key, p in doc["parameters"].items():
        value, nominal = p.get("value"), p.get("nominal")
        change = value - nominal if value is not None and nominal is not None else None
        relative = change / abs(nominal) if change is not None and nominal not in (None, 0, 0.0) else None
        search = p.get("search_range")
        rows.append([key, value, p.get("low95"), p.get("high95"), nominal, change,
                     None if relative is None else f"{100 * relative:+.3g} %", p.get("identifiable"),
                     f"[{search[0]:g}, {search[1]:g}]" if search else None])
    return rows


def _interval_plots(doc: dict):
    figs = []
    for key, p in doc["parameters"].items():
        if not p.get("identifiable") or p.get("value") is None or key == "latency_steps":
            continue
        value, low, high, nominal = p["value"], p["low95"], p["high95"], p.get("nominal")
        span = max(high - low, abs(value - (nominal if nominal is not None else value)), 1e-12)
        fig = figure(title=key, width=280, height=130, y_range=(-1, 1), tools="pan,wheel_zoom,reset,save",
                     x_axis_label="value", toolbar_location=None,
                     x_range=(min(low, nominal if nominal is not None else low) - 0.4 * span,
                              max(high, nominal if nominal is not None else high) + 0.4 * span))
        fig.yaxis.visible = False
        fig.ygrid.visible = False
        fig.hbar(y=[0], left=[low], right=[high], height=0.5, fill_color="#1f77b4", fill_alpha=0.35,
                 line_color="#1f77b4")
        fig.scatter([value], [0], size=9, color="#1f77b4")
        if nominal is not None:
            fig.scatter([nominal], [0], size=10, marker="x", line_width=2, color="#d62728")
        figs.append(fig)
    if not figs:
        return None
    return gridplot([figs[i:i + 4] for i in range(0, len(figs), 4)], toolbar_location=None)


def _latency_plot(doc: dict):
    latency = doc["parameters"].get("latency_steps")
    if not latency or not latency.get("profile_cost"):
        return None
    prof = latency["profile_cost"]
    keys = sorted(int(k) for k in prof)
    src = ColumnDataSource({"latency": keys, "cost": [prof[str(k)] for k in keys]})
    fig = figure(title="latency profile: the other parameters fitted at each latency", width=520, height=300,
                 y_axis_type="log", x_axis_label="latency [control periods of the robot]",
                 y_axis_label="cost (sum of squared scaled residuals)", tools="pan,wheel_zoom,box_zoom,reset,save",
                 tooltips=[("latency [steps]", "@latency"), ("cost", "@cost{0.000}")])
    fig.line("latency", "cost", source=src)
    fig.scatter("latency", "cost", source=src, size=8)
    if latency.get("value") is not None:
        fig.scatter([latency["value"]], [prof[str(latency["value"])]], size=14, fill_alpha=0, line_color="#000000",
                    line_width=2, legend_label=f"chosen: {latency['value']} steps")
        fig.legend.location = "bottom_right"
    fig.toolbar.logo = None
    return fig


def _correlation_plot(doc: dict):
    corr = doc.get("correlation")
    if not corr:
        return None
    keys, matrix = corr["keys"], corr["matrix"]
    xs, ys, vs, texts = [], [], [], []
    for i, a in enumerate(keys):
        for j, b in enumerate(keys):
            xs.append(b)
            ys.append(a)
            vs.append(matrix[i][j])
            texts.append(f"{matrix[i][j]:+.2f}")
    src = ColumnDataSource({"x": xs, "y": ys, "v": vs, "text": texts})
    fig = figure(title="correlation of the fitted parameters", x_range=keys, y_range=list(reversed(keys)),
                 width=120 + 90 * len(keys), height=100 + 60 * len(keys), tools="save",
                 tooltips=[("", "@y / @x"), ("correlation", "@v{+0.000}")], toolbar_location=None)
    fig.rect("x", "y", 1, 1, source=src, line_color=None,
             fill_color={"field": "v", "transform": LinearColorMapper(palette="RdBu11", low=-1, high=1)})
    fig.text("x", "y", text="text", source=src, text_align="center", text_baseline="middle", text_font_size="9pt")
    fig.xaxis.major_label_orientation = 0.7
    return fig


def _trace_plots(folder: str):
    path = os.path.join(folder, export.TRACES)
    if not os.path.isfile(path):
        return None
    with open(html_reports.bounded(path, MAX_BYTES), newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        return None
    channels = [c[:-len(" | logged")] for c in rows[0] if c.endswith(" | logged")]
    logs: dict = {}
    for r in rows:
        logs.setdefault(r["log"], []).append(r)
    grid = []
    for name, entries in logs.items():
        line, x_range = [], None
        t = [float(r["time_s"]) for r in entries]
        for channel in channels:
            data = {"t": t, **{s: [float(r[f"{channel} | {s}"]) for r in entries] for s in export.TRACE_SERIES}}
            src = ColumnDataSource(data)
            fig = figure(title=f"{name}: {channel}", width=300, height=220, x_axis_label="time [s]",
                         tools="pan,wheel_zoom,box_zoom,reset,save", tooltips=[("t [s]", "@t{0.000}"),
                                                                          ("logged", "@logged"),
                                                                          ("nominal", "@nominal"),
                                                                          ("fitted", "@fitted")],
                         **({"x_range": x_range} if x_range is not None else {}))
            x_range = fig.x_range
            fig.scatter("t", "logged", source=src, size=3, color="#000000", legend_label="logged")
            fig.line("t", "nominal", source=src, color="#d62728", legend_label="nominal model")
            fig.line("t", "fitted", source=src, color="#1f77b4", legend_label="fitted model")
            fig.legend.label_text_font_size = "7pt"
            fig.legend.background_fill_alpha = 0.5
            fig.title.text_font_size = "8pt"
            line.append(fig)
        grid.append(line)
    return gridplot(grid, toolbar_location="right")


def sections(folder: str) -> tuple[str, list[page_lib.Section]]:
    """(title, sections) of the identification in ``folder``.

    Args:
      folder: a tecvp identify output folder.

    Returns:
      (page title, ``report.html.Section`` list).

    Raises:
      ReportError: identified.json or provenance.json is too large or unreadable, fit_traces.csv is too large,
        or identified.json has no parameters object.
    """
    doc = _read_json(os.path.join(folder, "identified.json"))
    headers = ["key", "value", "low 95 %", "high 95 %", "nominal", "change", "relative change", "identifiable",
               "search range"]
    rows = parameter_rows(doc)
    out = [page_lib.Section(
        "Parameters", "<p>The change is the value less the nominal; it is given relative to the nominal only "
        "where the nominal is not 0 (a payload's nominal is 0 kg).</p>" + page_lib.table(headers, rows))]
    intervals = _interval_plots(doc)
    if intervals is not None:
        out.append(page_lib.Section("Intervals", "<p>Each fitted value with its 95 % interval (blue) beside the "
                                    "nominal (red cross).</p>", (intervals,)))
    latency = _latency_plot(doc)
    if latency is not None:
        out.append(page_lib.Section("Latency profile", "", (latency,)))
    corr = _correlation_plot(doc)
    if corr is not None:
        out.append(page_lib.Section("Correlation", f"<p>{page_lib.number(doc['correlation'].get('from'))}.</p>",
                                    (corr,)))
    traces = _trace_plots(folder)
    fit_intro = "<p>Each log's held-out window (never fitted), replayed from the logged state.</p>"
    if traces is not None:
        out.append(page_lib.Section("Fit", fit_intro, (traces,)))
    else:
        out.append(page_lib.Section("Fit", fit_intro + (page_lib.png_image(os.path.join(folder, "fit.png"), "fit")
                                                        or "<p>no fit traces in this folder</p>")))
    r = doc.get("residual", {})
    res_rows = [["all logs", r.get("fitted", {}).get("before"), r.get("fitted", {}).get("after"),
                 r.get("held_out", {}).get("before"), r.get("held_out", {}).get("after")]]
    for log in doc.get("logs", []):
        rms = log.get("residual_rms", {})
        res_rows.append([os.path.basename(str(log.get("path"))), rms.get("fitted_before"), rms.get("fitted_after"),
                         rms.get("held_out_before"), rms.get("held_out_after")])
    warnings = "".join(f"<li>{page_lib.number(w)}</li>" for w in doc.get("warnings", []))
    out.append(page_lib.Section(
        "Residuals", f"<p>{page_lib.number(r.get('units', ''))}; nominal model, then fitted.</p>"
        + page_lib.table(["", "fitted windows, nominal", "fitted windows, fitted", "held-out, nominal",
                          "held-out, fitted"], res_rows)
        + (f"<p>Warnings:</p><ul>{warnings}</ul>" if warnings else "")))
    records = html_reports.provenance_records(folder)
    out.append(page_lib.provenance_section(records))
    return "Identification: " + ", ".join(doc.get("asked", [])), out


def write(folder: str) -> str:
    """Write ``folder``/report.html for the identification in it.

    Args:
      folder: a tecvp identify output folder.

    Returns:
      The path written.

    Raises:
      ReportError: no identified.json in ``folder``, or a file of it not what tecvp identify writes.
    """
    try:
        title, parts = sections(folder)
    except (KeyError, TypeError, IndexError, AttributeError) as problem:
        raise ReportError(f"{folder}: its identify files lack what a report needs ({type(problem).__name__}: "
                          f"{problem})") from None
    path = os.path.join(folder, REPORT)
    page_lib.write_page(path, title, parts, subtitle="tecvp identify: perturbation keys fitted to robot logs")
    return path


def is_identify_folder(folder: str) -> bool:
    """Whether ``folder`` holds a tecvp identify result (identified.json).

    Args:
      folder: a folder.

    Returns:
      True where ``folder``/identified.json is a file.
    """
    return os.path.isfile(os.path.join(folder, "identified.json"))
