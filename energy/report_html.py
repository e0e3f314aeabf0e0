"""The audit report: one self-contained HTML page an energy auditor hands to a shop manager.

``render_report(result)`` turns an :class:`energy.pipeline.AuditResult` into HTML text;
``write_report(result, path)`` writes it atomically. The page needs no network and no script: CSS
is inline, plots are inline SVG (:mod:`energy.svg_plot`), and a Content-Security-Policy forbids any
external resource, so what the browser shows is exactly what is in the file. Every piece of program
text (file name, reasons, source lines) is HTML-escaped. The summary numbers carry their exact value
in ``data-value`` and the whole summary is embedded as JSON (``<script type="application/json"
id="offcut-summary">``) so a reader's tool can pick them up.

Sections: headline figures; summary (original vs replanned); energy by category; time and energy per
tool; why rapids were not replanned; the replanned rapids with the largest total saving, each with
position, speed, current and voltage of every axis (original dashed); the per-segment table (capped
for huge programs: the full table is the ``--csv``).
"""

from __future__ import annotations

import datetime as _dt
import html
import json
import math
from typing import Iterable

import numpy as np
import pandas as pd

from energy.accounts import segment_table as segment_table_of
from energy.accounts import segment_saving_j
from energy.stock.view import stock_section
from energy.summary_json import jsonable  # noqa: F401 (the report's and the fleet's)
from gcode.atomic_file import write_text_atomic
from gcode.motion import ROTARY_AXES
from energy.svg_plot import AXIS_COLOURS, Series, line_chart, paired_bar_chart
from energy.terminal import (FORMATTERS, SUMMARY_ROWS, as_rapids_lines, difference, format_change_pct,
                             format_duration, format_energy, format_kwh, saving_text, top_reasons)
from energy.version import offcut_version

VERSIONS = ("original", "replanned")
#: Rows of the per-segment table shown in the page; beyond that only rapids are listed.
MAX_TABLE_ROWS = 3000
CATEGORY_LABELS = {"rapids": "Rapids (G00)",
                   "rapid_feeds": "G01 run as rapids (--fast-feed, air cuts)",
                   "feeds": "Feeds (G01)", "arcs": "Arcs (G02/G03)",
                   "dwell": "Dwell", "tool_change": "Tool change", "standby": "Stand-by",
                   "spindle": "Spindle", "cutting": "Cutting (k · volume)"}
#: The quantities plotted for each top rapid: (SimulatedAxis attribute, title, unit).
PLOT_QUANTITIES = (("position_mm", "Position", "mm"), ("speed_mm_s", "Speed", "mm/s"),
                   ("current_a", "Current", "A"), ("voltage_v", "Voltage", "V"))
#: A rotary axis (A/B/C) keeps its position and speed in the same attributes, in degrees: these
#: get a panel of their own, (title, unit), so millimetres and degrees never share a y scale.
ROTARY_PLOT_QUANTITIES = {"position_mm": ("Angle", "deg"), "speed_mm_s": ("Angular speed", "deg/s")}


def esc(text: object) -> str:
    return html.escape("" if text is None else str(text), quote=True)


# ----------------------------------------------------------------------------------------- tables

def _segment_column(df: pd.DataFrame) -> str:
    for name in ("segment", "segment_index", "index"):
        if name in df.columns:
            return name
    raise KeyError("accounts table has no segment index column")


META_COLUMNS = ("line", "kind", "tool", "rapid_class", "replanned", "reason_code", "reason",
                "spindle_on")


def wide_segment_table(table: pd.DataFrame) -> pd.DataFrame:
    """Segments as rows: the segment's line, kind, tool, class, replanned flag and reason (from the
    original version's row) and ``duration_s`` / ``input_energy_j`` of both versions side by
    side, plus ``saving_j``."""
    seg = _segment_column(table)
    wide = table.pivot_table(index=seg, columns="version",
                             values=["duration_s", "input_energy_j"], aggfunc="first")
    wide.columns = [f"{v}_{k}" for v, k in wide.columns]
    for col in ("duration_s_original", "duration_s_replanned", "input_energy_j_original",
                "input_energy_j_replanned"):
        if col not in wide.columns:
            wide[col] = np.nan
    wide["saving_j"] = wide["input_energy_j_original"] - wide["input_energy_j_replanned"]
    meta_cols = [c for c in META_COLUMNS if c in table.columns]
    if meta_cols:
        first = table.sort_values("version").drop_duplicates(seg).set_index(seg)[meta_cols]
        wide = wide.join(first)
    return wide


def _pair(summary: dict, key: str) -> "tuple[float, float]":
    v = summary.get(key) or {}
    return float(v.get("original", math.nan)), float(v.get("replanned", math.nan))


def num_cell(value: float, text: str, key: str = "") -> str:
    attrs = f' data-key="{esc(key)}"' if key else ""
    if value is not None and isinstance(value, (int, float)) and math.isfinite(value):
        attrs += f' data-value="{value!r}"'
    return f'<td class="num"{attrs}>{esc(text)}</td>'


def _change_cell(original: float, replanned: float) -> str:
    text = format_change_pct(original, replanned)
    cls = "num"
    if text and text.startswith("-"):
        cls += " better"
    elif text and text.startswith("+"):
        cls += " worse"
    return f'<td class="{cls}">{esc(text)}</td>'


def _summary_table(summary: dict) -> str:
    rows = []
    for label, key, kind in SUMMARY_ROWS:
        if not isinstance(summary.get(key), dict):
            continue
        o, r = _pair(summary, key)
        f = FORMATTERS[kind]
        rows.append(f"<tr><th scope=\"row\">{esc(label)}</th>{num_cell(o, f(o), key + '.original')}"
                    f"{num_cell(r, f(r), key + '.replanned')}"
                    f"{num_cell(difference(o, r), f(difference(o, r)))}"
                    f"{_change_cell(o, r)}</tr>")
    return ("<table class=\"summary\"><thead><tr><th></th><th>Original</th><th>Replanned</th>"
            "<th>Difference</th><th>Change</th></tr></thead><tbody>" + "".join(rows) +
            "</tbody></table>")


def _category_section(summary: dict) -> str:
    cats = summary.get("energy_by_category_j") or {}
    if not cats:
        return ""
    rows, bars_all, bars_axis = [], [], []
    total_o = sum(float(v.get("original", 0.0)) for v in cats.values())
    for name, v in cats.items():
        o, r = float(v.get("original", math.nan)), float(v.get("replanned", math.nan))
        label = CATEGORY_LABELS.get(name, name)
        share = f"{o / total_o * 100:.1f} %" if total_o else ""
        rows.append(f"<tr><th scope=\"row\">{esc(label)}</th>"
                    f"{num_cell(o, format_energy(o), 'energy_by_category_j.' + name + '.original')}"
                    f"{num_cell(r, format_energy(r), 'energy_by_category_j.' + name + '.replanned')}"
                    f"{num_cell(difference(o, r), format_energy(difference(o, r)))}{_change_cell(o, r)}"
                    f"<td class=\"num\">{esc(share)}</td></tr>")
        bars_all.append((label, o, r))
        if name in ("rapids", "rapid_feeds", "feeds", "arcs"):
            bars_axis.append((label, o, r))
    charts = paired_bar_chart(bars_all, value_format=format_energy, title="All categories")
    if bars_axis:
        charts += paired_bar_chart(bars_axis, value_format=format_energy,
                                   title="Axis drives only (the part offcut changes)")
    return ("<section id=\"categories\"><h2>Energy by category</h2>"
            "<div class=\"two\"><div><table><thead><tr><th></th><th>Original</th><th>Replanned</th>"
            "<th>Difference</th><th>Change</th><th>Share (orig.)</th></tr></thead><tbody>" +
            "".join(rows) + "</tbody></table>" + _legend_bars() + "</div><div class=\"charts\">" +
            charts + "</div></div></section>")


def _legend_bars() -> str:
    return ("<p class=\"legend\"><span class=\"sw orig\"></span>original "
            "<span class=\"sw repl\"></span>replanned</p>")


def _tool_values(entry: dict) -> "dict[str, tuple[float, float]]":
    """``{"time_s": (o, r), "energy_j": (o, r)}`` of one ``by_tool`` entry of the summary."""
    out = {}
    for key in ("time_s", "energy_j"):
        pair = entry.get(key) if isinstance(entry.get(key), dict) else {}
        out[key] = (float(pair.get("original", math.nan)), float(pair.get("replanned", math.nan)))
    return out


def _tool_section(summary: dict) -> str:
    by_tool = summary.get("by_tool") or {}
    if not by_tool:
        return ""
    rows = []
    has_axis = any(isinstance(e, dict) and isinstance(e.get("axis_energy_j"), dict)
                   for e in by_tool.values())
    for tool, entry in by_tool.items():
        entry = entry if isinstance(entry, dict) else {}
        v = _tool_values(entry)
        (to, tr), (eo, er) = v["time_s"], v["energy_j"]
        name = "no tool" if str(tool) in ("None", "", "-1", "0") else f"T{tool}"
        axis = ""
        if has_axis:
            a = entry.get("axis_energy_j") or {}
            ao, ar = float(a.get("original", math.nan)), float(a.get("replanned", math.nan))
            axis = (f"{num_cell(ao, format_energy(ao))}{num_cell(ar, format_energy(ar))}"
                    f"{_change_cell(ao, ar)}")
        rows.append(f"<tr><th scope=\"row\">{esc(name)}</th>"
                    f"{num_cell(to, format_duration(to))}{num_cell(tr, format_duration(tr))}"
                    f"{axis}{num_cell(eo, format_energy(eo))}{num_cell(er, format_energy(er))}"
                    f"{_change_cell(eo, er)}</tr>")
    head_axis = ("<th>Axis energy, original</th><th>Axis energy, replanned</th><th>Change</th>"
                 if has_axis else "")
    return ("<section id=\"tools\"><h2>Time and energy per tool</h2>"
            "<p>Energy per tool includes the stand-by and spindle energy (and with a material the cutting "
            "energy) of the time that tool is in "
            "the spindle.</p><table><thead><tr><th>Tool</th>"
            "<th>Time, original</th><th>Time, replanned</th>" + head_axis +
            "<th>Energy, original</th><th>Energy, replanned</th><th>Change</th></tr></thead>"
            "<tbody>" + "".join(rows) + "</tbody></table></section>")


def _reasons_section(summary: dict) -> str:
    groups = summary.get("not_replanned_groups")
    if groups is None:      # a summary without the grouped table: codes and counts only
        groups = [{"code": c, "count": n, "text": c} for c, n in
                  top_reasons(summary.get("not_replanned"), n=None)]
    rapids = summary.get("rapids", 0)
    done = summary.get("replanned_rapids", 0)
    head = (f"<p>{esc(done)} of {esc(rapids)} rapids were replanned. Every rapid that was not keeps "
            f"its original G00; the reasons (the ones you can opt in first):</p>")
    # feed moves run as rapids (--fast-feed, --replan-air-cuts): what they gain, as the terminal
    head = "".join(f"<p>{esc(line)}</p>" for line in as_rapids_lines(summary)) + head
    if not groups:
        return f"<section id=\"reasons\"><h2>Rapids not replanned</h2>{head}<p>none</p></section>"
    rows = "".join(f"<tr><td class=\"num\">{esc(g['count'])}</td><td><code>{esc(g['code'])}</code>"
                   f"</td><td>{esc(g['text'])}</td></tr>" for g in groups)
    return (f"<section id=\"reasons\"><h2>Rapids not replanned</h2>{head}<table><thead><tr>"
            f"<th>Count</th><th>Code</th><th>Reason</th></tr></thead><tbody>{rows}</tbody></table>"
            f"</section>")


# ----------------------------------------------------------------------------------- top rapids

def _sim_energy(sims: dict) -> float:
    total = 0.0
    for sim in sims.values():
        e = getattr(sim, "energy_j", None)
        if e is not None and len(e):
            total += float(e[-1] - e[0]) if len(e) > 1 else float(e[-1])
    return total


def _sim_duration(sims: dict) -> float:
    return max((float(s.t_s[-1] - s.t_s[0]) for s in sims.values() if len(s.t_s)), default=0.0)


def _rapid_figures(planned, sims_by_version: dict) -> str:
    orig = sims_by_version.get("original", {})
    repl = sims_by_version.get("replanned", {})
    axes = [a for a in AXIS_COLOURS if a in orig or a in repl] + \
        [a for a in list(orig) + list(repl) if a not in AXIS_COLOURS]
    axes = list(dict.fromkeys(axes))
    plan = getattr(planned, "plan", None)
    roles = dict(getattr(plan, "roles", {}) or {})
    panels = []
    pmsm = any(getattr(sim, "current_d_a", None) is not None
               for sims in (orig, repl) for sim in sims.values())
    rotary = [a for a in axes if a in ROTARY_AXES]
    linear = [a for a in axes if a not in ROTARY_AXES]
    panel_specs = []                 # (title, unit, attribute, axes plotted)
    for attr, title, unit in PLOT_QUANTITIES:
        if pmsm and attr in ("current_a", "voltage_v"):
            title += " (q axis)"     # the torque-producing component of a PMSM drive
        if attr in ROTARY_PLOT_QUANTITIES and rotary:
            if linear:
                panel_specs.append((title, unit, attr, linear))
            panel_specs.append((*ROTARY_PLOT_QUANTITIES[attr], attr, rotary))
        else:
            panel_specs.append((title, unit, attr, axes))
    for title, unit, attr, panel_axes in panel_specs:
        series = []
        for ax in panel_axes:
            colour = AXIS_COLOURS.get(ax, "#555")
            for version, sims, dashed in (("original", orig, True), ("replanned", repl, False)):
                sim = sims.get(ax)
                y = getattr(sim, attr, None) if sim is not None else None
                if y is None:
                    continue
                t = np.asarray(sim.t_s, float)
                series.append(Series(t - t[0], np.asarray(y, float), colour, dashed,
                                     f"{ax} {version}"))
        panels.append(line_chart(series, title=title, y_label=unit))
    legend = " ".join(
        f"<span class=\"ax\"><span class=\"ln\" style=\"border-color:{AXIS_COLOURS.get(a, '#555')}\">"
        f"</span>{esc(a.upper())} <small>{esc(roles.get(a, ''))}</small></span>" for a in axes)
    legend += (" <span class=\"ax\"><span class=\"ln dashed\"></span>original G00</span>"
               " <span class=\"ax\"><span class=\"ln\"></span>replanned</span>")
    return f"<div class=\"legend\">{legend}</div><div class=\"panels\">{''.join(panels)}</div>"


def _top_rapids_section(result, seg_energy: "dict[tuple[str, int], float]",
                        source_lines: "dict[int, str]",
                        spindle_on: "dict[int, bool] | None" = None,
                        seg_time: "dict[tuple[str, int], float] | None" = None) -> str:
    """The replanned rapids ranked by their total saving — axis energy plus stand-by and spindle
    energy over their time, what a plan is kept for — each with its axis figures beside it (on a
    machine whose plans are faster than its G00s, the axis energy alone can rise)."""
    tops = list(getattr(result, "top_rapids", None) or [])
    head = "<section id=\"top-rapids\"><h2>Replanned rapids with the largest saving</h2>"
    if not tops:
        return head + "<p>No rapid was replanned.</p></section>"
    machine = getattr(result, "machine", None)
    items = []
    for planned, sims in tops:
        idx = planned.index
        eo = seg_energy.get(("original", idx), _sim_energy(sims.get("original", {})))
        er = seg_energy.get(("replanned", idx), _sim_energy(sims.get("replanned", {})))
        plan = getattr(planned, "plan", None)
        to = float(getattr(plan, "conventional_duration_s", 0.0) or planned.duration_s)
        tr = float(plan.duration_s) if plan is not None else to
        to = (seg_time or {}).get(("original", idx), to)       # as simulated and accounted
        tr = (seg_time or {}).get(("replanned", idx), tr)
        total = eo - er
        if machine is not None:
            spin = bool((spindle_on or {}).get(int(idx), False))
            total = segment_saving_j(machine, {"original": to, "replanned": tr},
                                     {"original": eo, "replanned": er}, spin)
        items.append((total, planned, sims, eo, er, to, tr))
    items.sort(key=lambda it: -it[0])
    out = [head, "<p>Ranked by the total saving: the axis energy plus the stand-by (and, while the "
           "spindle turns, spindle) energy of the rapid's time, as a plan is kept only when that is "
           "lower than its G00's. Simulated drive states of each axis; the original G00 dashed, the "
           "replanned move solid. Roles: OT = optimal-time axis (sets the move time), OE = "
           "optimal-energy axes (arrive at the same time with the least copper loss).</p>"]
    index_rows = []
    for rank, (total, planned, sims, eo, er, to, tr) in enumerate(items, 1):
        axis = eo - er
        pct = f"{axis / eo * 100:.1f} %" if eo else ""
        index_rows.append(
            f"<tr><td class=\"num\"><a href=\"#rapid-{rank}\">#{rank}</a></td>"
            f"<td class=\"num\">{esc(planned.line)}</td><td>{esc(planned.rapid_class or '')}</td>"
            f"<td class=\"num\">{esc(format_duration(to))} → {esc(format_duration(tr))}</td>"
            f"{num_cell(eo, format_energy(eo))}{num_cell(er, format_energy(er))}"
            f"{num_cell(axis, format_energy(axis))}<td class=\"num\">{esc(pct)}</td>"
            f"{num_cell(total, format_energy(total))}</tr>")
    out.append("<table class=\"topindex\"><thead><tr><th>Rank</th><th>Line</th><th>Class</th>"
               "<th>Time</th><th>Axis energy, original</th><th>Axis energy, replanned</th>"
               "<th>Axis saving</th><th>Axis saving %</th><th>Total saving</th></tr></thead><tbody>"
               + "".join(index_rows) + "</tbody></table>")
    for rank, (total, planned, sims, eo, er, to, tr) in enumerate(items, 1):
        plan = getattr(planned, "plan", None)
        src = source_lines.get(planned.line)
        roles = ", ".join(f"{a.upper()} {r}" for a, r in (getattr(plan, "roles", {}) or {}).items()
                          if r != "still")
        out.append(
            f"<article class=\"rapid\" id=\"rapid-{rank}\"><h3>#{rank} · line {esc(planned.line)}"
            f" · {esc(planned.rapid_class or '')}</h3>"
            + (f"<pre class=\"src\">{esc(src)}</pre>" if src is not None else "") +
            f"<p class=\"facts\">time {esc(format_duration(to))} → {esc(format_duration(tr))}"
            f" · <b>{esc(saving_text(total, eo, er, arrow='→'))}</b>"
            + (f" · {esc(roles)}" if roles else "") + "</p>"
            + _rapid_figures(planned, sims) + "</article>")
    out.append("</section>")
    return "".join(out)


# --------------------------------------------------------------------------- per-segment table

def _records_by_index(result) -> dict:
    return {int(getattr(s, "index")): s for s in (getattr(result, "segments", None) or [])}


def _missing(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def shown_segments(wide: pd.DataFrame, max_rows: int, counts: "dict | None" = None
                   ) -> "tuple[list, str]":
    """The segment indices the page lists and the note saying what was left out: every segment
    up to ``max_rows``, else the rapids only (the first ``max_rows`` of them). ``counts``: the
    summary's ``segment_counts`` (what the program has, named as in the JSON)."""
    indices = list(wide.index)
    if len(indices) <= max_rows:
        return indices, ""
    has = (f"{counts['moves']:,} moves (rapids, feeds, arcs) in {counts['segments']:,} segments"
           if counts else f"{len(indices):,} simulated segments")
    rclass = wide["rapid_class"] if "rapid_class" in wide else pd.Series(None, index=wide.index)
    kind = wide["kind"] if "kind" in wide else pd.Series("", index=wide.index)
    rapid_idx = list(wide.index[rclass.notna().to_numpy() | (kind == "rapid").to_numpy()])
    shown = rapid_idx[:max_rows]
    note = (f"<p class=\"note\">This program has {has}; the page lists the "
            f"{len(shown):,} rapid segments{' (first ones)' if len(rapid_idx) > max_rows else ''}"
            f" only — feeds and arcs move identically in both versions. The full table of every "
            f"segment is the CSV (<code>offcut audit FILE --csv OUT.csv</code>).</p>")
    return shown, note


def _segments_section(result, wide: pd.DataFrame, indices: list, note: str,
                      source_lines: "dict[int, str]") -> str:
    records = _records_by_index(result)
    rows = []
    get = wide.loc[indices].to_dict("index")    # only the rows shown (a huge program has 1e6)
    for i in indices:
        w = get[i]
        rec = records.get(int(i))
        kind = w.get("kind", getattr(rec, "kind", ""))
        line = w.get("line", getattr(rec, "line", ""))
        tool = w.get("tool", getattr(rec, "tool", None))
        rclass = w.get("rapid_class", getattr(rec, "rapid_class", None))
        replanned = bool(w.get("replanned", False))
        reason = w.get("reason", getattr(rec, "reason", "")) or ""
        if _missing(rclass):
            rclass, status = "", ""
        elif replanned:
            roles = getattr(rec, "roles", {}) or {}
            status = "replanned " + " ".join(f"{a.upper()}:{r}" for a, r in roles.items()
                                             if r != "still")
        else:
            status = reason or "not replanned"
        tool_text = "" if _missing(tool) or tool in (0, -1) else f"T{int(tool)}"
        saving = w["saving_j"]
        cls = " class=\"hl\"" if replanned else ""
        rows.append(
            f"<tr{cls}><td class=\"num\">{esc(int(i))}</td><td class=\"num\">{esc(line)}</td>"
            f"<td>{esc(kind)}</td><td>{esc(rclass)}</td><td>{esc(tool_text)}</td>"
            f"{num_cell(w['duration_s_original'], _fmt_s(w['duration_s_original']))}"
            f"{num_cell(w['duration_s_replanned'], _fmt_s(w['duration_s_replanned']))}"
            f"{num_cell(w['input_energy_j_original'], _fmt_j(w['input_energy_j_original']))}"
            f"{num_cell(w['input_energy_j_replanned'], _fmt_j(w['input_energy_j_replanned']))}"
            f"{num_cell(saving, _fmt_j(saving) if abs(saving) >= 5e-4 else '')}"
            f"<td class=\"why\">{esc(status)}</td>"
            f"<td class=\"code\">{esc(_clip(source_lines.get(line, '')))}</td></tr>")
    return ("<section id=\"segments\"><h2>Every segment</h2>" + note +
            "<p>Axis energy is the net electrical input of all axis drives (∫ v·i dt, regeneration "
            "counted); stand-by and spindle energy are not in this table.</p>"
            "<div class=\"scroll\"><table class=\"segments\"><thead><tr><th>#</th><th>Line</th>"
            "<th>Kind</th><th>Class</th><th>Tool</th><th>Time orig. [s]</th>"
            "<th>Time repl. [s]</th><th>Energy orig. [J]</th><th>Energy repl. [J]</th>"
            "<th>Saving [J]</th><th>Replanning</th><th>G-code</th></tr></thead><tbody>" +
            "".join(rows) +
            "</tbody></table></div></section>")


def _clip(text: str, n: int = 60) -> str:
    text = text.strip()
    return text if len(text) <= n else text[:n - 1] + "…"


def _fmt_s(v: float) -> str:
    return "" if v is None or not math.isfinite(v) else f"{v:.4f}"


def _fmt_j(v: float) -> str:
    return "" if v is None or not math.isfinite(v) else f"{v:.3f}"


def read_source_lines(path, wanted: Iterable[int]) -> "dict[int, str]":
    """The text of the given 1-based line numbers of ``path`` (one streaming pass; {} if the
    program is not a readable file)."""
    wanted = set(int(w) for w in wanted if w)
    out: dict[int, str] = {}
    if not wanted or not isinstance(path, (str, bytes)) and not hasattr(path, "__fspath__"):
        return out
    try:
        last = max(wanted)
        with open(path, encoding="utf-8", errors="replace", newline="") as fh:
            for n, text in enumerate(fh, 1):
                if n in wanted:
                    out[n] = text.rstrip("\r\n")
                if n >= last:
                    break
    except (OSError, ValueError):
        return {}
    return out


# -------------------------------------------------------------------------------------- page

CSS = """
:root{--fg:#1f2328;--muted:#59636e;--line:#d1d9e0;--bg:#f6f8fa;--good:#1a7f37;--bad:#cf222e}
*{box-sizing:border-box}
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,"Helvetica Neue",Arial,sans-serif;
color:var(--fg);margin:0;background:#fff}
header{background:#24292f;color:#fff;padding:18px 32px}
header h1{margin:0 0 4px;font-size:22px;font-weight:600;word-break:break-all}
header p{margin:0;color:#c9d1d9;font-size:13px}
main{padding:8px 32px 40px;max-width:1400px}
h2{font-size:18px;border-bottom:1px solid var(--line);padding-bottom:4px;margin-top:32px}
h3{font-size:15px;margin:0 0 4px}
.cards{display:flex;flex-wrap:wrap;gap:12px;margin:20px 0 8px}
.card{border:1px solid var(--line);border-radius:8px;padding:10px 16px;min-width:170px;background:var(--bg)}
.card .v{font-size:24px;font-weight:600}
.card .k{color:var(--muted);font-size:12px;text-transform:uppercase;letter-spacing:.04em}
.card .s{color:var(--muted);font-size:12px}
.card.good .v{color:var(--good)}
table{border-collapse:collapse;margin:8px 0}
th,td{padding:4px 10px;border-bottom:1px solid var(--line);text-align:left;vertical-align:top}
thead th{background:var(--bg);font-weight:600;font-size:13px;position:sticky;top:0}
td.num,th.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
td.better{color:var(--good);font-weight:600}td.worse{color:var(--bad);font-weight:600}
table.summary th[scope=row]{white-space:nowrap}
.two{display:flex;flex-wrap:wrap;gap:24px;align-items:flex-start}
.charts svg{display:block;margin-bottom:10px}
svg.chart text{font:11px system-ui,sans-serif;fill:#444}
svg.chart text.ctitle{font-weight:600;fill:#1f2328;font-size:12px}
svg.chart text.blabel{font-size:12px;fill:#1f2328}
.legend{color:var(--muted);font-size:12px;margin:4px 0}
.legend .sw{display:inline-block;width:12px;height:10px;margin:0 4px 0 10px;vertical-align:middle}
.sw.orig{background:#9aa0a6}.sw.repl{background:#1a7f37}
.legend .ax{margin-right:14px;white-space:nowrap}
.legend .ln{display:inline-block;width:22px;border-top:2px solid #555;margin-right:5px;vertical-align:middle}
.legend .ln.dashed{border-top-style:dashed}
article.rapid{border:1px solid var(--line);border-radius:8px;padding:12px 16px;margin:14px 0;
break-inside:avoid}
.facts{margin:2px 0 6px}
pre.src{background:var(--bg);padding:4px 8px;border-radius:4px;margin:4px 0;white-space:pre-wrap;
word-break:break-all;font-size:12px}
.panels{display:grid;grid-template-columns:repeat(auto-fill,minmax(280px,1fr));gap:6px}
.panels svg{width:100%;height:auto;display:block}
.scroll{max-height:720px;overflow:auto;border:1px solid var(--line)}
table.segments{margin:0;font-size:12px;width:100%}
table.segments tr.hl td{background:#f0fff4}
table.segments td{white-space:nowrap}table.segments td.why{white-space:normal;min-width:220px}
td.why{color:var(--muted);max-width:360px}
td.code{font:11px ui-monospace,SFMono-Regular,Menlo,Consolas,monospace;white-space:pre;color:#444}
.note{background:#fff8c5;border:1px solid #d4a72c;padding:6px 10px;border-radius:6px}
.warning{background:#ffebe9;border:1px solid #cf222e;padding:6px 10px;border-radius:6px}
p.machine{color:var(--muted);font-size:12px;max-width:1000px}
a{color:#0969da}
footer{color:var(--muted);font-size:12px;padding:16px 32px;border-top:1px solid var(--line)}
@media print{.scroll{max-height:none;overflow:visible}thead th{position:static}}
"""

CSP = "default-src 'none'; style-src 'unsafe-inline'; img-src data:"


def _cards(summary: dict) -> str:
    to, tr = _pair(summary, "total_energy_j")
    ao, ar = _pair(summary, "axis_energy_j")
    co, cr = _pair(summary, "cycle_time_s")
    ko, kr = _pair(summary, "total_kwh")
    sav = summary.get("savings_pct")
    axs = summary.get("axis_savings_pct")
    cards = [
        ("good" if (sav or 0) > 0 else "", "Total energy saved",
         f"{sav:.2f} %" if sav is not None else "-",
         f"per part: {saving_text(to - tr, ao, ar, arrow='→')}", "savings_pct", sav),
        ("good" if (axs or 0) > 0 else "", "Axis energy saved",
         f"{axs:.1f} %" if axs is not None else "-",
         f"{format_energy(ao)} → {format_energy(ar)}", "axis_savings_pct", axs),
        ("", "Cycle time", format_duration(cr), f"original {format_duration(co)}",
         "cycle_time_s.replanned", cr),
        ("", "Energy per part", format_kwh(kr), f"original {format_kwh(ko)}",
         "total_kwh.replanned", kr),
        ("", "Rapids replanned", f"{summary.get('replanned_rapids', 0)} / {summary.get('rapids', 0)}",
         "the others keep their G00", "replanned_rapids", summary.get("replanned_rapids")),
    ]
    out = []
    for cls, k, v, s, key, value in cards:
        attr = f' data-value="{value!r}"' if isinstance(value, (int, float)) else ""
        out.append(f"<div class=\"card {cls}\"><div class=\"k\">{esc(k)}</div>"
                   f"<div class=\"v\" data-key=\"{esc(key)}\"{attr}>{esc(v)}</div>"
                   f"<div class=\"s\">{esc(s)}</div></div>")
    return "<div class=\"cards\">" + "".join(out) + "</div>"


def _slower_note(result) -> str:
    """Why the replanned cycle time can exceed the original's: the thesis's G00 reference needs
    more voltage or current than the drive has (or up to one control period less than a sampled
    drive needs); the replanned move takes the drive's true minimum time. The executable G00 is
    never faster than OT."""
    slower = [r for r in (getattr(result, "segments", None) or [])
              if getattr(r, "replanned", False)
              and r.duration_replanned_s > r.duration_original_s + 1e-12]
    if not slower:
        return ""
    extra = sum(r.duration_replanned_s - r.duration_original_s for r in slower)
    return (f"<p class=\"note\">{len(slower)} replanned rapid{'s' if len(slower) != 1 else ''} "
            f"take{'' if len(slower) != 1 else 's'} {esc(format_duration(extra))} longer in total "
            f"than the original G00 reference: the thesis's nominal reference (g00_reference = "
            f"\"thesis\") asks for more voltage or current than the drive has, or is up to one "
            f"control period shorter than a sampled drive can move, so the machine cannot follow "
            f"it either; the replanned move takes the drive's true minimum time.</p>")


def _machine_note(machine, name: str, description: str) -> str:
    facts = []
    for attr, label, unit in (("standby_power_w", "stand-by power", "W"),
                              ("spindle_power_w", "spindle power", "W"),
                              ("tool_change_time_s", "tool change", "s"),
                              ("sample_time_s", "control period", "s"),
                              ("g00_mode", "G00", "")):
        v = getattr(machine, attr, None)
        if v is not None:
            facts.append(f"{label} {v:g} {unit}".strip() if isinstance(v, (int, float))
                         else f"{label} {v}")
    axes = getattr(machine, "axes", None)
    if axes:
        facts.append("axes " + ", ".join(f"{a.upper()} ({getattr(ax.motor, 'kind', '?')})"
                                         for a, ax in axes.items()))
    return (f"<p class=\"machine\"><b>Machine {esc(name)}</b>"
            + (f": {esc(description)}" if description else "")
            + (f" <span>({esc('; '.join(facts))})</span>" if facts else "") + "</p>")


def json_for_script(obj) -> str:
    text = json.dumps(obj, default=_json_default, allow_nan=False, sort_keys=False)
    # inside <script> only "</" can end the element; escape it (and <!-- for old parsers)
    return text.replace("</", "<\\/").replace("<!--", "<\\!--")


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return str(o)


def render_report(result, *, max_rows: int = MAX_TABLE_ROWS, generated: "str | None" = None,
                  segment_table: "pd.DataFrame | None" = None) -> str:
    """The report page for ``result`` (an ``AuditResult``) as HTML text."""
    summary = result.summary
    table = segment_table if segment_table is not None else getattr(result, "segment_table", None)
    if table is None:
        table = segment_table_of(result.accounts)
    wide = wide_segment_table(table)
    tops = list(getattr(result, "top_rapids", None) or [])
    seg_energy, seg_time, spindle_on = {}, {}, {}
    for planned, _ in tops:
        if planned.index in wide.index:
            for version in VERSIONS:
                v = float(wide.at[planned.index, f"input_energy_j_{version}"])
                if math.isfinite(v):
                    seg_energy[(version, int(planned.index))] = v
                t = float(wide.at[planned.index, f"duration_s_{version}"])
                if math.isfinite(t):
                    seg_time[(version, int(planned.index))] = t
            if "spindle_on" in wide.columns:
                spindle_on[int(planned.index)] = bool(wide.at[planned.index, "spindle_on"])
    indices, note = shown_segments(wide, max_rows, summary.get("segment_counts"))
    wanted = [p.line for p, _ in tops]
    if "line" in wide.columns:
        wanted += [int(v) for v in wide.loc[indices, "line"].tolist() if not _missing(v)]
    source_lines = read_source_lines(getattr(result, "path", None), wanted)
    machine = getattr(result, "machine", None)
    machine_name = getattr(machine, "name", None) or summary.get("machine") or ""
    machine_desc = getattr(machine, "description", "") or ""
    path = getattr(result, "path", None) or summary.get("file") or "program"
    generated = generated or _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    dialect = getattr(result, "dialect", "") or ""
    title = f"Energy audit: {path}"
    parts = [
        "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">",
        f"<meta http-equiv=\"Content-Security-Policy\" content=\"{CSP}\">",
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">",
        f"<meta name=\"generator\" content=\"offcut {esc(offcut_version())}\">",
        f"<title>{esc(title)}</title><style>{CSS}</style></head><body>",
        f"<header><h1>{esc(title)}</h1><p>machine <b>{esc(machine_name)}</b>"
        + (f" · dialect {esc(dialect)}" if dialect else "")
        + f" · {esc(generated)} · offcut {esc(offcut_version())}</p></header><main>",
        _cards(summary),
        "".join(f"<p class=\"warning\" role=\"alert\"><b>Warning:</b> {esc(w)}</p>"
                for w in summary.get("warnings") or ()),
        "<section id=\"summary\"><h2>Summary</h2>"
        "<p>The same program moved two ways on the same simulated machine: <b>original</b> — every "
        "G00 as the control executes it today; <b>replanned</b> — each eligible multi-axis rapid "
        "replanned so that its slowest axis moves in optimal time and the others with optimal "
        "energy, all arriving together, never later than the G00 the machine can actually execute. Stand-by energy is the machine's "
        "stand-by power over the cycle time; spindle energy its power while the spindle turns.</p>",
        _summary_table(summary), _slower_note(result),
        _machine_note(machine, machine_name, machine_desc), "</section>",
        _category_section(summary),
        _tool_section(summary),
        stock_section(getattr(result, "stock", None), summary.get("stock")),
        _reasons_section(summary),
        _top_rapids_section(result, seg_energy, source_lines, spindle_on, seg_time),
        _segments_section(result, wide, indices, note, source_lines),
        "</main><footer>Generated by offcut from a closed-loop simulation of the axis drives at the "
        "machine's control period; the figures are model estimates, not measurements.</footer>",
        "<script type=\"application/json\" id=\"offcut-summary\">"
        + json_for_script(jsonable(summary)) + "</script>",
        "</body></html>\n",
    ]
    return "".join(parts)


def write_report(result, path, **kwargs) -> None:
    """Render and write the report atomically (temporary file in the same folder, then rename)."""
    write_text_atomic(path, render_report(result, **kwargs))
