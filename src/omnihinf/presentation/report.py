"""``omnihinf report DIR``: one self-contained HTML file for an output folder.

The file inlines every script and style (plotly.js, a small table-sorting script, the
CSS) and every image (``data:`` URIs), so it opens with no network and can be sent as
one attachment. It holds the package version and the run's settings at the top, the
tables (with the paper's values beside ours where the paper has them, units in every
header) and interactive plotly figures (zoom, hover values, time axes shared within a
figure).

Folder kinds (:data:`KINDS`, tried in order; a later study adds its own with
:func:`register_kind`):

``simulate``
    ``trajectory.csv`` (+ ``metrics.json``): metrics, states with their errors and the
    torques on one linked time axis, the xy plane.
``reproduce``
    ``settings.json`` with ``table2``, ``table*.csv``, ``cases/``: acceptance checks,
    Tables 1-3 and the setpoint runs beside the paper, bar and line charts, the PNG
    figures.
``compare``
    ``comparison.csv``: a sortable table of every case and the comparison charts.
``montecarlo``
    ``robots.csv`` (+ ``summary.json``): percentiles, RMSE histograms and CDFs, the
    RMSE against each drawn parameter.

Needs plotly (the ``report`` extra).
"""

from __future__ import annotations

import base64
import csv
import datetime as _dt
import html
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from omnihinf.errors import ConfigError
from omnihinf.io import atomic_write_text

#: Units of the ``comparison.csv`` columns.
COMPARE_UNITS = {
    "rmse_pos": "m",
    "rmse_heading": "rad",
    "max_pos_error": "m",
    "energy": "N^2 m^2 s",
    "peak_torque": "N m",
    "saturation_time": "s",
    "step_us_first": "us",
    "step_us_median": "us",
    "step_us_p95": "us",
    "step_us_max": "us",
}
STATE_UNITS = ("m", "m/s", "m", "m/s", "rad", "rad/s")

_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:1.5em auto;
max-width:1250px;padding:0 1em;color:#222}
h1{font-size:1.5em;margin-bottom:.2em} h2{border-bottom:1px solid #ccc;padding-bottom:.2em;
margin-top:1.6em} .meta{color:#555;font-size:.9em}
table{border-collapse:collapse;margin:.6em 0;font-size:.85em}
th,td{border:1px solid #ddd;padding:3px 7px;text-align:right}
th{background:#f3f3f3} td.l,th.l{text-align:left}
tr.paper td{color:#666;background:#fafafa;font-style:italic}
table.sortable th{cursor:pointer;user-select:none}
table.sortable th[aria-sort=ascending]::after{content:' \\25B2'}
table.sortable th[aria-sort=descending]::after{content:' \\25BC'}
.pass{color:#1a7f37;font-weight:bold} .fail{color:#c62828;font-weight:bold}
details{margin:.5em 0} summary{cursor:pointer;font-weight:600}
.gallery img{max-width:32%;margin:.3%;border:1px solid #ddd}
.plot{margin:1em 0} .wide{overflow-x:auto}
"""

_SORT_JS = """
function omniSort(th){
  var table=th.closest('table'), body=table.tBodies[0], idx=th.cellIndex;
  var asc=th.getAttribute('aria-sort')!=='ascending';
  table.querySelectorAll('th').forEach(function(h){h.removeAttribute('aria-sort');});
  th.setAttribute('aria-sort', asc?'ascending':'descending');
  function key(row){var c=row.cells[idx]; var v=c.getAttribute('data-v');
    if(v!==null){var f=parseFloat(v); return isNaN(f)?null:f;} return c.textContent;}
  var rows=Array.prototype.slice.call(body.rows);
  rows.sort(function(a,b){var x=key(a), y=key(b);
    if(x===null&&y===null) return 0; if(x===null) return 1; if(y===null) return -1;
    var r=(typeof x==='number'&&typeof y==='number')?x-y:String(x).localeCompare(String(y));
    return asc?r:-r;});
  rows.forEach(function(r){body.appendChild(r);});
}
document.addEventListener('DOMContentLoaded',function(){
  document.querySelectorAll('table.sortable th').forEach(function(th){
    th.addEventListener('click',function(){omniSort(th);});});
});
"""


def _plotly():
    from omnihinf.errors import require

    plotly = require("plotly", "report", "report")
    require("plotly.offline", "report", "report")

    return plotly


class Page:
    """An HTML page assembled from sections (escaped text, tables, plotly figures)."""

    def __init__(self, title: str) -> None:
        self.title = title
        self.parts: list[str] = []
        self._n = 0

    def h(self, text: str, level: int = 2) -> None:
        """Append a heading of ``level`` with the (escaped) ``text``."""
        self.parts.append(f"<h{level}>{html.escape(text)}</h{level}>")

    def p(self, text: str, cls: str = "") -> None:
        """Append a paragraph with the (escaped) ``text`` and CSS class ``cls``."""
        c = f' class="{cls}"' if cls else ""
        self.parts.append(f"<p{c}>{html.escape(text)}</p>")

    def raw(self, markup: str) -> None:
        """Append ``markup`` as given (not escaped)."""
        self.parts.append(markup)

    def figure(self, fig) -> None:
        """Append a plotly figure (its data inline; plotly.js is in the page head)."""
        self._n += 1
        self.parts.append(
            '<div class="plot">'
            + fig.to_html(
                full_html=False,
                include_plotlyjs=False,
                div_id=f"plot{self._n}",
                config={"displaylogo": False, "responsive": True},
            )
            + "</div>"
        )

    def table(
        self,
        header: list[str],
        rows: list[list],
        sortable: bool = False,
        row_class: list[str] | None = None,
        left: int = 1,
    ) -> None:
        """Append a table; numbers are formatted and kept raw in ``data-v`` for sorting."""
        cls = ' class="sortable"' if sortable else ""
        out = [f'<div class="wide"><table{cls}><thead><tr>']
        out += [
            f'<th class="{"l" if j < left else ""}">{html.escape(h)}</th>'
            for j, h in enumerate(header)
        ]
        out.append("</tr></thead><tbody>")
        for i, row in enumerate(rows):
            rc = f' class="{row_class[i]}"' if row_class and row_class[i] else ""
            out.append(f"<tr{rc}>")
            for j, v in enumerate(row):
                out.append(_cell(v, j < left))
            out.append("</tr>")
        out.append("</tbody></table></div>")
        self.parts.append("".join(out))

    def image(self, path: Path) -> str:
        """An ``<img>`` tag embedding the PNG at ``path`` as base64 data."""
        data = base64.b64encode(path.read_bytes()).decode()
        return (
            f'<img alt="{html.escape(path.name)}" title="{html.escape(path.name)}" '
            f'src="data:image/png;base64,{data}">'
        )

    def render(self) -> str:
        """The whole self-contained HTML page (plotly.js inlined)."""
        plotly = _plotly()
        js = plotly.offline.get_plotlyjs()
        return (
            '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f"<title>{html.escape(self.title)}</title><style>{_CSS}</style>"
            f"<script>{js}</script><script>{_SORT_JS}</script></head><body>"
            + "\n".join(self.parts)
            + "</body></html>\n"
        )


def _cell(v, left: bool) -> str:
    cls = ' class="l"' if left else ""
    if isinstance(v, bool) or v is None:
        return f"<td{cls}>{'' if v is None else ('yes' if v else 'no')}</td>"
    if isinstance(v, (int, float, np.floating, np.integer)):
        f = float(v)
        if not np.isfinite(f):
            return f'<td{cls} data-v="">-</td>'
        txt = f"{int(f)}" if isinstance(v, (int, np.integer)) else f"{f:.3g}"
        return f'<td{cls} data-v="{f!r}">{txt}</td>'
    return f"<td{cls}>{html.escape(str(v))}</td>"


def _num(s):
    try:
        return float(s)
    except (TypeError, ValueError):
        return s


def _read_json(p: Path) -> dict:
    try:
        return json.loads(p.read_text()) if p.is_file() else {}
    except json.JSONDecodeError as exc:
        raise ConfigError(f"report: {p} is not valid JSON ({exc})") from None


def _flat(d: dict, prefix: str = "") -> list[list]:
    rows = []
    for k, v in d.items():
        if isinstance(v, dict):
            rows += _flat(v, f"{prefix}{k}.")
        else:
            rows.append([f"{prefix}{k}", json.dumps(v) if isinstance(v, (list, tuple)) else v])
    return rows


def _header(page: Page, kind: str, folder: Path, settings: dict) -> None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        ver = version("omnihinf")
    except PackageNotFoundError:  # pragma: no cover - source checkout without install
        from omnihinf import __version__ as ver
    plotly = _plotly()
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    page.h(f"omnihinf {kind}: {folder.name}", 1)
    page.p(
        f"omnihinf {ver}, plotly {plotly.__version__}; generated {now} from {folder.resolve()}",
        "meta",
    )
    if settings:
        page.raw("<details open><summary>Settings</summary>")
        page.table(["setting", "value"], _flat(settings))
        page.raw("</details>")


# ----------------------------------------------------------------------------- kinds
def _simulate(page: Page, folder: Path) -> None:
    from omnihinf.presentation import report_figs as rf
    from omnihinf.sim.metrics import compute_metrics
    from omnihinf.sim.trajlog import read_trajectory

    res = read_trajectory(folder / "trajectory.csv")
    m = _read_json(folder / "metrics.json") or compute_metrics(res)
    keys = (
        "reference",
        "controller",
        "plant",
        "estimator",
        "dt",
        "duration",
        "seed",
        "noise_pos_std",
        "noise_heading_std",
        "model",
        "feedforward",
        "rho",
        "u_max",
    )
    _header(page, "simulate", folder, {k: m[k] for k in keys if k in m})
    page.h("Metrics")
    ref = str(m.get("reference", ""))
    rows = [
        [
            f"x{i} RMSE, tracking ({STATE_UNITS[i - 1]})",
            m["rmse"][f"x{i}"],
            m.get("estimation_rmse", {}).get(f"x{i}"),
        ]
        for i in range(1, 7)
    ]
    header = ["quantity", "ours: tracking or value", "ours: estimation (x_hat - x)"]
    from omnihinf.experiments.reproduce import PAPER_TABLE1, PAPER_TABLE3

    if ref in PAPER_TABLE1:
        header += ["paper Table 1 (tracking)", "paper Table 3 (estimation)"]
        rows = [r + [PAPER_TABLE1[ref][i], PAPER_TABLE3[ref][i]] for i, r in enumerate(rows)]
    rows += [
        ["position RMSE (m)", m.get("rmse_pos"), None],
        ["heading RMSE (rad)", m.get("rmse_heading"), None],
        ["max position error (m)", m.get("max_position_error"), None],
        ["energy (N^2 m^2 s)", m.get("energy"), None],
        ["peak torque (N m)", m.get("peak_torque"), None],
        ["saturation time (s)", m.get("saturation_time"), None],
        ["controller step, median (us)", m.get("step_time_us", {}).get("median"), None],
    ]
    page.table(header, [r + [None] * (len(header) - len(r)) for r in rows])
    if ref in PAPER_TABLE1:
        page.p(
            "The paper's values are for its 20 s runs with estimation-based control; "
            "compare like with like (same path, duration and estimator).",
            "meta",
        )
    page.h("States, errors and torques (zoom one panel: all follow)")
    page.figure(rf.time_series(res))
    page.h("xy plane")
    page.figure(rf.xy_figure(res))


def _read_table_csv(p: Path) -> tuple[dict, dict, dict]:
    """``table*.csv`` -> (ours, paper, by source) dictionaries ``name -> [x1..x6]``."""
    ours: dict = {}
    paper: dict = {}
    other: dict = {}
    with open(p, newline="") as fh:
        for row in list(csv.reader(fh))[1:]:
            if not row or row[0] == "unit":
                continue
            name, src, vals = row[0], row[1], [float(v) for v in row[2:8]]
            if src == "paper":
                paper[name] = vals
            else:
                other.setdefault(src, {})[name] = vals
                if src in ("ours", "hinf"):
                    ours[name] = vals
    return ours, paper, other


def _rmse_table(page: Page, key: str, by_src: dict, paper: dict) -> None:
    header = [key, "source"] + [f"RMSE x{i} ({u})" for i, u in enumerate(STATE_UNITS, 1)]
    rows, cls = [], []
    names = list(dict.fromkeys(n for d in by_src.values() for n in d))
    for n in names:
        for src, d in by_src.items():
            if n in d:
                rows.append([n, src] + d[n])
                cls.append("")
        if n in paper:
            rows.append([n, "paper"] + paper[n])
            cls.append("paper")
    page.table(header, rows, row_class=cls, left=2)


def _reproduce(page: Page, folder: Path) -> None:
    from omnihinf.presentation import report_figs as rf

    settings = _read_json(folder / "settings.json")
    _header(page, "reproduce", folder, settings)
    summ = folder / "summary.md"
    if summ.is_file():
        page.h("Acceptance checks")
        items = []
        for line in summ.read_text().splitlines():
            if line.startswith("- "):
                t = html.escape(line[2:])
                t = t.replace("PASS", '<span class="pass">PASS</span>').replace(
                    "FAIL", '<span class="fail">FAIL</span>'
                )
                items.append(f"<li>{t}</li>")
        page.raw("<ul>" + "".join(items) + "</ul>")
    specs = (
        ("table1.csv", "Table 1: tracking RMSE (estimation-based control, H-inf KF)", "path"),
        ("table2.csv", "Table 2: tracking RMSE on path3 against the plant's Bw", "dBw"),
        (
            "table3.csv",
            "Table 3: estimation RMSE (H-inf KF in the loop; EKF replayed on the same data)",
            "path",
        ),
        ("table3_bw.csv", "Estimation RMSE against the plant's Bw", "dBw"),
    )
    for fname, title, key in specs:
        p = folder / fname
        if not p.is_file():
            continue
        ours, paper, other = _read_table_csv(p)
        page.h(title)
        if fname == "table1.csv":
            page.figure(
                rf.rmse_bars(
                    ours, paper, "Table 1: ours against the paper (x1, x3, x5; log scale)", "path"
                )
            )
        elif fname == "table2.csv":
            page.figure(rf.bw_lines(ours, paper, "Table 2: RMSE against the change of Bw"))
        elif fname == "table3.csv" and "ekf" in other:
            page.figure(
                rf.estimation_bars(
                    other.get("hinf", {}),
                    other["ekf"],
                    paper,
                    "Table 3: estimation RMSE (log scale)",
                )
            )
        _rmse_table(page, key, other, paper)
    sp = {}
    for f in sorted((folder / "cases").glob("setpoint*.json")):
        sp[f.stem] = [_read_json(f)["rmse"][f"x{i}"] for i in range(1, 7)]
    if sp:
        page.h("Setpoint runs: tracking RMSE (the paper gives figures only)")
        _rmse_table(page, "setpoint", {"ours": sp}, {})
    figs = sorted((folder / "figures").glob("*.png"))
    if figs:
        page.h("Figures (matplotlib)")
        page.raw(
            f'<details open><summary>{len(figs)} figures</summary><div class="gallery">'
            + "".join(page.image(f) for f in figs)
            + "</div></details>"
        )


def _study_rows(
    page: Page, kind: str, folder: Path, table: str, what: str
) -> tuple[dict, list[dict]]:
    """The header of a study folder and the rows of its CSV ``table`` (none: an error)."""
    settings = _read_json(folder / "settings.json")
    _header(page, kind, folder, settings)
    with open(folder / table, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ConfigError(f"report: {folder / table} has no {what}")
    return settings, rows


def _compare(page: Page, folder: Path) -> None:
    from omnihinf.presentation import report_figs as rf

    _, rows = _study_rows(page, "compare", folder, "comparison.csv", "cases")
    cols = list(rows[0].keys())
    header = [f"{c} ({COMPARE_UNITS[c]})" if c in COMPARE_UNITS else c for c in cols]
    body = []
    for r in rows:
        line = []
        for c in cols:
            v = r[c]
            if c in COMPARE_UNITS:
                v = _num(v) if v != "" else float("nan")
            elif c == "tracks":
                v = {"True": True, "False": False}.get(v, v)
            line.append(v)
        body.append(line)
    page.h("Every case (click a column header to sort)")
    page.table(header, body, sortable=True, left=3)
    for fig in rf.compare_figures(rows):
        page.figure(fig)
    md = folder / "comparison.md"
    if md.is_file():
        page.raw(
            "<details><summary>comparison.md</summary><pre>"
            + html.escape(md.read_text())
            + "</pre></details>"
        )


def _montecarlo(page: Page, folder: Path) -> None:
    from omnihinf.presentation import report_figs as rf

    settings, rows = _study_rows(page, "montecarlo", folder, "robots.csv", "robots")
    varied = [k for k in rows[0] if k not in ("robot", "diverged_at") and not k.startswith("rmse_")]
    params = {k: np.array([float(r[k]) for r in rows]) for k in varied}
    rm = np.array([[float(r[f"rmse_x{i}"]) for i in range(1, 7)] for r in rows])
    div = np.array([int(r["diverged_at"]) >= 0 for r in rows])
    pos, head = np.hypot(rm[:, 0], rm[:, 2]), rm[:, 4]
    page.h("Summary")
    ok = ~div
    body = []
    for q in (50, 90, 99, 100):
        body.append(
            [
                f"p{q}",
                float(np.percentile(pos[ok], q)) if ok.any() else None,
                float(np.percentile(head[ok], q)) if ok.any() else None,
            ]
        )
    page.table(["percentile over robots", "position RMSE (m)", "heading RMSE (rad)"], body)
    spread = 100 * float(settings.get("spread", 0))
    page.p(
        f"{len(rows)} robots, {int(div.sum())} diverged; each robot's "
        f"{', '.join(varied)} drawn uniformly within +-{spread:g} % of nominal.",
        "meta",
    )
    for fig in rf.montecarlo_figures(params, pos, head, div, settings.get("nominal", {})):
        page.figure(fig)
    page.raw("<details><summary>Every robot (click a header to sort)</summary>")
    header = (
        ["robot"]
        + [f"{k} ({rf.PARAM_UNITS.get(k, '-')})" for k in varied]
        + ["position RMSE (m)", "heading RMSE (rad)", "diverged at step"]
    )
    body = [
        [int(r["robot"])]
        + [params[k][i] for k in varied]
        + [pos[i], head[i], int(r["diverged_at"])]
        for i, r in enumerate(rows)
    ]
    page.table(header, body, sortable=True)
    page.raw("</details>")


def _sweep(page: Page, folder: Path) -> None:
    from omnihinf.experiments.sweep import read_dataset
    from omnihinf.presentation import sweep_report as sr

    _header(page, "sweep", folder, _read_json(folder / "settings.json"))
    summary = sr.summarise(read_dataset(folder))
    page.h("Summary: one row per point (click a column header to sort)")
    page.table(*sr.summary_table(summary), sortable=True)
    for fig in sr.interactive_figures(summary):
        page.figure(fig)


def _is_reproduce(d: Path) -> bool:
    return "table2" in _read_json(d / "settings.json") and (d / "cases").is_dir()


#: ``(name, detect(folder) -> bool, build(page, folder))`` tried in order.
KINDS: list[tuple[str, Callable[[Path], bool], Callable[[Page, Path], None]]] = [
    ("simulate", lambda d: (d / "trajectory.csv").is_file(), _simulate),
    ("reproduce", _is_reproduce, _reproduce),
    ("compare", lambda d: (d / "comparison.csv").is_file(), _compare),
    ("montecarlo", lambda d: (d / "robots.csv").is_file(), _montecarlo),
    ("sweep", lambda d: any((d / "dataset").glob("part-*.parquet")), _sweep),
]


def register_kind(
    name: str, detect: Callable[[Path], bool], build: Callable[[Page, Path], None]
) -> None:
    """Add a folder kind (a later study): ``build(page, folder)`` fills a :class:`Page`."""
    KINDS.insert(0, (name, detect, build))


def detect_kind(folder: str | Path) -> str:
    """The kind of an output folder (:data:`KINDS`); raises :class:`ConfigError`."""
    d = Path(folder)
    if not d.is_dir():
        raise ConfigError(f"report: folder not found: {d}")
    for name, detect, _ in KINDS:
        if detect(d):
            return name
    if (d / "trajectory.parquet").is_file():
        raise ConfigError(
            f"report: {d} holds trajectory.parquet; the report reads "
            "trajectory.csv (write the run with the csv trajectory format)"
        )
    raise ConfigError(
        f"report: {d} is not an output folder of simulate, reproduce, compare, "
        "montecarlo or sweep (no trajectory.csv, comparison.csv, robots.csv, "
        "dataset/part-*.parquet or reproduce's settings.json)"
    )


def write_report(folder: str | Path, out: str | Path | None = None) -> Path:
    """Write the HTML report of ``folder`` (default ``<folder>/report.html``).

    Parameters
    ----------
    folder : path
        An output folder of ``simulate`` (with ``trajectory.csv``), ``reproduce``,
        ``compare``, ``montecarlo`` or ``sweep`` (its summary, Pareto front and
        robustness maps).
    out : path, optional
        The HTML file to write (atomically).

    Returns
    -------
    Path
        The file written.
    """
    _plotly()
    d = Path(folder)
    kind = detect_kind(d)
    build = next(b for n, _, b in KINDS if n == kind)
    page = Page(f"omnihinf {kind}: {d.resolve().name}")
    build(page, d)
    target = Path(out) if out is not None else d / "report.html"
    atomic_write_text(target, page.render())
    return target


def report_or_reason(folder: str | Path, hint: str = "") -> str:
    """Write ``<folder>/report.html`` and return ``"wrote ..."``, or return why not.

    Used after a study: a missing plotly or an unreadable folder does not fail the study
    whose results are already on disk; the returned line says what happened (``hint``
    names how to skip the report, e.g. a command-line flag).
    """
    try:
        import plotly  # noqa: F401
    except ImportError:
        skip = f"; {hint} skips it" if hint else ""
        return "report.html not written: it needs plotly (pip install 'omnihinf[report]')" + skip
    try:
        return f"wrote {write_report(folder)}"
    except ConfigError as exc:
        return f"report.html not written: {exc}"
