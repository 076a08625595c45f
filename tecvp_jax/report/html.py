"""report.html: one self-contained page that a browser opens offline.

A page is a title, sections and the run's provenance. A section holds HTML (text, tables) and Bokeh layouts.
The page requests nothing from any server:
- BokehJS (the installed bokeh's ``bokeh.min.js``) is inlined gzip-compressed and base64-encoded;
- the browser unpacks it with ``DecompressionStream`` (Chromium 80, Firefox 113, Safari 16.4 and later);
- each layout is embedded from its ``bokeh.embed.json_item`` document.

Once every plot is drawn, the page sets ``data-rendered="yes"`` on ``<body>``; a failure sets
``data-rendered="error"`` and shows the message at the top of the page. The browser tests wait for one of the two.

Status colours, the table and filter markup, and the page's filter script are shared by every kind of run
(``tuning/html_reports.py``, ``identify/html_report.py``).
"""

from __future__ import annotations

import base64
import functools
import gzip
import html
import json
import math
import os
import re
from typing import NamedTuple, Sequence

import bokeh
from bokeh.embed import json_item
from bokeh.models import BooleanFilter, CDSView, ColumnDataSource
from bokeh.util.paths import bokehjs_path

from tecvp_jax.report.statuses import OTHER_COLOUR, STATUS_COLOURS, status_colour  # noqa: F401 (re-exported)
from tecvp_jax.store.atomic import atomic_text

__all__ = ["Section", "STATUS_COLOURS", "status_colour", "table", "number", "filter_controls", "filtered_source", "provenance_section",
           "page", "write_page", "png_image"]


class Section(NamedTuple):
    """One part of a page.

    Attributes:
      title: the section's heading (plain text).
      body: HTML placed under the heading, before the plots (already escaped where it holds user text).
      plots: Bokeh layouts (``bokeh.models.LayoutDOM``), drawn in order under ``body``.
      after: HTML placed after the plots.
    """

    title: str
    body: str = ""
    plots: tuple = ()
    after: str = ""


def number(value, digits: int = 4) -> str:
    """``value`` for a table cell: ``digits`` significant digits; ``-`` for None or NaN; text unchanged."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "-" if not math.isfinite(value) else f"{value:.{digits}g}"
    return html.escape(str(value))


def table(headers: Sequence[str], rows: Sequence[Sequence], *, table_id: str | None = None,
          row_data: Sequence[dict] | None = None, highlight: Sequence[bool] | None = None,
          raw_columns: Sequence[int] = (), column_data: Sequence[dict | None] | None = None) -> str:
    """An HTML table.

    Args:
      headers: column headings (plain text, escaped here).
      rows: one sequence of cells per row; each cell goes through ``number`` unless its column is in
        ``raw_columns`` (HTML already built by the caller).
      table_id: the table's ``id`` (the filters find their rows by it).
      row_data: per row, ``data-*`` attributes (``{"status": "ok", "scenario": "tripod 0 deg"}``) that the page's
        filters match.
      highlight: per row, whether it is shown in bold (the chosen or best row).
      raw_columns: the columns whose cells are HTML already.
      column_data: per column, ``data-*`` attributes of its heading and cells (``{"scenario-column": label}``: the
        scenario menu hides the column unless it chooses ``label``), or None.

    Returns:
      The ``<table>`` markup.
    """
    def cell_attrs(j):
        data = column_data[j] if column_data is not None else None
        return "".join(f' data-{k}="{html.escape(str(v), quote=True)}"' for k, v in (data or {}).items())

    head = "".join(f"<th{cell_attrs(j)}>{html.escape(h)}</th>" for j, h in enumerate(headers))
    body = []
    for i, row in enumerate(rows):
        attrs = ""
        if row_data is not None:
            attrs = "".join(f' data-{k}="{html.escape(str(v), quote=True)}"' for k, v in row_data[i].items())
        if highlight is not None and highlight[i]:
            attrs += ' class="chosen"'
        cells = "".join(f"<td{cell_attrs(j)}>{c if j in raw_columns else number(c)}</td>" for j, c in enumerate(row))
        body.append(f"<tr{attrs}>{cells}</tr>")
    ident = f' id="{html.escape(table_id, quote=True)}"' if table_id else ""
    return f'<table{ident}><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>'


def filter_controls(statuses: Sequence[str], scenarios: Sequence[str] = (), note: str = "") -> str:
    """Check boxes for the statuses and a scenario menu that filter the page.

    They hide the table rows that do not match (``data-status``, ``data-scenario``; a cell with
    ``data-scenario-column`` is hidden unless its scenario is chosen) and the plotted points that do not match
    (``filtered_source``).

    Args:
      statuses: the status labels, one check box each (all checked), with its ``status_colour``.
      scenarios: the scenario labels of the menu (none: no menu).
      note: plain text shown after the controls.

    Returns:
      The ``<div class="filters">`` markup.
    """
    boxes = "".join(
        f'<label><input type="checkbox" class="status-filter" value="{html.escape(s, quote=True)}" checked> '
        f'<span class="swatch" style="background:{status_colour(s)}"></span>{html.escape(s)}</label> '
        for s in statuses)
    menu = ""
    if scenarios:
        options = "".join(f'<option value="{html.escape(s, quote=True)}">{html.escape(s)}</option>' for s in scenarios)
        menu = (f' <label>scenario <select id="scenario-filter"><option value="">all scenarios</option>{options}'
                f'</select></label>')
    extra = f' <span class="note">{html.escape(note)}</span>' if note else ""
    return f'<div class="filters">status {boxes}{menu}{extra}</div>'


def filtered_source(data: dict, k: int, switch: Sequence[str] = ()):
    """The ``ColumnDataSource`` number ``k`` of a layout that the page's filters act on, and its view.

    Args:
      data: columns; ``status`` (one rollout status per point) is required. For each name c in ``switch``,
        ``c@`` holds the values over all scenarios and ``c@<scenario label>`` those of one scenario: the page
        copies the chosen one into ``c`` (so plot ``c``).
      k: the source's number in its layout (0, 1, ...: the page looks them up by the names ``points-k``).
      switch: the switched column names.

    Returns:
      (source, view): a glyph drawn with ``source=source, view=view`` shows only the points whose status is
      checked.
    """
    columns = dict(data)
    for c in switch:
        columns[c] = list(columns[c + "@"])
    source = ColumnDataSource(columns, name=f"points-{k}", tags=list(switch))
    view = CDSView(filter=BooleanFilter([True] * len(columns["status"]), name=f"filter-{k}"))
    return source, view


def provenance_section(records: Sequence[dict]) -> Section:
    """The run's provenance as a section: one table row per record.

    Args:
      records: provenance.json's records, newest last.

    Returns:
      The "Provenance" section: created, config, command, robot, config hash, seed, backend, machine and
      versions of each record (or a line saying there is none).
    """
    rows = []
    for r in records:
        robot = r.get("robot") or {}
        versions = r.get("versions") or {}
        rows.append([r.get("created"), r.get("config"), r.get("command"),
                     f"{robot.get('name', '-')} ({str(robot.get('sha256', ''))[:12]})" if robot else "-",
                     str(r.get("config_sha256") or "")[:12] or None, r.get("seed"), r.get("backend"),
                     r.get("machine"), ", ".join(f"{k} {v}" for k, v in versions.items() if k != "xla_flags")])
    headers = ["created", "config", "command", "robot (sha256)", "config sha256", "seed", "backend", "machine",
               "versions"]
    return Section("Provenance", table(headers, rows) if rows else "<p>no provenance record in this folder</p>")


def png_image(path: str, alt: str) -> str:
    """An ``<img>`` holding the PNG at ``path`` inline (a data URL), or an empty string if it is absent."""
    if not os.path.isfile(path):
        return ""
    with open(path, "rb") as handle:
        data = base64.b64encode(handle.read()).decode("ascii")
    return f'<img alt="{html.escape(alt, quote=True)}" src="data:image/png;base64,{data}">'


@functools.lru_cache(maxsize=1)
def _bokehjs_packed() -> tuple[str, str]:
    """(bokeh version, base64 of gzip(bokeh.min.js)); gzip with mtime 0, so the same bokeh gives the same bytes."""
    with open(os.path.join(str(bokehjs_path()), "js", "bokeh.min.js"), "rb") as handle:
        raw = handle.read()
    return bokeh.__version__, base64.b64encode(gzip.compress(raw, 9, mtime=0)).decode("ascii")


def _plot_items(sections: Sequence[Section]) -> tuple[list[str], dict]:
    """(per section, the ``<div>`` of its plots; {div id: json_item}). Ids count from 0 in page order, and
    Bokeh's model ids are the same in every process for the same page (its simple ids, renumbered here)."""
    divs, items, k = [], {}, 0
    for section in sections:
        parts = []
        for layout in section.plots:
            ident = f"plot{k}"
            items[ident] = json_item(layout, ident)
            parts.append(f'<div class="plot" id="{ident}"></div>')
            k += 1
        divs.append("".join(parts))
    return divs, _renumbered(items)


def _renumbered(items: dict) -> dict:
    """``items`` with Bokeh's ids (``p1234``: a process-wide counter) replaced by ``m0, m1, ...`` in order of
    first appearance, so that a page does not depend on what the process drew before it."""
    text = json.dumps(items, separators=(",", ":"), allow_nan=False)  # Bokeh's order: a model before its references
    mapping: dict = {}

    def swap(match):
        old = match.group(1)
        if old not in mapping:
            mapping[old] = f"m{len(mapping)}"
        return f'"{mapping[old]}"'

    return json.loads(re.sub(r'"(p\d+)"', swap, text))


_STYLE = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:1.2em auto;max-width:1280px;
padding:0 1em;color:#222;line-height:1.35}
h1{font-size:1.5em;margin-bottom:.2em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;font-size:.85em;margin:.5em 0}th,td{border:1px solid #ddd;padding:2px 6px;
text-align:right;vertical-align:top}th{background:#f3f3f3;position:sticky;top:0}td:first-child,th:first-child
{text-align:left}tr.chosen td{font-weight:600;background:#f4fbf4}tr.hidden{display:none}
code,.cmd{font-family:ui-monospace,Menlo,Consolas,monospace;font-size:.85em}.cmd{text-align:left;
white-space:nowrap}.filters{margin:.6em 0;font-size:.9em}.filters label{margin-right:.6em}
.swatch{display:inline-block;width:.8em;height:.8em;margin-right:.25em;border-radius:50%}
.note{color:#666;font-size:.9em}.verdict{padding:.5em .8em;border-left:4px solid #d62728;background:#fdf3f3}
.verdict.met{border-color:#2ca02c;background:#f3fbf3}.plot{margin:.6em 0}#failure{color:#b00;font-weight:600}
.scroll{max-height:32em;overflow:auto}td:has(code.cmd){text-align:left}img{max-width:100%}
"""

_SCRIPT = """
(function(){
const body=document.body;
function fail(e){console.error(e);body.dataset.rendered="error";
 document.getElementById("failure").textContent="This report could not draw its plots: "+e;}
function activeStatuses(){const boxes=[...document.querySelectorAll(".status-filter")];
 return boxes.length?new Set(boxes.filter(b=>b.checked).map(b=>b.value)):null;}
function scenario(){const m=document.getElementById("scenario-filter");return m?m.value:"";}
function applyFilters(){
 const keep=activeStatuses(),s=scenario();
 document.querySelectorAll("tr[data-status],tr[data-scenario]").forEach(tr=>{
  const okStatus=!keep||tr.dataset.status===undefined||keep.has(tr.dataset.status);
  const okScenario=!s||tr.dataset.scenario===undefined||tr.dataset.scenario===s;
  tr.classList.toggle("hidden",!(okStatus&&okScenario));});
 document.querySelectorAll("[data-scenario-column]").forEach(c=>{
  c.style.display=(!s||c.dataset.scenarioColumn===s)?"":"none";});
 if(!window.Bokeh)return;
 for(const doc of Bokeh.documents){
  for(let k=0;;k++){
   const source=doc.get_model_by_name("points-"+k);if(!source)break;
   const data=Object.assign({},source.data);
   for(const col of source.tags){const alt=data[col+"@"+s];data[col]=(s&&alt)?alt:data[col+"@"];}
   source.data=data;
   const f=doc.get_model_by_name("filter-"+k);
   if(f)f.booleans=Array.from(data.status,v=>!keep||keep.has(v));
  }
 }
}
document.querySelectorAll(".status-filter,#scenario-filter").forEach(c=>c.addEventListener("change",applyFilters));
async function load(){
 const bin=atob(document.getElementById("bokehjs").textContent.trim());
 const bytes=new Uint8Array(bin.length);for(let i=0;i<bin.length;i++)bytes[i]=bin.charCodeAt(i);
 const text=await new Response(new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"))).text();
 const el=document.createElement("script");el.textContent=text;document.head.appendChild(el);
 const items=JSON.parse(document.getElementById("plots").textContent);
 for(const [id,item] of Object.entries(items)){await Bokeh.embed.embed_item(item,id);}
 applyFilters();
 await new Promise(r=>requestAnimationFrame(()=>requestAnimationFrame(r)));
 body.dataset.rendered="yes";
}
window.addEventListener("DOMContentLoaded",()=>{load().catch(fail);});
})();
"""


def page(title: str, sections: Sequence[Section], subtitle: str = "") -> str:
    """The whole ``report.html`` of ``sections`` (the provenance section among them, last by convention).

    Args:
      title: the page's title and heading (plain text, escaped here).
      sections: the sections, in order.
      subtitle: HTML placed under the heading (not escaped).

    Returns:
      The page's text: the same sections give the same bytes in every process (with the same bokeh).
    """
    version, packed = _bokehjs_packed()
    divs, items = _plot_items(sections)
    index = "".join(f'<a href="#s{i}">{html.escape(s.title)}</a> · ' for i, s in enumerate(sections))[:-3]
    parts = [f"<h2 id=\"s{i}\">{html.escape(s.title)}</h2>{s.body}{divs[i]}{s.after}"
             for i, s in enumerate(sections)]
    plots = json.dumps(items, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<meta name=\"generator\" content=\"tecvp-jax (BokehJS {version} inlined)\">"
            f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head>\n<body data-rendered=\"no\">"
            f"<h1>{html.escape(title)}</h1><p class=\"note\">{subtitle}</p><p id=\"failure\"></p>"
            f"<nav class=\"note\">{index}</nav>\n{''.join(parts)}\n"
            f"<script type=\"application/json\" id=\"plots\">{plots}</script>\n"
            f"<script type=\"text/plain\" id=\"bokehjs\">{packed}</script>\n"
            f"<script>{_SCRIPT}</script></body></html>\n")


def write_page(path: str, title: str, sections: Sequence[Section], subtitle: str = "") -> None:
    """Write ``page(title, sections, subtitle)`` to ``path`` atomically (a reader never sees half a page)."""
    atomic_text(path, page(title, sections, subtitle))
