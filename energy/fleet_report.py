"""The library audit's page (``fleet.html``): where a shop's energy goes, program by program and
machine by machine, and what replanning would save.

Self-contained like the per-program report (``energy.report_html``: same CSS, same
Content-Security-Policy, no script, no network): headline figures; machines ranked by the energy
of the library; programs ranked by energy per part (kWh) and by saving; the rapids by class and
the reasons rapids kept their G00; the warnings of each audit (what was not simulated and its
share of the program's lines, and the others an audit prints); the programs that failed with
their error; links to the
per-program reports written beside it. Every number shown carries its exact value
(``data-value``) and the fleet summary is embedded as JSON (``id="offcut-fleet"``).
"""

from __future__ import annotations

import datetime as _dt
import json
import math

import pandas as pd

from energy.report_html import CSP, CSS, esc, json_for_script, num_cell, jsonable
from energy.version import offcut_version
from energy.svg_plot import paired_bar_chart
from energy.terminal import format_duration, format_energy, format_kwh

#: Programs listed in each ranking (the full table is programs.csv / programs.parquet).
MAX_RANKED = 200


def _pct(value) -> str:
    return "" if value is None or not math.isfinite(value) else f"{value:.2f} %"


def _cards(summary: dict) -> str:
    e = summary["total_energy_j"]
    rate = summary["plan_cache"]["hit_rate"]
    cards = [
        ("Programs audited", f"{summary['ok']} / {summary['tasks']}",
         f"{summary['programs']} programs × {len(summary['machines'])} machines", "ok",
         summary["ok"]),
        ("Energy, whole library", format_kwh(e["original"] / 3.6e6),
         f"replanned {format_kwh(e['replanned'] / 3.6e6)}", "total_kwh.original",
         e["original"] / 3.6e6),
        ("Saving", _pct(summary["savings_pct"]), f"{format_energy(summary['saving_j'])} per "
         f"library run", "savings_pct", summary["savings_pct"]),
        ("Rapids replanned", f"{summary['replanned_rapids']} / {summary['rapids']}",
         "the others keep their G00", "replanned_rapids", summary["replanned_rapids"]),
        ("Plan cache hit rate", _pct(rate * 100.0) if rate is not None else "-",
         f"{summary['plan_cache']['hits']} read, {summary['plan_cache']['misses']} solved",
         "plan_cache.hit_rate_pct", None if rate is None else rate * 100.0),
    ]
    cached = (summary.get("result_cache") or {}).get("hits", 0)
    if cached:
        cards.append(("Audits read back", f"{cached} / {summary['ok']}",
                      "unchanged since an earlier run: not audited again", "result_cache.hits",
                      cached))
    warned = summary.get("warnings") or {}
    if warned.get("audits"):
        cards.append(("Audits with warnings", f"{warned['audits']} / {summary['ok']}",
                      f"{warned['not_simulated_audits']} with constructs not simulated",
                      "warnings.audits", warned["audits"]))
    out = []
    for k, v, s, key, value in cards:
        attr = f' data-value="{value!r}"' if isinstance(value, (int, float)) else ""
        out.append(f"<div class=\"card\"><div class=\"k\">{esc(k)}</div>"
                   f"<div class=\"v\" data-key=\"{esc(key)}\"{attr}>{esc(v)}</div>"
                   f"<div class=\"s\">{esc(s)}</div></div>")
    return "<div class=\"cards\">" + "".join(out) + "</div>"


def _machines_section(summary: dict) -> str:
    rows, bars = [], []
    ranked = sorted(summary["by_machine"].items(),
                    key=lambda kv: (-kv[1]["total_energy_j"]["original"], kv[0]))
    for name, m in ranked:
        e, k = m["total_energy_j"], m["mean_kwh_per_part"]
        key = f"by_machine.{name}"
        rows.append(
            f"<tr><th scope=\"row\">{esc(name)}</th><td class=\"num\">{esc(m['programs'])}</td>"
            f"<td class=\"num\">{esc(m['failed'])}</td>"
            f"{num_cell(e['original'], format_energy(e['original']), key + '.total_energy_j.original')}"
            f"{num_cell(e['replanned'], format_energy(e['replanned']), key + '.total_energy_j.replanned')}"
            f"{num_cell(k['original'], format_kwh(k['original']), key + '.mean_kwh_per_part.original')}"
            f"{num_cell(m['saving_j'], format_energy(m['saving_j']), key + '.saving_j')}"
            f"{num_cell(m['savings_pct'], _pct(m['savings_pct']), key + '.savings_pct')}</tr>")
        bars.append((name, e["original"], e["replanned"]))
    chart = paired_bar_chart(bars, value_format=format_energy, title="Energy of the library")
    return ("<section id=\"machines\"><h2>Machines, by the energy of the library</h2>"
            "<div class=\"two\"><div><table><thead><tr><th>Machine</th><th>Programs</th>"
            "<th>Failed</th><th>Energy, original</th><th>Energy, replanned</th>"
            "<th>Mean kWh per part</th><th>Saving</th><th>Saving %</th></tr></thead><tbody>"
            + "".join(rows) + "</tbody></table></div><div class=\"charts\">" + chart +
            "</div></div></section>")


def _program_rows(ok: pd.DataFrame, links: "dict[int, str]") -> str:
    rows = []
    for index, r in ok.iterrows():
        link = links.get(int(index))
        name = (f"<a href=\"{esc(link)}\">{esc(r['file'])}</a>" if link else esc(r["file"]))
        ko, kr = float(r["total_kwh_original"]), float(r["total_kwh_replanned"])
        saving = float(r["total_energy_j_original"] - r["total_energy_j_replanned"])
        key = f"programs.{int(index)}"
        rows.append(
            f"<tr><td class=\"prog\">{name}</td><td>{esc(r['machine'])}</td>"
            f"{_dialect_cell(r)}"
            f"{num_cell(ko, format_kwh(ko), key + '.total_kwh_original')}"
            f"{num_cell(kr, format_kwh(kr), key + '.total_kwh_replanned')}"
            f"{num_cell(saving, format_energy(saving), key + '.saving_j')}"
            f"{num_cell(float(r['savings_pct']), _pct(float(r['savings_pct'])), key + '.savings_pct')}"
            f"<td class=\"num\">{esc(format_duration(float(r['cycle_time_s_original'])))}</td>"
            f"<td class=\"num\">{esc(int(r['replanned_rapids']))} / {esc(int(r['rapids']))}</td>"
            f"{_warning_cell(r, key)}</tr>")
    return "".join(rows)


def _row_warnings(row) -> "list[str]":
    """The warnings of a programs-table row (its JSON ``warnings`` and ``stock_warnings``)."""
    out: "list[str]" = []
    for key in ("warnings", "stock_warnings"):
        text = row.get(key)
        if isinstance(text, str) and text:
            out += json.loads(text)
    return out


def _not_simulated_note(r) -> str:
    codes = r.get("not_simulated_codes")
    if not isinstance(codes, str) or not codes:
        return ""
    return f"not simulated: {codes}, {float(r['not_simulated_lines_pct']):.1f} % of the lines"


def _warning_cell(r, key: str) -> str:
    """How many warnings the audit has, with what was not simulated (codes, share of lines)."""
    n = r.get("warning_count")
    n = 0 if n is None or pd.isna(n) else int(n)
    if not n:
        return "<td></td>"
    note = _not_simulated_note(r)
    text = f" warning{'s' if n != 1 else ''}" + (f" ({note})" if note else "")
    return (f"<td class=\"warn\"><a href=\"#warning-{esc(key)}\"><span data-key=\""
            f"{esc(key)}.warning_count\" data-value=\"{n}\">{n}</span>{esc(text)}</a></td>")


def _share_text(r) -> str:
    return f"{float(r['_share']):.1f} %"


def _warnings_section(frame: pd.DataFrame) -> str:
    """Each audit's warnings in full, programs with constructs not simulated first."""
    ok = frame[frame["status"] == "ok"]
    if "warning_count" not in ok:
        return ""
    warned = ok[ok["warning_count"].fillna(0) > 0]
    if warned.empty:
        return ""
    share = warned["not_simulated_lines_pct"].fillna(0.0) if "not_simulated_lines_pct" in warned \
        else 0.0
    warned = warned.assign(_share=share).sort_values(["_share", "file", "machine"],
                                                     ascending=[False, True, True], kind="stable")
    rows = []
    for index, r in warned.head(MAX_RANKED).iterrows():
        key = f"programs.{int(index)}"
        items = "".join(f"<li>{esc(w)}</li>" for w in _row_warnings(r))
        rows.append(f"<tr id=\"warning-{esc(key)}\"><td class=\"prog\">{esc(r['file'])}</td>"
                    f"<td>{esc(r['machine'])}</td>"
                    f"{num_cell(float(r['_share']), _share_text(r), key + '.not_simulated_lines_pct')}"
                    f"<td><ul class=\"warnings\">{items}</ul></td></tr>")
    note = (f"<p class=\"note\">{len(warned):,} audits with warnings; the first {MAX_RANKED} are "
            f"listed.</p>" if len(warned) > MAX_RANKED else "")
    return (f"<section id=\"warnings\"><h2>Warnings ({len(warned)} audits)</h2>{note}"
            "<p>What an audit did not simulate leaves its motion and time out of that program's "
            "figures.</p><div class=\"scroll\"><table><thead><tr><th>Program</th><th>Machine</th>"
            "<th>Lines not simulated</th><th>Warnings</th></tr></thead><tbody>" + "".join(rows) +
            "</tbody></table></div></section>")


def _dialect_cell(r) -> str:
    """The dialect the program was read as and, small, why (the sign ``--dialect auto`` saw, or
    none when the dialect was given)."""
    dialect, why = (r.get(k) for k in ("dialect", "dialect_reason"))
    why = f" <small>{esc(why)}</small>" if isinstance(why, str) and why else ""
    return f"<td class=\"dialect\">{esc(dialect if isinstance(dialect, str) else '')}{why}</td>"


def _programs_section(frame: pd.DataFrame, links: "dict[int, str]") -> str:
    ok = frame[frame["status"] == "ok"]
    if ok.empty:
        return "<section id=\"programs\"><h2>Programs</h2><p>No program was audited.</p></section>"
    head = ("<thead><tr><th>Program</th><th>Machine</th><th>Dialect</th>"
            "<th>kWh per part, original</th>"
            "<th>kWh per part, replanned</th><th>Saving per part</th><th>Saving %</th>"
            "<th>Cycle time</th><th>Rapids replanned</th><th>Warnings</th></tr></thead>")
    by_energy = ok.sort_values(["total_kwh_original", "file", "machine"],
                               ascending=[False, True, True], kind="stable")
    saving = ok["total_energy_j_original"] - ok["total_energy_j_replanned"]
    by_saving = ok.assign(_s=saving).sort_values(["_s", "file", "machine"],
                                                 ascending=[False, True, True], kind="stable")
    note = (f"<p class=\"note\">{len(ok):,} audits; the rankings list the first {MAX_RANKED}. "
            f"Every row is in programs.csv / programs.parquet.</p>" if len(ok) > MAX_RANKED else "")
    return ("<section id=\"programs\"><h2>Programs, by energy per part</h2>" + note +
            "<p>One part = one run of the program. Links open the program's own audit report."
            "</p><div class=\"scroll\"><table id=\"by-energy\">" + head + "<tbody>" +
            _program_rows(by_energy.head(MAX_RANKED), links) + "</tbody></table></div>"
            "<h2>Programs, by saving</h2><div class=\"scroll\"><table id=\"by-saving\">" + head +
            "<tbody>" + _program_rows(by_saving.head(MAX_RANKED), links) +
            "</tbody></table></div></section>")


def _rapids_section(summary: dict) -> str:
    classes = summary["rapid_classes"]
    reasons = summary["reasons"]
    total = sum(c["count"] for c in classes.values())
    class_rows = []
    for c, v in classes.items():
        share = f"{v['count'] / total * 100:.1f} %" if total else ""
        class_rows.append(
            f"<tr><th scope=\"row\">{esc(c)}</th>"
            f"<td class=\"num\" data-key=\"rapid_classes.{esc(c)}.count\" "
            f"data-value=\"{v['count']}\">{esc(v['count'])}</td>"
            f"<td class=\"num\" data-key=\"rapid_classes.{esc(c)}.replanned\" "
            f"data-value=\"{v['replanned']}\">{esc(v['replanned'])}</td>"
            f"<td class=\"num\">{esc(share)}</td></tr>")
    class_rows = "".join(class_rows)
    reason_rows = "".join(
        f"<tr><td class=\"num\">{esc(n)}</td><td>{esc(code)}</td></tr>" for code, n in reasons.items())
    return ("<section id=\"rapids\"><h2>Rapids</h2><div class=\"two\"><div><h3>By class</h3>"
            "<table><thead><tr><th>Class</th><th>Rapids</th><th>Replanned</th><th>Share</th>"
            "</tr></thead><tbody>" + (class_rows or "<tr><td colspan=4>none</td></tr>") +
            "</tbody></table></div><div><h3>Why rapids kept their G00</h3><table><thead><tr>"
            "<th>Rapids</th><th>Reason</th></tr></thead><tbody>" +
            (reason_rows or "<tr><td colspan=2>none</td></tr>") +
            "</tbody></table></div></div></section>")


def _failures_section(frame: pd.DataFrame) -> str:
    bad = frame[frame["status"] != "ok"]
    if bad.empty:
        return ""
    rows = "".join(f"<tr><td class=\"prog\">{esc(r['file'])}</td><td>{esc(r['machine'])}</td>"
                   f"<td><pre class=\"src\">{esc(r['error'])}</pre></td></tr>"
                   for _, r in bad.iterrows())
    return (f"<section id=\"failures\"><h2>Programs that could not be audited ({len(bad)})</h2>"
            "<table><thead><tr><th>Program</th><th>Machine</th><th>Error</th></tr></thead>"
            f"<tbody>{rows}</tbody></table></section>")


def render_fleet_report(frame: pd.DataFrame, summary: dict, links: "dict[int, str]", *,
                        generated: "str | None" = None) -> str:
    """The page for a programs table (``energy.fleet_tables.programs_frame``), its fleet summary
    (``fleet_summary``) and the per-program report file names by task index."""
    generated = generated or _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    title = f"Library energy audit: {summary['programs']} programs on {len(summary['machines'])} machine" \
        + ("s" if len(summary["machines"]) != 1 else "")
    shown = jsonable(summary)
    return "".join([
        "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">",
        f"<meta http-equiv=\"Content-Security-Policy\" content=\"{CSP}\">",
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">",
        f"<meta name=\"generator\" content=\"offcut {esc(offcut_version())}\">",
        f"<title>{esc(title)}</title><style>{CSS}td.prog{{word-break:break-all;max-width:420px}}"
        "td.warn a{color:#cf222e}ul.warnings{margin:0;padding-left:1.2em}</style></head><body>",
        f"<header><h1>{esc(title)}</h1><p>machines {esc(', '.join(summary['machines']))} · "
        f"{esc(generated)} · offcut {esc(offcut_version())}</p></header><main>",
        _cards(summary), _machines_section(summary), _programs_section(frame, links),
        _rapids_section(summary), _warnings_section(frame), _failures_section(frame),
        "</main><footer>Generated by offcut from closed-loop simulations of the axis drives; the "
        "figures are model estimates, not measurements. Energy per part includes stand-by and "
        "spindle energy.</footer>",
        "<script type=\"application/json\" id=\"offcut-fleet\">" + json_for_script(shown) +
        "</script></body></html>\n"])
