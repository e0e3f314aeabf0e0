"""The HTML report, the SVG charts and the terminal formatting, on a hand-made AuditResult whose
numbers are known (tests/fake_audit.py), plus the atomic output files."""

from __future__ import annotations

import json
import math
import os
import re
from html.parser import HTMLParser

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import fake_audit
from gcode.atomic_file import atomic_output, write_text_atomic
from energy.report_html import jsonable, render_report, write_report
from energy.svg_plot import decimate_minmax, nice_ticks
from energy.terminal import (ProgressBar, format_duration, format_energy, format_summary,
                             top_reasons)


class Collector(HTMLParser):
    """Tags (checking they nest), text, attributes of every element."""
    VOID = {"meta", "br", "img", "input", "link", "hr", "rect", "line", "polyline", "path",
            "circle"}

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack, self.elements, self.text, self.errors = [], [], [], []
        self.script_data = {}
        self._in_script = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.elements.append((tag, a))
        if tag == "script":
            self._in_script = a.get("id", "")
            self.script_data[self._in_script] = ""
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        self.elements.append((tag, dict(attrs)))

    def handle_endtag(self, tag):
        if tag == "script":
            self._in_script = None
        if tag in self.VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes <{self.stack[-1] if self.stack else None}>")
            return
        self.stack.pop()

    def handle_data(self, data):
        if self._in_script is not None:
            self.script_data[self._in_script] += data
        else:
            self.text.append(data)


@pytest.fixture(scope="module")
def result():
    return fake_audit.make_result()


@pytest.fixture(scope="module")
def page(result):
    return render_report(result, generated="2026-01-01 00:00 UTC")


@pytest.fixture(scope="module")
def parsed(page):
    c = Collector()
    c.feed(page)
    c.close()
    return c


def test_well_formed(parsed):
    assert parsed.errors == []
    assert parsed.stack == []


def test_self_contained(page, parsed):
    """No external resource of any kind; the CSP forbids them anyway."""
    for tag, attrs in parsed.elements:
        for name in ("src", "href", "srcset", "data"):
            value = attrs.get(name)
            if value is not None:
                assert value.startswith(("data:", "#")), (tag, name, value)
    assert not re.search(r"url\(\s*['\"]?(?!data:)", page)
    assert "@import" not in page
    csp = [a for t, a in parsed.elements if t == "meta" and a.get("http-equiv") ==
           "Content-Security-Policy"]
    assert csp and "default-src 'none'" in csp[0]["content"]
    # the only script is the JSON data block, which never runs
    scripts = [a for t, a in parsed.elements if t == "script"]
    assert scripts == [{"type": "application/json", "id": "offcut-summary"}]


def test_program_text_escaped(page, parsed, result):
    evil = "<script>alert('x')</script>"
    assert evil not in page.replace("<\\/script>", "")  # not even in the JSON block
    text = "".join(parsed.text)
    assert evil in text                                  # but shown, as text
    assert result.path in text


def test_embedded_summary_json(parsed, result):
    data = json.loads(parsed.script_data["offcut-summary"])
    assert data == json.loads(json.dumps(jsonable(result.summary)))
    assert data["total_energy_j"]["original"] == result.summary["total_energy_j"]["original"]


def test_summary_values_exact(parsed, result):
    values = {a["data-key"]: float(a["data-value"]) for t, a in parsed.elements
              if "data-key" in a and "data-value" in a}
    s = result.summary
    for key in ("cycle_time_s", "axis_energy_j", "standby_energy_j", "spindle_energy_j",
                "total_energy_j", "total_kwh"):
        for version in ("original", "replanned"):
            assert values[f"{key}.{version}"] == s[key][version]
    assert values["savings_pct"] == s["savings_pct"]
    for cat, pair in s["energy_by_category_j"].items():
        assert values[f"energy_by_category_j.{cat}.original"] == pair["original"]


def test_sections_present(page):
    for section in ("summary", "categories", "tools", "reasons", "top-rapids", "segments"):
        assert f'id="{section}"' in page


def test_top_rapids_sorted_with_four_plots_each(page, result):
    articles = re.findall(r'<article class="rapid" id="rapid-(\d+)">(.*?)</article>', page, re.S)
    assert len(articles) == len(result.top_rapids) == 10
    savings = []
    for _, body in articles:
        # four panels (position, speed, current, voltage), each with 3 axes x 2 versions
        assert body.count("<svg") == 4
        for panel in re.findall(r"<svg.*?</svg>", body, re.S):
            assert panel.count("<polyline") == 6
            assert panel.count('stroke-dasharray') == 3     # the originals, dashed
        m = re.search(r"<b>saves ([\d.]+) J in total \(axes ", body)
        savings.append(float(m.group(1)))
    assert savings == sorted(savings, reverse=True)
    # the fake's replanned energy per rapid is 0.7 x the original: the axes use 30 % less
    assert all(", -30.0 %)</b>" in body for _, body in articles)


def test_segment_table_complete(parsed, result):
    rows = [a for t, a in parsed.elements if t == "tr" and a.get("class") in (None, "hl")]
    n_segments = len(result.segments)
    # every segment once (the summary/category/tool/reason tables have their own rows)
    text = "".join(parsed.text)
    assert "full table of every segment" not in text
    hl = sum(1 for a in rows if a.get("class") == "hl")
    assert hl == result.summary["replanned_rapids"]
    assert n_segments == 42


def test_segment_table_capped(result):
    page = render_report(result, max_rows=5)
    body = page[page.index('id="segments"'):]
    assert "The full table of every segment is the CSV" in body
    assert body.count("<tr") - 1 == 5        # header + 5 rows
    assert "has 42 simulated segments" in body       # a summary without the counts
    result.summary["segment_counts"] = {"segments": 45, "moves": 42, "rapid": 12, "feed": 30}
    body = render_report(result, max_rows=5)
    del result.summary["segment_counts"]
    assert "has 42 moves (rapids, feeds, arcs) in 45 segments" in body


def test_write_report_atomic(tmp_path, result):
    out = tmp_path / "r.html"
    write_report(result, out)
    assert out.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert os.listdir(tmp_path) == ["r.html"]


def test_atomic_output_failure_leaves_nothing(tmp_path):
    out = tmp_path / "a.txt"
    with pytest.raises(RuntimeError):
        with atomic_output(out) as fh:
            fh.write("half")
            raise RuntimeError("disk full")
    assert os.listdir(tmp_path) == []
    write_text_atomic(out, "old")
    with pytest.raises(RuntimeError):
        with atomic_output(out) as fh:
            fh.write("new")
            raise RuntimeError("boom")
    assert out.read_text() == "old"
    assert os.listdir(tmp_path) == ["a.txt"]


# ------------------------------------------------------------------------------------ SVG charts

@settings(max_examples=200, deadline=None)
@given(st.floats(-1e6, 1e6), st.floats(1e-6, 1e6), st.integers(2, 10))
def test_nice_ticks_cover_and_are_round(lo, span, n):
    hi = lo + span
    ticks = nice_ticks(lo, hi, n)
    if n >= 3:      # the step is at most 2·span/(n-1) <= span: a multiple falls in the range
        assert len(ticks) >= 1
    tol = 1e-8 * max(abs(lo), abs(hi), span)     # nice_ticks allows 1e-9 step of float slack
    assert all(lo - tol <= t <= hi + tol for t in ticks)
    if n >= 5:      # a step of at most twice span/(n-1) leaves at least two ticks in the range
        assert len(ticks) >= 2
    if len(ticks) > 1:
        steps = np.diff(ticks)
        step = float(steps[0])
        rel = 1e-9 + 1e-14 * max(abs(lo), abs(hi)) / step   # float spacing of the tick values
        assert np.allclose(steps, step, rtol=rel, atol=0)
        assert step >= span / (n - 1) * (1 - rel)
        mant = step / 10 ** math.floor(math.log10(step) + 1e-12)
        assert any(abs(mant - m) < 10 * rel for m in (1, 2, 2.5, 5, 10))


@settings(max_examples=100, deadline=None)
@given(st.integers(2, 5000), st.integers(1, 300), st.integers(0, 2 ** 31))
def test_decimate_keeps_extremes_and_order(n, buckets, seed):
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.uniform(0.1, 1.0, n))
    y = rng.normal(size=n)
    xd, yd = decimate_minmax(x, y, buckets)
    assert len(xd) <= max(n, 2 * buckets + 4)
    assert np.all(np.diff(xd) > 0)                       # order kept
    assert xd[0] == x[0] and xd[-1] == x[-1]
    assert yd.max() == y.max() and yd.min() == y.min()   # every peak kept
    # every kept point is a real sample
    assert np.all(np.isin(xd, x))


# -------------------------------------------------------------------------------------- terminal

@pytest.mark.parametrize("j, text", [(0, "0 J"), (5.5, "5.50 J"), (812.3, "812 J"),
                                     (12345, "12.3 kJ"), (4.56e6, "4.56 MJ"), (-2500, "-2.50 kJ"),
                                     (0.0123, "12.3 mJ"), (3.55e-6, "3.55 µJ"), (1e-12, "0 J")])
def test_format_energy(j, text):
    assert format_energy(j) == text


@pytest.mark.parametrize("s, text", [(0.352, "0.352 s"), (12.44, "12.4 s"), (247, "4 min 07 s"),
                                     (3725, "1 h 02 min")])
def test_format_duration(s, text):
    assert format_duration(s) == text


@pytest.mark.parametrize("kwh, text", [(0.0167, "0.0167 kWh"), (9.39e-5, "0.0000939 kWh"),
                                       (-7.47e-6, "-0.00000747 kWh"), (0, "0 kWh"),
                                       (12.345, "12.35 kWh")])
def test_format_kwh(kwh, text):
    from energy.terminal import format_kwh
    assert format_kwh(kwh) == text


@pytest.mark.parametrize("o, r, text", [(100, 96.4, "-3.6 %"), (60200, 60173, "-0.04 %"),
                                        (100, 100 + 1e-9, "±0 %"), (0, 5, ""),
                                        (100, 150, "+50.0 %"), (-3.33e-3, 2.52, ""),
                                        (-100, -50, "")])
def test_format_change(o, r, text):
    from energy.terminal import format_change_pct
    assert format_change_pct(o, r) == text


def test_summary_table(result):
    text = format_summary(result.summary)
    s = result.summary
    assert "Cycle time" in text and "Total energy" in text and "kWh per part" in text
    assert format_energy(s["total_energy_j"]["original"]) in text
    assert f"Rapids: {s['rapids']}, replanned: {s['replanned_rapids']}" in text
    assert f"{s['savings_pct']:.2f} %" in text
    assert all(len(line) <= 80 for line in text.splitlines()[1:])


def test_top_reasons_order():
    assert top_reasons({"a": 1, "b": 5, "c": 5, "d": 2}, 3) == [("b", 5), ("c", 5), ("d", 2)]


def test_progress_bar_silent_off_terminal(tmp_path):
    with open(tmp_path / "err", "w") as fh:
        bar = ProgressBar(fh)
        assert not bar.enabled
        bar(5, 10)
        bar.close()
    assert (tmp_path / "err").read_text() == ""


def test_progress_bar_on_terminal():
    import io

    class Tty(io.StringIO):
        def isatty(self):
            return True
    out = Tty()
    bar = ProgressBar(out, interval_s=0.0)
    bar(50, 100)
    bar(100, 100)
    bar.close()
    assert "50.0 %" in out.getvalue() and "100.0 %" in out.getvalue()
    assert out.getvalue().endswith("\r\x1b[K")


@settings(max_examples=100, deadline=None)
@given(st.integers(3, 3000), st.integers(0, 2 ** 31), st.floats(0.05, 3.0))
def test_simplify_stays_within_tolerance(n, seed, tol):
    """Every dropped point is within ``tol`` px of the kept polyline (checked point by point
    against the segment between its kept neighbours)."""
    from energy.svg_plot import simplify
    rng = np.random.default_rng(seed)
    px = np.cumsum(rng.uniform(0.01, 1.0, n))
    py = np.cumsum(rng.normal(scale=rng.uniform(0.01, 3.0), size=n))
    idx = simplify(px, py, tol)
    assert idx[0] == 0 and idx[-1] == n - 1 and np.all(np.diff(idx) > 0)
    for a, b in zip(idx[:-1], idx[1:]):
        x0, y0, x1, y1 = px[a], py[a], px[b], py[b]
        xs, ys = px[a + 1:b] - x0, py[a + 1:b] - y0
        seg = math.hypot(x1 - x0, y1 - y0)
        d = np.abs(xs * (y1 - y0) - ys * (x1 - x0)) / seg if seg else np.hypot(xs, ys)
        assert np.all(d <= tol + 1e-9)


def test_source_text_shown_escaped(tmp_path):
    """The G-code of each listed segment and top rapid is read from the program (escaped)."""
    result = fake_audit.make_result(with_evil_text=False)
    prog = tmp_path / "p.ngc"
    prog.write_text("".join(f"G0 X{n} (<b>line {n}</b> & more)\r\n" for n in range(1, 60)),
                    newline="")
    result.path = str(prog)
    page = render_report(result)
    assert "<b>line" not in page
    c = Collector()
    c.feed(page)
    text = "".join(c.text)
    for planned, _ in result.top_rapids:
        assert f"G0 X{planned.line} (<b>line {planned.line}</b> & more)" in text
    assert "G0 X42 (<b>line 42</b> & more)" in text         # the last segment's line


def test_summary_lists_every_reason_group_opt_in_first_or_says_how_many_more():
    from energy.accounts import ReasonGroups
    g = ReasonGroups()
    for _ in range(50):
        g.add("single_axis")
    g.add("retract_not_allowed", 2.0, 50.0)
    for code in ("solve_failed", "current_limit", "no_saving"):
        g.add(code)
    summary = {"rapids": 60, "replanned_rapids": 6, "not_replanned": g.counts(),
               "not_replanned_groups": g.table()}
    text = format_summary(summary)
    lines = [ln.strip() for ln in text.splitlines() if " x " in ln]
    assert lines[0].startswith("1 x retract with other axes moving: Z 2.0 -> 50.0 mm")
    assert "--allow-retract" in text and "allow_retract" not in text.replace("--allow-retract", "")
    assert len(lines) == 5 and lines[1].startswith("50 x single-axis")
    short = format_summary(summary, reasons=3)
    assert "+ 3 more reason groups (3 rapids" in short
    assert all(len(line) <= 80 for line in short.splitlines())


def test_progress_eta_follows_the_recent_rate_not_the_slow_start():
    """A slow first line (solver set-up, kernel compilation) must not put the ETA off by hours:
    after it, 100 lines/s with 799 lines left is about 8 s, not the ~400 s of elapsed x left/done."""
    import io

    class Tty(io.StringIO):
        def isatty(self):
            return True
    now = [0.0]
    out = Tty()
    bar = ProgressBar(out, interval_s=0.0, window_s=5.0, clock=lambda: now[0])
    bar(0, 1000)
    now[0] = 100.0
    bar(1, 1000)
    for k in range(1, 21):
        now[0] = 100.0 + k * 0.1
        bar(1 + 10 * k, 1000)
    assert bar.eta_s(now[0], 201, 1000) == pytest.approx(7.99, rel=0.05)
    assert out.getvalue().rsplit("\r", 2)[-1].endswith("ETA 8 s\x1b[K")


def test_top_rapids_are_ranked_by_the_total_saving_a_plan_is_kept_for():
    """On vmc-yaskawa-sgmsh a replanned traverse is faster than the executable G00 and uses more
    axis energy: the section once headed "largest saving" listed only negative axis savings.
    It ranks by axis + stand-by + spindle energy over each rapid's time (hand arithmetic from the
    segment table here), every one of them positive, as a kept plan's must be."""
    pytest.importorskip("planner.replan")
    from energy.pipeline import audit
    from tests.conftest import SAMPLES
    r = audit(SAMPLES / "pocket_adaptive.ngc", "vmc-yaskawa-sgmsh", keep_top=3)
    page = render_report(r)
    section = page[page.index('id="top-rapids"'):page.index('id="segments"')]
    assert "Replanned rapids with the largest saving" in section
    rows = re.findall(r'<tr><td class="num"><a href="#rapid-\d+">#\d+</a></td>'
                      r'<td class="num">(\d+)</td>.*?data-value="([^"]+)">[^<]*</td></tr>', section)
    assert len(rows) == 3
    table = r.segment_table
    m = r.machine
    expected = {}
    for line, _ in rows:
        seg = table[(table["line"] == int(line)) & (table["kind"] == "rapid")]
        o, p = (seg[seg["version"] == v].iloc[0] for v in ("original", "replanned"))
        power = m.standby_power_w + (m.spindle_power_w if o["spindle_on"] else 0.0)
        expected[line] = (o["input_energy_j"] - p["input_energy_j"]
                          + power * (o["duration_s"] - p["duration_s"]))
        assert o["input_energy_j"] < p["input_energy_j"]          # the axes alone lose
    totals = [float(v) for _, v in rows]
    assert totals == sorted(totals, reverse=True) and min(totals) > 0
    for (line, v) in rows:
        assert float(v) == pytest.approx(expected[line], rel=1e-9)


@pytest.mark.parametrize("axis_pct, table, said", [
    (15.857, "-15.9 %", "(15.9 % of the axis energy)"),
    (0.1, "-0.10 %", "(0.10 % of the axis energy)"),
    (-10.62, "+10.6 %", "(the axis energy up 10.6 %)"),
    (-0.03, "+0.03 %", "(the axis energy up 0.03 %)"),      # was "(-0.0 % of the axis energy)"
    (0.001, "±0 %", "(the axis energy unchanged)"),
])
def test_savings_line_rounds_the_axis_energy_as_the_table_does(axis_pct, table, said):
    o = 1000.0
    r = o * (1 - axis_pct / 100)
    summary = {"axis_energy_j": {"original": o, "replanned": r}, "savings_pct": 1.0,
               "axis_savings_pct": axis_pct}
    text = format_summary(summary)
    assert table in next(ln for ln in text.splitlines() if "Axis energy" in ln)
    assert f"Savings: 1.00 % of the total energy {said}" in text


def test_summary_energies_get_the_digits_their_difference_needs():
    from energy.terminal import energy_pair, format_energy
    # the corpus's polarization program on vmc-yaskawa-sgmsh read "1.30 MJ  1.29 MJ  -0.02 %"
    o, r = 1_295_100.0, 1_294_800.0
    assert (format_energy(o), format_energy(r)) == ("1.30 MJ", "1.29 MJ")
    assert energy_pair(o, r) == ("1.295 MJ", "1.295 MJ")
    assert energy_pair(1_295_100.0, 1_294_100.0) == ("1.295 MJ", "1.294 MJ")
    assert energy_pair(9643.3, 9646.6) == ("9.643 kJ", "9.647 kJ")    # not 9.64 -> 9.65: +0.1 %
    assert energy_pair(285.35, 240.10) == ("285 J", "240 J")          # three figures suffice
    assert energy_pair(17486.6, 17493.2) == ("17.5 kJ", "17.5 kJ")
    assert format_energy(1234.5) == "1.23 kJ" and format_energy(0.00355) == "3.55 mJ"
    text = format_summary({"total_energy_j": {"original": o, "replanned": r}})
    assert "1.30 MJ" not in text and "1.295 MJ" in text


def test_rotary_axis_plotted_in_degrees_on_panels_of_its_own():
    """An A axis's position and speed are degrees and deg/s (the MCAP log's offcut.RotaryAxisState):
    they get their own panels, labelled so, and never share the millimetre panels of X/Y/Z."""
    res = fake_audit.make_result(with_evil_text=False)
    _, sims = res.top_rapids[0]
    for version in ("original", "replanned"):
        sims[version]["a"] = sims[version]["x"]       # the same curve, read as degrees
    page = render_report(res, generated="2026-01-01 00:00 UTC")
    body, = [b for b in re.findall(r'<article class="rapid" id="rapid-\d+">(.*?)</article>',
                                    page, re.S) if "<title>a original</title>" in b]
    panels = {re.search(r'class="ctitle">([^<]*)</text>', p).group(1):
              (re.search(r'y="14" text-anchor="end" class="tick">([^<]*)</text>', p).group(1),
               sorted(set(re.findall(r"<title>(\w) (?:original|replanned)</title>", p))))
              for p in re.findall(r"<svg.*?</svg>", body, re.S)}
    assert panels["Position"] == ("mm", ["x", "y", "z"])
    assert panels["Speed"] == ("mm/s", ["x", "y", "z"])
    assert panels["Angle"] == ("deg", ["a"])
    assert panels["Angular speed"] == ("deg/s", ["a"])
    assert panels["Current"] == ("A", ["a", "x", "y", "z"])
