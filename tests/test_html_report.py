"""report.html of every kind of run, built by `tecvp report` from committed tiny runs (tests/data/report_runs,
made by its make.sh; the identification demo's folder sweeps/identify_demo/identified): offline, the same bytes
for the same folder, a foreign page never replaced; then opened in headless Chromium (Debian's `chromium` and
`chromium-driver`), where each page must draw its plots without a console error and show the run's numbers.

The browser tests skip, with one line saying why, where Chromium, its driver or selenium is absent; with
TECVP_REQUIRE_BROWSER=1 (CI) they fail instead. TECVP_SCREENSHOTS=DIR also saves a screenshot of each page there
(docs/reports/ holds the committed ones)."""

from __future__ import annotations

import json
import os
import re
import shutil
import time

import pytest
from _progress import IDLE_S

from tecvp_jax import cli
from tecvp_jax.identify import html_report as identify_report
from tecvp_jax.report import html as page_lib
from tecvp_jax.store import outputs

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUNS = os.path.join(ROOT, "tests", "data", "report_runs")
IDENTIFIED = os.path.join(ROOT, "sweeps", "identify_demo", "identified")
# kind -> (folder under the copy, page file)
PAGES = {"sweep": ("sweep", "report.html"), "compare": ("sweep", "compare.html"), "tune": ("tune", "report.html"),
         "comparison": ("comparison", "report.html"), "robustness": ("comparison/table3", "report.html"),
         "identify": ("identified", "report.html")}


def _copy_runs(dest) -> str:
    for name in ("sweep", "tune", "comparison"):
        shutil.copytree(os.path.join(RUNS, name), os.path.join(dest, name))
    shutil.copytree(IDENTIFIED, os.path.join(dest, "identified"))
    for folder, page in PAGES.values():  # built here, not read from the commit
        path = os.path.join(dest, folder, page)
        if os.path.exists(path):
            os.remove(path)
    return str(dest)


def _build(dest):
    for folder in ("sweep", "tune", "comparison", "identified"):
        assert cli.main(["report", os.path.join(dest, folder)]) == 0


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    dest = _copy_runs(tmp_path_factory.mktemp("pages"))
    _build(dest)
    return {kind: os.path.join(dest, folder, page) for kind, (folder, page) in PAGES.items()}


def _read(path) -> str:
    with open(path, encoding="utf-8") as handle:
        return handle.read()


def test_every_page_is_offline_and_the_same_for_the_same_folder(built, tmp_path):
    """No page names a server: no script, style, image or link fetched from http(s) (BokehJS is inlined); a
    second build of copies of the same folders (another process's Bokeh id counter) gives the same bytes."""
    for kind, path in built.items():
        text = _read(path)
        outside = re.sub(r'<script type="text/plain" id="bokehjs">.*?</script>', "", text, flags=re.S)
        assert not re.search(r'(src|href)\s*=\s*["\']?\s*(https?:)?//', outside), kind
        assert "<link" not in outside and "@import" not in outside, kind
        assert 'id="bokehjs"' in text and len(text) < 3_000_000, kind
    again = _copy_runs(tmp_path / "again")
    from bokeh.plotting import figure  # advance Bokeh's id counter: the pages must not depend on it

    figure()
    _build(again)
    for kind, (folder, page) in PAGES.items():
        assert _read(os.path.join(again, folder, page)) == _read(built[kind]), kind


def test_the_folders_stay_ours_and_a_foreign_page_is_kept(built, tmp_path, capsys):
    """After `tecvp report` every folder is still wholly tecvp's (the page claimed in its marker); a report.html
    the user wrote is refused in one line with exit 2 and left as it was; a path that is no folder or holds no run
    is refused too."""
    for kind in ("sweep", "tune", "comparison", "identify"):
        assert outputs.is_ours(os.path.dirname(built[kind])), kind
    folder = _copy_runs(tmp_path / "foreign")
    mine = os.path.join(folder, "tune", "report.html")
    with open(mine, "w", encoding="utf-8") as handle:
        handle.write("my notes\n")
    assert cli.main(["report", os.path.join(folder, "tune")]) == 2
    assert "was not written by tecvp" in capsys.readouterr().err
    assert _read(mine) == "my notes\n"
    assert cli.main(["report", str(tmp_path / "absent")]) == 2
    assert cli.main(["report", os.path.join(ROOT, "configs")]) == 2
    err = capsys.readouterr().err
    assert "is not a folder" in err and "holds no finished run" in err


def test_identify_table_gives_no_relative_change_against_a_zero_nominal():
    """The parameter table: value less nominal always; relative to the nominal only where it is not 0 (the
    sysid report gave payload's relative change as 80034101853.3 %)."""
    with open(os.path.join(IDENTIFIED, "identified.json"), encoding="utf-8") as handle:
        doc = json.load(handle)
    rows = {r[0]: r for r in identify_report.parameter_rows(doc)}
    payload, friction = doc["parameters"]["payload_kg"], doc["parameters"]["friction"]
    assert payload["nominal"] == 0.0 and rows["payload_kg"][6] is None
    assert rows["payload_kg"][5] == pytest.approx(payload["value"])
    assert rows["friction"][6] == f"{100 * (friction['value'] - 1.0):+.3g} %"


# ---------------------------------------------------------------- in the browser


@pytest.fixture(scope="module")
def browser():
    required = os.environ.get("TECVP_REQUIRE_BROWSER") == "1"
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver_path = shutil.which("chromedriver")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.options import Options
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        webdriver = None
    missing = [name for name, there in (("chromium", chromium), ("chromedriver (chromium-driver)", driver_path),
                                        ("selenium", webdriver)) if not there]
    if missing:
        if required:
            pytest.fail(f"TECVP_REQUIRE_BROWSER=1 but {', '.join(missing)} is not installed")
        pytest.skip(f"no headless browser here ({', '.join(missing)} not installed; apt install chromium "
                    "chromium-driver)")
    options = Options()
    options.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1300,1000",
                "--disable-background-networking", "--no-first-run", "--lang=en-US"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(driver_path), options=options)
    yield driver
    driver.quit()


_PAINTED = """
function canvases(root){let out=[];for(const el of root.querySelectorAll("*")){
 if(el.tagName==="CANVAS")out.push(el);if(el.shadowRoot)out=out.concat(canvases(el.shadowRoot));}return out;}
const counts=[];
for(const c of canvases(document)){
 if(!c.width||!c.height)continue;const d=c.getContext("2d").getImageData(0,0,c.width,c.height).data;let n=0;
 for(let i=0;i<d.length;i+=4){if(d[i+3]>0&&(d[i]<235||d[i+1]<235||d[i+2]<235))n++;}counts.push(n);}
return {painted: counts, plots: document.querySelectorAll(".plot").length};
"""


def _open(driver, path) -> None:
    driver.get_log("browser")  # drop the previous page's messages
    driver.get("file://" + path)
    deadline = time.time() + IDLE_S  # hang guard: a page renders in about a second; "no" for good is a hung script
    while time.time() < deadline:
        state = driver.execute_script("return document.body.dataset.rendered")
        if state != "no":
            break
        time.sleep(0.1)
    failure = driver.execute_script("return document.getElementById('failure').textContent")
    assert state == "yes", (path, state, failure)


def _text(driver) -> str:
    return driver.execute_script("return document.body.innerText")


def _expected_numbers(kind, path) -> list[str]:
    """Text the page must show: numbers of the run, formatted as its tables format them."""
    folder = os.path.dirname(path)
    fmt = page_lib.number
    if kind == "sweep":
        summary = json.load(open(os.path.join(folder, "summary.json"), encoding="utf-8"))
        return [fmt(summary["best"]["objective"]), str(summary["gain_sets"]), str(summary["rollouts"])]
    if kind == "compare":
        doc = json.load(open(os.path.join(folder, "compare.json"), encoding="utf-8"))
        first = doc["results"][0]["rollouts"][0][0]
        return [e["gain"] for e in doc["elements"]] + [fmt(first["objective"])]
    if kind == "tune":
        doc = json.load(open(os.path.join(folder, "best_gains.json"), encoding="utf-8"))
        return ([fmt(c["objective"]) for c in doc["validation"]["candidates"]] + [doc["source"]["candidate"]]
                + [fmt(doc["test"]["success_rate"])])
    if kind == "comparison":
        doc = json.load(open(os.path.join(folder, "comparison.json"), encoding="utf-8"))
        return [r["label"] for r in doc["rows"]] + [fmt(r["success_rate"]) for r in doc["rows"]]
    if kind == "robustness":
        doc = json.load(open(os.path.join(folder, "robustness.json"), encoding="utf-8"))
        return [f"{r['ok']}/{r['draws']}" for r in doc["per_scenario"]] + [fmt(doc["success_rate"])]
    doc = json.load(open(os.path.join(folder, "identified.json"), encoding="utf-8"))
    return [fmt(p["value"]) for p in doc["parameters"].values() if p.get("value") is not None]


@pytest.mark.parametrize("kind", list(PAGES))
def test_each_page_draws_its_plots_without_an_error_and_shows_the_runs_numbers(built, browser, kind):
    path = built[kind]
    _open(browser, path)
    severe = [e["message"] for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not severe, severe
    drawn = browser.execute_script(_PAINTED)
    assert drawn["plots"] >= 1
    # every plot drew on its canvas: at least as many canvases with marks as plot containers
    assert sum(n > 500 for n in drawn["painted"]) >= drawn["plots"], drawn
    text = _text(browser)
    for expected in _expected_numbers(kind, path):
        assert expected in text, (kind, expected)
    shots = os.environ.get("TECVP_SCREENSHOTS")
    if shots:
        height = browser.execute_script("return document.documentElement.scrollHeight")
        browser.set_window_size(1300, min(height + 40, 4000))
        time.sleep(0.5)
        os.makedirs(shots, exist_ok=True)
        browser.save_screenshot(os.path.join(shots, f"{kind}.png"))
        browser.set_window_size(1300, 1000)


def test_the_status_filter_hides_rows_and_points(built, browser):
    """On the sweep's page, unchecking a status hides its table rows and its points on the front; checking it
    again brings them back; the scenario menu hides the other scenarios' columns."""
    _open(browser, built["sweep"])
    script = """
    const box=[...document.querySelectorAll('.status-filter')].find(b=>b.value===arguments[0]);
    box.checked=arguments[1];box.dispatchEvent(new Event('change'));
    const rows=[...document.querySelectorAll('#success tr[data-status="'+arguments[0]+'"]')];
    const f=Bokeh.documents[0].get_model_by_name('filter-0'),src=Bokeh.documents[0].get_model_by_name('points-0');
    const shown=src.data.status.filter((s,i)=>s===arguments[0]&&f.booleans[i]).length;
    return {rows:rows.length, hidden:rows.filter(r=>getComputedStyle(r).display==='none').length, points:shown,
            total:src.data.status.filter(s=>s===arguments[0]).length};"""
    statuses = browser.execute_script("return [...document.querySelectorAll('.status-filter')].map(b=>b.value)")
    status = statuses[0]
    off = browser.execute_script(script, status, False)
    assert off["rows"] > 0 and off["hidden"] == off["rows"] and off["points"] == 0 and off["total"] > 0, off
    on = browser.execute_script(script, status, True)
    assert on["hidden"] == 0 and on["points"] == on["total"], on
    columns = browser.execute_script("""
    const m=document.getElementById('scenario-filter');m.value=m.options[1].value;m.dispatchEvent(new Event('change'));
    return [...document.querySelectorAll('#success th[data-scenario-column]')].map(c=>getComputedStyle(c).display);""")
    assert columns.count("none") == len(columns) - 1, columns


def test_a_folder_written_before_the_marker_stays_ours(tmp_path):
    """A run's folder without .tecvp-outputs.json (its provenance.json lists its files) is still wholly tecvp's
    after `tecvp report`: the marker it gets lists the run's files and the page."""
    folder = os.path.join(_copy_runs(tmp_path), "tune")
    os.remove(os.path.join(folder, outputs.MARKER))
    assert outputs.is_ours(folder)
    assert cli.main(["report", folder]) == 0
    assert outputs.is_ours(folder) and os.path.isfile(os.path.join(folder, outputs.MARKER))


@pytest.mark.locked
def test_the_committed_pages_are_what_the_committed_code_builds(built):
    """The pages committed beside the tiny runs and the identification demo are the ones `tecvp report` builds
    now (the locked bokeh: a newer BokehJS is other bytes)."""
    for kind, (folder, page) in PAGES.items():
        committed = os.path.join(IDENTIFIED if folder == "identified" else os.path.join(RUNS, folder), page)
        assert _read(committed) == _read(built[kind]), f"{committed}: rebuild it with tecvp report"
