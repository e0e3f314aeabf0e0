"""The HTML report in a real headless browser (Chromium over the DevTools protocol): it opens, logs
no console error, security (CSP) or network error, and the rendered text shows the numbers of the
JSON summary. Skipped when Chromium is not installed (``.ci/run`` installs it)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import fake_audit
from cdp_browser import Browser, chromium_binary
from test_audit_cli import SMALL_PROGRAM
from energy.report_html import jsonable, write_report

pytestmark = pytest.mark.skipif(chromium_binary() is None, reason="chromium not installed")

ROOT = Path(__file__).resolve().parent.parent

#: innerText of every element that shows a summary number, keyed by its data-key.
SHOWN = """JSON.stringify(Object.fromEntries(
  Array.from(document.querySelectorAll('[data-key]')).map(e => [e.dataset.key, e.innerText])))"""

UNITS = {"µJ": 1e-6, "mJ": 1e-3, "J": 1.0, "kJ": 1e3, "MJ": 1e6, "kWh": 1.0, "%": 1.0}


def shown_value(text: str, key: str) -> "tuple[float, float]":
    """The number a cell shows, in the JSON summary's unit, and its rounding half-width."""
    text = text.replace("\u2212", "-").replace(",", "")
    m = re.fullmatch(r"(-?\d+) h (\d+) min", text)
    if m:
        return int(m.group(1)) * 3600 + int(m.group(2)) * 60, 30.0
    m = re.fullmatch(r"(-?\d+) min (\d+) s", text)
    if m:
        return int(m.group(1)) * 60 + int(m.group(2)), 0.5
    m = re.fullmatch(r"(-?[\d.]+)(?: / \d+)? ?(s|µJ|mJ|J|kJ|MJ|kWh|%)?", text)
    assert m, f"{key}: cannot read {text!r}"
    digits, unit = m.group(1), m.group(2) or ""
    decimals = len(digits.split(".")[1]) if "." in digits else 0
    scale = UNITS.get(unit, 1.0)
    return float(digits) * scale, 0.5 * 10 ** -decimals * scale


def check_page(page: dict, summary: dict) -> None:
    assert page["errors"] == []
    shown = json.loads(page["value"])
    checked = 0
    for key, text in shown.items():
        node = summary
        for part in key.split("."):
            node = node[part]
        value, half = shown_value(text, key)
        if text == "0 J":          # below 1 nJ is shown as 0
            half = 1e-9
        # the shown figure is the exact value rounded (3+ significant figures)
        assert abs(value - node) <= half * 1.0001 + 1e-12, (key, text, node)
        checked += 1
    for key in ("cycle_time_s", "axis_energy_j", "total_energy_j", "standby_energy_j"):
        for version in ("original", "replanned"):
            assert f"{key}.{version}" in shown
    assert "savings_pct" in shown and "replanned_rapids" in shown
    assert checked >= 20


@pytest.fixture(scope="module")
def browser():
    with Browser(width=1280, height=1000) as b:
        yield b


def test_harness_sees_console_and_csp_errors(browser, tmp_path):
    """The checks below are only worth something if the harness does see errors."""
    bad = tmp_path / "bad.html"
    bad.write_text("<!DOCTYPE html><meta http-equiv=\"Content-Security-Policy\" "
                   "content=\"default-src 'none'; script-src 'unsafe-inline'\">"
                   "<script>console.error('boom')</script><img src=\"https://example.invalid/x.png\">")
    page = browser.open(bad.as_uri())
    assert any("boom" in e for e in page["errors"])
    assert any("Content Security Policy" in e for e in page["errors"])


def test_fake_report_in_browser(browser, tmp_path):
    result = fake_audit.make_result()
    out = tmp_path / "report.html"
    write_report(result, out)
    page = browser.open(out.as_uri(), expression=SHOWN, screenshot=True, full_page_height=3000)
    check_page(page, jsonable(result.summary))
    assert page["screenshot_png"][:8] == b"\x89PNG\r\n\x1a\n"
    text = browser.open(out.as_uri())["value"]
    assert "<script>alert('x')</script>" in text      # program text shown as text, not run
    assert "Replanned rapids with the largest saving" in text


def test_cli_report_in_browser(browser, tmp_path):
    """The real pipeline on a sample program: the page shows the numbers of ``--json``."""
    pytest.importorskip("planner.replan")
    program = tmp_path / "small.ngc"
    program.write_text(SMALL_PROGRAM)
    out = tmp_path / "r.html"
    proc = subprocess.run([sys.executable, "-c", "import sys; from energy.cli import main; "
                           "sys.exit(main(sys.argv[1:]))", "audit", str(program), "--json",
                           "--report", str(out)], capture_output=True, text=True, cwd=ROOT,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    page = browser.open(out.as_uri(), expression=SHOWN)
    check_page(page, summary)
    n_plots = browser.open(out.as_uri(), expression="document.querySelectorAll("
                           "'#top-rapids article svg').length")["value"]
    assert n_plots == 4 * summary["replanned_rapids"]   # position, speed, current, voltage


def test_fleet_page_in_browser(browser, tmp_path, monkeypatch):
    """``fleet.html`` of a small library: no console/CSP error; every figure shown is the one
    computed here from programs.parquet / rapids.parquet (the lathe program's warnings among
    them); every link opens a per-program report that shows that program's ``audit --json``
    figures."""
    pytest.importorskip("planner.replan")
    pytest.importorskip("pyarrow")
    import pandas as pd
    from energy.fleet import audit_many
    from test_audit_cli import LATHE
    from test_fleet import program_text, single_audit_json
    monkeypatch.setenv("OFFCUT_CACHE_DIR", str(tmp_path / "cache"))
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "a.ngc").write_text(program_text(0))
    (lib / "b<i>.ngc").write_text(program_text(11))        # a name that needs escaping
    (lib / "bad.ngc").write_text("G0 X1\nG1 X2 F-5\nM2\n")
    (lib / "lathe.nc").write_text(LATHE)
    out = tmp_path / "out"
    audit_many([lib], jobs=1, fleet_dir=out, reports=True)
    frame = pd.read_parquet(out / "programs.parquet")
    rapids = pd.read_parquet(out / "rapids.parquet")
    ok = frame[frame["status"] == "ok"]
    e_o, e_r = ok["total_energy_j_original"].sum(), ok["total_energy_j_replanned"].sum()
    hits, misses = frame["plan_cache_hits"].sum(), frame["plan_cache_misses"].sum()
    expected = {"ok": len(ok), "total_kwh.original": e_o / 3.6e6,
                "savings_pct": (e_o - e_r) / e_o * 100, "replanned_rapids": int(rapids.replanned.sum()),
                "plan_cache.hit_rate_pct": hits / (hits + misses) * 100,
                "by_machine.thesis-dc.total_energy_j.original": e_o,
                "by_machine.thesis-dc.total_energy_j.replanned": e_r,
                "by_machine.thesis-dc.mean_kwh_per_part.original": ok["total_kwh_original"].mean(),
                "by_machine.thesis-dc.saving_j": e_o - e_r,
                "by_machine.thesis-dc.savings_pct": (e_o - e_r) / e_o * 100}
    for cls, g in rapids.groupby("class"):
        expected[f"rapid_classes.{cls}.count"] = len(g)
        expected[f"rapid_classes.{cls}.replanned"] = int(g["replanned"].sum())
    for i, row in ok.iterrows():
        for col in ("total_kwh_original", "total_kwh_replanned", "savings_pct"):
            expected[f"programs.{i}.{col}"] = row[col]
        expected[f"programs.{i}.saving_j"] = (row["total_energy_j_original"]
                                              - row["total_energy_j_replanned"])
        warnings = json.loads(row["warnings"])
        if warnings:
            expected[f"programs.{i}.warning_count"] = len(warnings)
            expected[f"programs.{i}.not_simulated_lines_pct"] = row["not_simulated_lines_pct"]
    expected["warnings.audits"] = 1
    page = browser.open((out / "fleet.html").as_uri(), expression=SHOWN)
    assert page["errors"] == []
    shown = json.loads(page["value"])
    assert set(shown) == set(expected)
    for key, text in shown.items():
        value, half = shown_value(text, key)
        assert abs(value - expected[key]) <= half * 1.0001 + 1e-12, (key, text, expected[key])
    text = browser.open((out / "fleet.html").as_uri())["value"]
    assert "b<i>.ngc" in text and "bad.ngc:2" in text            # shown as text; the failure
    lathe = json.loads(frame[frame["file"].str.endswith("lathe.nc")].iloc[0]["warnings"])
    assert lathe and lathe[0] in text                               # the lathe's warning in full
    links = browser.open((out / "fleet.html").as_uri(), expression=
                         "Array.from(document.querySelectorAll('a[href]')).map(a => a.href)")["value"]
    anchors = [link for link in links if "#warning-" in link]
    links = [link for link in links if "#" not in link]
    assert len(set(links)) == 3 and len(links) == 6             # two rankings, three programs
    assert len(anchors) == 2                                    # the lathe's row in each ranking
    for link in set(links):
        report = browser.open(link, expression=SHOWN)
        name = ("a.ngc" if "/a.thesis-dc" in link else "lathe.nc" if "/lathe.thesis-dc" in link
                else "b<i>.ngc")
        check_page(report, single_audit_json(lib / name))


def test_bar_chart_labels_are_not_cut_off(browser, tmp_path):
    """A paired bar chart's labels (the fleet page's machine names, the longest preset's
    ``vmc-yaskawa-sgmsh-4axis``) are drawn whole inside the chart: each text's rendered box starts
    at or right of the SVG's left edge (``vmc-yaskawa-sgmsh`` lost its first characters)."""
    from energy.svg_plot import paired_bar_chart
    rows = [("vmc-yaskawa-sgmsh-4axis", 1.3e6, 1.2e6), ("vmc-yaskawa-sgmsh", 1.0e6, 0.9e6),
            ("thesis-dc", 2.8e5, 2.7e5)]
    page = tmp_path / "bars.html"
    page.write_text("<!DOCTYPE html><style>svg text{font:12px sans-serif}</style>"
                    + paired_bar_chart(rows, title="Energy of the library"))
    lefts = browser.open(page.as_uri(), expression="JSON.stringify(Array.from("
                         "document.querySelectorAll('text.blabel')).map(t => "
                         "t.getBoundingClientRect().left - t.ownerSVGElement"
                         ".getBoundingClientRect().left))")["value"]
    lefts = json.loads(lefts)
    assert len(lefts) == 3 and min(lefts) >= 0.0, lefts
