"""The HTML report: content and self-containment (always), and in a real headless
Chromium (Selenium; skipped with the reason when no browser or driver is found): no
console errors, no network requests, every plot rendered, a table sort and a zoom."""

import json
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from omnihinf.cli import main
from omnihinf.errors import ConfigError

plotly = pytest.importorskip(
    "plotly", reason="plotly not installed (pip install 'omnihinf[report]')"
)

from omnihinf.presentation.report import detect_kind, report_or_reason, write_report  # noqa: E402

pytestmark = pytest.mark.report


def _cli(args):
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    return r.output


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """One small output folder of each command (reused by every test of this module)."""
    base = tmp_path_factory.mktemp("report")
    d = {k: base / k for k in ("simulate", "reproduce", "compare", "montecarlo")}
    _cli(
        [
            "simulate",
            "--path",
            "path2",
            "--duration",
            "1",
            "--estimator",
            "hinf",
            "--out",
            str(d["simulate"]),
            "--plot",
            "--animate",
        ]
    )
    write_report(d["simulate"])
    out = _cli(
        [
            "reproduce",
            "--out",
            str(d["reproduce"]),
            "--duration",
            "0.2",
            "--no-plots",
            "--jobs",
            "1",
        ]
    )
    assert "report.html" in out
    # one figure so the report's figure gallery is exercised without plotting every case
    (d["reproduce"] / "figures").mkdir(exist_ok=True)
    shutil.copy(d["simulate"] / "path2_xy.png", d["reproduce"] / "figures" / "path2_xy.png")
    write_report(d["reproduce"])
    _cli(
        [
            "compare",
            "--controllers",
            "hinf,lqr",
            "--scenarios",
            "nominal,noise",
            "--paths",
            "path1,path2",
            "--duration",
            "0.3",
            "--out",
            str(d["compare"]),
        ]
    )
    _cli(
        [
            "montecarlo",
            "--robots",
            "6",
            "--chunk",
            "3",
            "--duration",
            "0.3",
            "--out",
            str(d["montecarlo"]),
        ]
    )
    return d


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs, self.tags = [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        for k, v in attrs:
            if k in ("src", "href", "action", "data") and v:
                self.refs.append((tag, k, v))


@pytest.mark.parametrize("kind", ["simulate", "reproduce", "compare", "montecarlo"])
def test_report_is_self_contained(folders, kind):
    d = folders[kind]
    assert detect_kind(d) == kind
    page = (d / "report.html").read_text()
    p = _Refs()
    p.feed(page)
    external = [r for r in p.refs if not r[2].startswith(("data:", "#"))]
    assert external == []
    assert "link" not in p.tags  # every style is inline
    assert p.tags.count("script") >= 2  # plotly.js and the sorting script, inline
    assert "Plotly.newPlot" in page
    assert re.search(r"omnihinf \d+\.\d+\S*, plotly", page)  # the version at the top


def test_simulate_report_has_units_paper_and_linked_axes(folders):
    page = (folders["simulate"] / "report.html").read_text()
    for s in (
        "x1 RMSE, tracking (m)",
        "energy (N^2 m^2 s)",
        "paper Table 1 (tracking)",
        "error (mm)",
        "error (mrad)",
        "torque (N m)",
        "t (s)",
    ):
        assert s in page, s
    # every subplot of the time-series figure follows the first one's time axis
    assert page.count('"matches":"x10"') == 9


def test_reproduce_report_has_paper_values_and_checks(folders):
    from omnihinf.experiments.reproduce import PAPER_TABLE1

    page = (folders["reproduce"] / "report.html").read_text()
    assert "RMSE x1 (m)" in page and "RMSE x6 (rad/s)" in page
    assert repr(PAPER_TABLE1["path5"][0]) in page  # the paper's value, kept raw in data-v
    assert "Acceptance checks" in page and "data:image/png;base64," in page
    # the table CSVs are plain (header, then numbers); settings.json and the Markdown
    # headers carry the units
    assert (folders["reproduce"] / "table1.csv").read_text().splitlines()[1].startswith("path1,")
    settings = json.loads((folders["reproduce"] / "settings.json").read_text())
    assert settings["table_units"] == {
        "x1": "m",
        "x2": "m/s",
        "x3": "m",
        "x4": "m/s",
        "x5": "rad",
        "x6": "rad/s",
    }
    assert "RMSE x5 (rad)" in (folders["reproduce"] / "table1.md").read_text()


def test_compare_and_montecarlo_reports(folders):
    page = (folders["compare"] / "report.html").read_text()
    assert 'class="sortable"' in page and "rmse_pos (m)" in page
    assert '"type":"heatmap"' in page
    mc = (folders["montecarlo"] / "report.html").read_text()
    for s in ("M (kg)", "J (kg m^2)", "Cw (N m)", "position RMSE (mm)", "Empirical CDF"):
        assert s in mc, s


def test_no_report_flag_and_missing_plotly(tmp_path, monkeypatch, folders):
    _cli(
        [
            "montecarlo",
            "--robots",
            "2",
            "--duration",
            "0.2",
            "--out",
            str(tmp_path / "m"),
            "--no-report",
        ]
    )
    assert (tmp_path / "m" / "robots.csv").exists()
    assert not (tmp_path / "m" / "report.html").exists()
    monkeypatch.setitem(__import__("sys").modules, "plotly", None)
    msg = report_or_reason(tmp_path / "m", hint="--no-report")
    assert "omnihinf[report]" in msg and "--no-report" in msg
    assert not (tmp_path / "m" / "report.html").exists()


def test_report_bad_input(tmp_path):
    with pytest.raises(ConfigError, match="report: folder not found"):
        write_report(tmp_path / "nope")
    with pytest.raises(ConfigError, match="not an output folder"):
        write_report(tmp_path)
    r = CliRunner().invoke(main, ["report", str(tmp_path)])
    assert r.exit_code == 2 and "error: report:" in r.output and "Traceback" not in r.output


def test_animate_cli(folders, tmp_path):
    from PIL import Image

    with Image.open(folders["simulate"] / "path2.gif") as im:  # simulate --animate
        assert im.n_frames > 5
    traj = str(folders["simulate"] / "trajectory.csv")
    out = tmp_path / "a.gif"
    r = CliRunner().invoke(
        main, ["animate", traj, "--out", str(out), "--speed", "4", "--fps", "5", "--dpi", "30"]
    )
    assert r.exit_code == 0, r.output
    with Image.open(out) as im:
        assert im.size == (150, 150) and im.n_frames == 3  # t = 0, 0.8 s and the last row
    r = CliRunner().invoke(main, ["animate", traj, "--out", str(tmp_path / "a.png")])
    assert r.exit_code == 2 and "error: --out:" in r.output


def test_report_cli_out_option(folders, tmp_path):
    out = tmp_path / "sub" / "mine.html"
    r = CliRunner().invoke(main, ["report", str(folders["montecarlo"]), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert out.stat().st_size > 1_000_000  # plotly.js inlined


# ----------------------------------------------------------------------------- browser
def _browser():
    """A headless Chromium driver, or ``pytest.skip`` with the reason."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip("selenium not installed (pip install 'omnihinf[test]')")
    binary = next(
        (
            shutil.which(n)
            for n in ("chromium", "chromium-browser", "google-chrome")
            if shutil.which(n)
        ),
        None,
    )
    driver = shutil.which("chromedriver") or next(
        (
            p
            for p in ("/usr/lib/chromium/chromedriver", "/usr/bin/chromedriver")
            if Path(p).exists()
        ),
        None,
    )
    if binary is None or driver is None:
        pytest.skip("no Chromium and chromedriver found (apt-get install chromium chromium-driver)")
    opts = webdriver.ChromeOptions()
    opts.binary_location = binary
    for a in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--window-size=1300,1000",
        "--disable-extensions",
        "--disable-background-networking",
        "--no-first-run",
    ):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    return webdriver.Chrome(service=Service(executable_path=driver), options=opts)


@pytest.fixture(scope="module")
def browser():
    d = _browser()
    yield d
    d.quit()


_PLOTS_JS = """
return Array.from(document.querySelectorAll('.plotly-graph-div')).map(function(g){
  var svg = g.querySelector('svg.main-svg'); var r = g.getBoundingClientRect();
  var marks = g.querySelectorAll('g.trace path, g.trace rect, g.hm image, g.trace image');
  var drawn = Array.from(marks).filter(function(m){
    return (m.getAttribute('d') || '').length > 4 || m.tagName !== 'path';}).length;
  return {id: g.id, svg: !!svg, w: r.width, h: r.height, traces: (g.data || []).length,
          drawn: drawn};
});
"""


def _open(browser, page: Path):
    browser.get_log("browser")  # drop the previous page's entries
    browser.get_log("performance")
    browser.get(page.resolve().as_uri())
    browser.execute_script("window.scrollTo(0, 0)")
    return browser


def _console_errors(browser) -> list[dict]:
    """The page's console messages of level error (SEVERE) since the last call."""
    return [e for e in browser.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]


def _external_requests(browser) -> list[str]:
    """URLs the page requested since the last call other than file:// and data: URLs."""
    urls = []
    for e in browser.get_log("performance"):
        msg = json.loads(e["message"])["message"]
        if msg["method"] == "Network.requestWillBeSent":
            urls.append(msg["params"]["request"]["url"])
    assert any(u.startswith("file://") for u in urls)  # the page itself was logged
    return [u for u in urls if not u.startswith(("file://", "data:"))]


def _check_page(browser, page: Path, shot: Path) -> list[dict]:
    _open(browser, page)
    plots = browser.execute_script(_PLOTS_JS)
    assert plots, "no plot on the page"
    for p in plots:
        assert p["svg"] and p["w"] > 100 and p["h"] > 100, p
        assert p["traces"] > 0 and p["drawn"] > 0, p
    assert _console_errors(browser) == []
    assert _external_requests(browser) == []
    h = browser.execute_script("return document.body.scrollHeight")
    browser.set_window_size(1300, min(h + 50, 6000))
    browser.save_screenshot(str(shot))
    browser.set_window_size(1300, 1000)
    assert shot.stat().st_size > 10_000
    return plots


@pytest.mark.browser
@pytest.mark.parametrize("kind", ["simulate", "reproduce", "compare", "montecarlo"])
def test_report_in_browser(browser, folders, kind, tmp_path):
    _check_page(browser, folders[kind] / "report.html", tmp_path / f"{kind}.png")


@pytest.mark.browser
def test_browser_zoom_follows_linked_axes(browser, folders):
    # a mouse drag over the top subplot, as a user zooms (plotly.js 4 ignores a scripted
    # relayout of a matching axis, so the drag itself is what is checked)
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    _open(browser, folders["simulate"] / "report.html")
    g = browser.find_element(By.ID, "plot1")
    box = g.find_element(By.CSS_SELECTOR, "g.draglayer g.xy rect.nsewdrag")
    browser.execute_script("arguments[0].scrollIntoView({block: 'center'})", box)
    w = box.rect["width"]
    drag = ActionChains(browser).move_to_element_with_offset(box, int(-0.25 * w), 0)
    drag.click_and_hold().move_by_offset(int(0.1 * w), 0).move_by_offset(int(0.15 * w), 5)
    drag.release().perform()
    got = browser.execute_script("""
      var g = document.getElementById('plot1'), L = g._fullLayout;
      return {x: L.xaxis.range, x4: L.xaxis4.range, x10: L.xaxis10.range,
              ticks: Array.from(g.querySelectorAll('.x10tick text')).map(
                function(e){ return e.textContent; })};""")
    t = np.loadtxt(folders["simulate"] / "trajectory.csv", delimiter=",", skiprows=1, usecols=0)
    t_end = float(t[-1])
    lo, hi = got["x"]
    # the dragged quarter to half of the width, to a few pixels
    assert lo == pytest.approx(0.25 * t_end, abs=0.01 * t_end)
    assert hi == pytest.approx(0.5 * t_end, abs=0.01 * t_end)
    assert got["x4"] == pytest.approx(got["x"]) and got["x10"] == pytest.approx(got["x"])
    ticks = [float(v) for v in got["ticks"]]  # the drawn time axis shows the zoomed range
    assert len(ticks) >= 2 and all(lo <= v <= hi for v in ticks)


@pytest.mark.browser
def test_browser_table_sort(browser, folders):
    _open(browser, folders["compare"] / "report.html")
    col = browser.execute_script("""
      var t = document.querySelector('table.sortable');
      var ths = Array.from(t.tHead.rows[0].cells);
      return ths.findIndex(function(h){ return h.textContent.indexOf('rmse_pos') === 0; });""")
    assert col > 0
    th = browser.find_elements("css selector", "table.sortable th")[col]

    def column():
        js = (
            "return Array.from(document.querySelector('table.sortable').tBodies[0].rows)"
            ".map(function(r){return parseFloat(r.cells[COL].getAttribute('data-v'))})"
        )
        return browser.execute_script(js.replace("COL", str(col)))

    before = column()
    th.click()
    asc = column()
    assert asc == sorted(before) and th.get_attribute("aria-sort") == "ascending"
    th.click()
    assert column() == sorted(before, reverse=True)
    assert th.get_attribute("aria-sort") == "descending"


def test_units_row_is_skipped_by_the_report(folders):
    text = (folders["reproduce"] / "report.html").read_text()
    assert not re.search(r"<td[^>]*>unit</td>", text)


@pytest.mark.browser
def test_browser_checks_catch_a_bad_page(browser, tmp_path):
    """The checks above can fail: a network request and a console error are seen."""
    bad = tmp_path / "bad.html"
    bad.write_text(
        '<!DOCTYPE html><html><body><img src="http://127.0.0.1:9/x.png">'
        "<script>console.error('boom')</script></body></html>"
    )
    _open(browser, bad)
    assert any("boom" in e["message"] for e in _console_errors(browser))
    assert "http://127.0.0.1:9/x.png" in _external_requests(browser)
