"""What ``offcut audit`` shows on a terminal: the summary table and a progress bar.

The summary is the dict of :func:`energy.accounts.summarize` (every energy in J, times in s, each
``{"original": .., "replanned": ..}``); this module only formats it. Numbers are shown with units a
shop floor reads (``1 h 02 min``, ``12.3 kJ``, ``0.412 kWh``); the exact values are in ``--json``.
"""

from __future__ import annotations

import math
import sys
import textwrap
import time
from typing import TextIO

from planner.errors import describe_group

J_PER_KWH = 3.6e6

#: Rows of the summary table: (label, summary key, formatter name).
SUMMARY_ROWS = (
    ("Cycle time", "cycle_time_s", "time"),
    ("Axis energy", "axis_energy_j", "energy"),
    ("Stand-by energy", "standby_energy_j", "energy"),
    ("Spindle energy", "spindle_energy_j", "energy"),
    ("Cutting energy", "cutting_energy_j", "energy"),     # with --stock and --material only
    ("Total energy", "total_energy_j", "energy"),
    ("kWh per part", "total_kwh", "kwh"),
)


def format_duration(seconds: float) -> str:
    """``0.352 s``, ``12.4 s``, ``4 min 07 s``, ``1 h 02 min``."""
    if seconds is None or not math.isfinite(seconds):
        return "-"
    s = abs(seconds)
    sign = "-" if seconds < 0 else ""
    if s < 10:
        return f"{sign}{s:.3f} s"
    if s < 60:
        return f"{sign}{s:.1f} s"
    if s < 3600:
        m, r = divmod(int(round(s)), 60)
        return f"{sign}{m} min {r:02d} s"
    h, r = divmod(int(round(s)), 3600)
    return f"{sign}{h} h {r // 60:02d} min"


_ENERGY_UNITS = ((1e6, "MJ"), (1e3, "kJ"), (1.0, "J"), (1e-3, "mJ"), (1e-6, "µJ"))


def format_energy(joules: float, digits: int = 3) -> str:
    """``812 J``, ``12.3 kJ``, ``4.56 MJ``, ``3.55 mJ`` (``digits`` significant figures at least,
    three by default, never scientific notation)."""
    if joules is None or not math.isfinite(joules):
        return "-"
    a = abs(joules)
    if a < 1e-9:                 # float noise of a balance, not an energy
        return "0 J"
    for scale, unit in _ENERGY_UNITS[:-1]:
        if a >= scale:
            return _sig(joules / scale, unit, digits)
    return _sig(joules / 1e-6, "µJ", digits)


def _sig(value: float, unit: str, digits: int = 3) -> str:
    """At least ``digits`` significant figures, never scientific notation."""
    a = abs(value)
    if a >= 1:
        places = max(digits - (3 if a >= 100 else 2 if a >= 10 else 1), 0)
        text = f"{value:.{places}f}"
    elif a == 0:
        text = "0"
    else:
        text = f"{value:.{digits}g}"
    return f"{text} {unit}"


def energy_pair(original: float, replanned: float) -> "tuple[str, str]":
    """Both energies of a row, with more significant figures where three would misstate their
    difference (1.2949 and 1.2947 MJ read "1.30 MJ", "1.29 MJ" beside a -0.02 % change): the
    fewest, up to six, at which the two read the same or their shown difference is within half
    of the true one."""
    texts = format_energy(original), format_energy(replanned)
    if texts[0] == texts[1] or not (math.isfinite(original) and math.isfinite(replanned)):
        return texts
    true = replanned - original
    for digits in range(3, 7):
        texts = format_energy(original, digits), format_energy(replanned, digits)
        shown = [float(t.split()[0]) * dict((u, k) for k, u in _ENERGY_UNITS)[t.split()[1]]
                 for t in texts]
        if texts[0] == texts[1] or abs((shown[1] - shown[0]) - true) <= 0.5 * abs(true):
            return texts
    return texts


def format_kwh(kwh: float) -> str:
    if kwh is None or not math.isfinite(kwh):
        return "-"
    if kwh == 0:
        return "0 kWh"
    if abs(kwh) < 1e-3:          # a small part or difference: three significant figures
        digits = min(12, 2 - math.floor(math.log10(abs(kwh))))
        return f"{kwh:.{digits}f} kWh"
    return f"{kwh:.4f} kWh" if abs(kwh) < 10 else f"{kwh:.2f} kWh"


def difference(original: float, replanned: float) -> float:
    """``replanned - original`` with float noise (below 1e-9 of the values) shown as exactly 0."""
    d = replanned - original
    if abs(d) <= 1e-9 * max(abs(original), abs(replanned)):
        return 0.0
    return d


def format_change_pct(original: float, replanned: float) -> str:
    """Relative change replanned vs original: ``-12.3 %``, ``-0.04 %`` (a saving is negative),
    ``±0 %`` below 0.005 %; nothing from a base at or below zero (an axis that regenerated a few mJ
    over a move: "-3.33 mJ -> 2.52 J, +75895.5 %" is no figure)."""
    if not original > 0.0 or not math.isfinite(original) or not math.isfinite(replanned):
        return ""
    pct = difference(original, replanned) / abs(original) * 100.0
    if abs(pct) < 0.005:
        return "±0 %"
    return f"{pct:+.2f} %" if abs(pct) < 1 else f"{pct:+.1f} %"


def _axis_saving_text(saving_pct: float) -> str:
    """The axis energy's part of the savings line, rounded as the table's change column rounds
    it (never a "-0.0 %" beside a "+0.03 %"), a rise said as one: on a machine whose replanned
    rapids are faster than its G00s the axes can use more while the part uses less in total."""
    size = abs(saving_pct)
    if size < 0.005:
        return "the axis energy unchanged"
    text = f"{size:.2f} %" if size < 1 else f"{size:.1f} %"
    return f"{text} of the axis energy" if saving_pct > 0 else f"the axis energy up {text}"


FORMATTERS = {"time": format_duration, "energy": format_energy, "kwh": format_kwh}


def clip(text: str, limit: int, ellipsis: str = "…") -> str:
    """``text`` in at most ``limit`` characters: cut at the last word boundary that fits, with
    ``ellipsis`` (never mid-word; a single word longer than the limit is cut where it must be)."""
    text = " ".join(text.split())
    if len(text) <= limit:
        return text
    room = max(limit - len(ellipsis), 1)
    head = text[:room + 1].rsplit(" ", 1)[0] if " " in text[:room + 1] else text[:room]
    return head[:room].rstrip(" ,;:.-") + ellipsis


def saving_text(saving_j: float, axis_original_j: float, axis_replanned_j: float, *,
                total_original_j: "float | None" = None, arrow: str = "->") -> str:
    """What a replanned rapid (or a program) saves, as every output says it: the total first —
    axis + stand-by + spindle over its time, what a plan is kept and ranked by
    (:func:`energy.accounts.segment_saving_j`) — then the axes' part beside it, which on a
    machine whose plans are faster than its G00s can rise while the total falls:
    ``saves 4.21 J in total (axes 58.1 J -> 70.2 J, +20.8 %)``; ``total_original_j`` adds the
    saving's share of it (the summary's ``savings_pct``)."""
    share = (f" = {abs(saving_j) / abs(total_original_j) * 100.0:.2f} %"
             if total_original_j else "")
    head = (f"saves {format_energy(saving_j)}{share} in total" if saving_j >= 0.0
            else f"costs {format_energy(-saving_j)}{share} more in total")
    change = format_change_pct(axis_original_j, axis_replanned_j)
    return (f"{head} (axes {format_energy(axis_original_j)} {arrow} "
            f"{format_energy(axis_replanned_j)}" + (f", {change}" if change else "") + ")")


#: The summary blocks of feed moves run as rapids: (JSON key, the flag, what the moves are).
AS_RAPIDS = (("fast_feed", "--fast-feed", "G1 move"), ("air_feed", "--replan-air-cuts", "air feed"))


def as_rapids_lines(summary: dict) -> "list[str]":
    """One line per kind of feed move run as a rapid (``--fast-feed`` G1s, ``--replan-air-cuts``
    air feeds) saying where its saving comes from: a plan moves at the drives' limits, not at the
    programmed F, so the time it takes off (and the stand-by and spindle energy of that time) is
    most of such a saving. Empty when there are none."""
    def less_more(joules: float) -> str:
        return f"{format_energy(abs(joules))} {'less' if joules >= 0 else 'more'}"
    lines = []
    for key, flag, what in AS_RAPIDS:
        ff = summary.get(key) or {}
        if not ff.get("replanned"):
            continue
        n, time_j, axis_j = ff["replanned"], ff["standby_spindle_saved_j"], ff["axis_energy_saved_j"]
        lines.append(f"{flag}: {n} {what}{'s' if n != 1 else ''} run as rapids, "
                     f"{format_duration(ff['time_saved_s'])} faster than programmed "
                     f"(stand-by and spindle {less_more(time_j)}, axes {less_more(axis_j)})")
    return lines


def rapids_line(summary: dict) -> "str | None":
    """``Rapids: N, replanned: M, not replanned: K``; the feed moves counted among them (run as
    rapids by ``--fast-feed`` / ``--replan-air-cuts``) named, so that 5 G0s and 72 air feeds do not
    read as 77 rapids. ``None`` without a rapid count."""
    rapids = summary.get("rapids")
    if rapids is None:
        return None
    done = summary.get("replanned_rapids", 0)
    counts = [((summary.get(key) or {}).get("replanned"), what) for key, _flag, what in AS_RAPIDS]
    feeds = [f"{n} {what}{'s' if n != 1 else ''}" for n, what in counts if n]
    among = f" (of them {' and '.join(feeds)} run as rapids)" if feeds else ""
    return f"Rapids: {rapids}, replanned: {done}{among}, not replanned: {rapids - done}"


def _pair(summary: dict, key: str) -> "tuple[float, float] | None":
    value = summary.get(key)
    if not isinstance(value, dict):
        return None
    return float(value.get("original", math.nan)), float(value.get("replanned", math.nan))


def top_reasons(not_replanned: "dict[str, int] | None", n: "int | None" = 3
                ) -> "list[tuple[str, int]]":
    """The ``n`` (None: all) most frequent reasons rapids were not replanned, most frequent first."""
    items = sorted((not_replanned or {}).items(), key=lambda kv: (-kv[1], kv[0]))
    return items if n is None else items[:n]


def reason_lines(summary: dict, limit: int) -> "list[str]":
    """The reason groups of the rapids kept as G00 (opt-in ones first, ``energy.accounts``' order),
    one line each, at most ``limit`` then "+ N more"."""
    groups = summary.get("not_replanned_groups")
    if groups is None:
        groups = [{"count": n, "text": c} for c, n in top_reasons(summary.get("not_replanned"), None)]
    shown = groups if len(groups) <= limit else groups[:max(limit - 1, 0)]
    lines = []
    for g in shown:
        n = g["count"]
        # the count leads the line here, so the group text need not repeat it
        text = (describe_group(g["code"], n, g.get("value_range"), g.get("limit_range"),
                               with_count=False) if "code" in g else str(g["text"]))
        lines.extend(textwrap.wrap(text, 79, initial_indent=f"    {n:>6} x ",
                                   subsequent_indent=" " * 13, break_on_hyphens=False))
    rest = groups[len(shown):]
    if rest:
        lines.append(f"    + {len(rest)} more reason group{'s' if len(rest) != 1 else ''} "
                     f"({sum(g['count'] for g in rest)} rapids; all in --json and --report)")
    return lines


def format_summary(summary: dict, *, reasons: int = 8) -> str:
    """The summary table as plain text (no colour; fits 80 columns). ``reasons``: at most that many
    reason groups."""
    lines = []
    head = summary.get("file") or ""
    machine = summary.get("machine") or ""
    notes = [f"machine {machine}" if machine else "",
             f"dialect {summary['dialect']}" if summary.get("dialect") else ""]
    notes = [n for n in notes if n]
    if head or notes:
        lines.append(f"{head}" + (f"  ({', '.join(notes)})" if notes else ""))
    rows = [("", "original", "replanned", "change")]
    for label, key, kind in SUMMARY_ROWS:
        pair = _pair(summary, key)
        if pair is None:
            continue
        fmt = FORMATTERS[kind]
        shown = energy_pair(*pair) if kind == "energy" else (fmt(pair[0]), fmt(pair[1]))
        rows.append((label, *shown, format_change_pct(*pair)))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    for r in rows:
        lines.append(f"  {r[0]:<{widths[0]}}  {r[1]:>{widths[1]}}  {r[2]:>{widths[2]}}  "
                     f"{r[3]:>{widths[3]}}".rstrip())
    savings = summary.get("savings_pct")
    axis_savings = summary.get("axis_savings_pct")
    if savings is not None:
        text = f"  Savings: {savings:.2f} % of the total energy"
        if axis_savings is not None:
            text += f" ({_axis_saving_text(axis_savings)})"
        lines.append(text)
        lines.extend(f"  {line}" for line in as_rapids_lines(summary))
    rapids = rapids_line(summary)
    if rapids is not None:
        lines.append(f"  {rapids}")
        lines.extend(reason_lines(summary, reasons))
    for warning in summary.get("warnings") or ():
        lines.extend(textwrap.wrap(f"Warning: {warning}", 79, initial_indent="  ",
                                   subsequent_indent="    "))
    return "\n".join(lines) + "\n"


class ProgressBar:
    """A one-line progress bar on ``stream`` (stderr), drawn only when it is a terminal.

    Call it as ``bar(done, total)`` (segments of a program, or programs of a library: ``unit``); it
    redraws at most every
    ``interval_s`` and ``close()`` clears the line. On a pipe or a file it does nothing at all, so
    logs stay clean. The ETA is the work left at the rate of the last ``window_s`` of work, not
    since the start: the first seconds (solver set-up, kernel compilation, the first OT/OE solves)
    are far slower than the rest and would put the estimate off by hours.
    """

    def __init__(self, stream: "TextIO | None" = None, *, label: str = "audit",
                 interval_s: float = 0.1, width: int = 30, enabled: "bool | None" = None,
                 window_s: float = 20.0, clock=time.monotonic, unit: str = "line"):
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty and isatty())
        self.enabled = enabled
        self.label = label
        self.unit = unit
        self.interval_s = interval_s
        self.width = width
        self.window_s = window_s
        self._clock = clock
        self._last = -math.inf
        self._history: "list[tuple[float, int]]" = []    # (time, done) over the rate window
        self._drawn = False

    def eta_s(self, now: float, done: int, total: int) -> "float | None":
        """Seconds left at the recent rate (None until there is a rate)."""
        hist = self._history
        while len(hist) > 2 and now - hist[0][0] > self.window_s:
            hist.pop(0)
        t0, d0 = hist[0]
        if now <= t0 or done <= d0:
            return None
        return (total - done) * (now - t0) / (done - d0)

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        now = self._clock()
        if not self._history or done > self._history[-1][1]:
            self._history.append((now, done))
        if now - self._last < self.interval_s and done < total:
            return
        self._last = now
        frac = min(1.0, done / total) if total else 0.0
        filled = int(round(frac * self.width))
        eta = ""
        left = self.eta_s(now, done, total) if 0 < frac < 1 else None
        if left is not None:
            eta = f" ETA {left:.0f} s" if left < 60 else f" ETA {format_duration(left)}"
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] "
                          f"{frac * 100:5.1f} % {self.unit} {done}/{total}{eta}\x1b[K")
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        if self.enabled and self._drawn:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
            self._drawn = False

    def __enter__(self) -> "ProgressBar":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
