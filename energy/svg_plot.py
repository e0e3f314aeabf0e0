"""Small, exact, dependency-free SVG charts for the HTML report (line charts and grouped bars).

matplotlib is not a dependency; the report's plots are a few polylines, so they are written here
directly from numpy arrays. Long series are reduced with a min/max envelope per horizontal pixel
bucket, which keeps every peak (a current spike a reader must see) while bounding the file size.
All text is escaped; coordinates are in SVG user units (= CSS px at 100 %).
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass

import numpy as np

from energy.polyline import simplify_path

#: Colours per axis (colour-blind-safe Okabe-Ito palette).
AXIS_COLOURS = {"x": "#0072B2", "y": "#D55E00", "z": "#009E73", "a": "#CC79A7", "b": "#E69F00",
                "c": "#56B4E9"}
ORIGINAL_COLOUR = "#9aa0a6"
REPLANNED_COLOUR = "#1a7f37"


@dataclass(slots=True)
class Series:
    x: np.ndarray
    y: np.ndarray
    colour: str = "#333"
    dashed: bool = False
    label: str = ""


def nice_ticks(lo: float, hi: float, n: int = 5) -> "list[float]":
    """Round tick values (1, 2, 2.5, 5 × 10^k steps) covering [lo, hi] with about ``n`` ticks."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / max(1, n - 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    k0 = math.ceil(lo / step - 1e-9)
    k1 = math.floor(hi / step + 1e-9)
    # integer multiples of the step (no accumulated rounding), an exact 0 where it falls
    return [k * step if k else 0.0 for k in range(k0, k1 + 1)]


def format_tick(v: float) -> str:
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 1e4 or a < 1e-3:
        return f"{v:.1e}"
    return f"{v:.6g}"


def decimate_minmax(x: np.ndarray, y: np.ndarray, buckets: int) -> "tuple[np.ndarray, np.ndarray]":
    """At most ~``2·buckets + 2`` points that keep the minimum and maximum of every bucket of
    consecutive samples (in their original order), plus the first and last sample."""
    n = len(x)
    if n <= 2 * buckets + 2:
        return x, y
    size = n // buckets
    m = size * buckets
    blocks = y[:m].reshape(buckets, size)
    base = np.arange(buckets) * size
    lo = base + np.argmin(blocks, axis=1)
    hi = base + np.argmax(blocks, axis=1)
    parts = [np.array([0, n - 1]), lo, hi]
    if m < n:  # the short last bucket
        parts += [np.array([m + int(np.argmin(y[m:])), m + int(np.argmax(y[m:]))])]
    idx = np.unique(np.concatenate(parts).astype(np.int64))
    return x[idx], y[idx]


def simplify(px: np.ndarray, py: np.ndarray, tol_px: float = 0.3) -> np.ndarray:
    """Indices of the points to keep so that the polyline through them stays within ``tol_px``
    of every dropped point (Ramer-Douglas-Peucker in screen coordinates): a smooth 2000-sample
    curve becomes a few dozen points, a curve with corners keeps its corners."""
    return simplify_path(np.column_stack((px, py)), tol_px)


def _esc(text: object) -> str:
    return html.escape(str(text), quote=True)


def line_chart(series: "list[Series]", *, width: int = 320, height: int = 190, title: str = "",
               y_label: str = "", x_label: str = "t [s]") -> str:
    """An SVG line chart of ``series`` with axes, grid, ticks and a title."""
    left, right, top, bottom = 54, 10, 22, 32
    pw, ph = width - left - right, height - top - bottom
    xs = [s.x for s in series if len(s.x)]
    ys = [s.y for s in series if len(s.y)]
    if not xs:
        return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
                f'role="img"><text x="{width / 2}" y="{height / 2}" text-anchor="middle">'
                f'no data</text></svg>')
    x0 = min(float(np.min(a)) for a in xs)
    x1 = max(float(np.max(a)) for a in xs)
    y0 = min(float(np.nanmin(a)) for a in ys)
    y1 = max(float(np.nanmax(a)) for a in ys)
    if x1 <= x0:
        x1 = x0 + 1.0
    if y1 - y0 <= 1e-12 * max(1.0, abs(y0)):
        y0, y1 = y0 - 1.0, y1 + 1.0
    pad = 0.05 * (y1 - y0)
    y0, y1 = y0 - pad, y1 + pad

    def sx(v):
        return left + (v - x0) / (x1 - x0) * pw

    def sy(v):
        return top + (y1 - v) / (y1 - y0) * ph

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'viewBox="0 0 {width} {height}" role="img" aria-label="{_esc(title)}" class="chart">']
    out.append(f'<rect x="{left}" y="{top}" width="{pw}" height="{ph}" fill="#fff" '
               f'stroke="#c8ccd0"/>')
    for v in nice_ticks(y0, y1, 5):
        yy = sy(v)
        out.append(f'<line x1="{left}" x2="{left + pw}" y1="{yy:.1f}" y2="{yy:.1f}" '
                   f'stroke="#eceef0"/>')
        out.append(f'<text x="{left - 4}" y="{yy + 3.5:.1f}" text-anchor="end" '
                   f'class="tick">{_esc(format_tick(v))}</text>')
    for v in nice_ticks(x0, x1, 5):
        xx = sx(v)
        out.append(f'<line x1="{xx:.1f}" x2="{xx:.1f}" y1="{top}" y2="{top + ph}" '
                   f'stroke="#eceef0"/>')
        out.append(f'<text x="{xx:.1f}" y="{top + ph + 13}" text-anchor="middle" '
                   f'class="tick">{_esc(format_tick(v))}</text>')
    if y0 < 0 < y1:
        out.append(f'<line x1="{left}" x2="{left + pw}" y1="{sy(0):.1f}" y2="{sy(0):.1f}" '
                   f'stroke="#9aa0a6" stroke-width="0.8"/>')
    for s in series:
        if not len(s.x):
            continue
        x, y = decimate_minmax(np.asarray(s.x, float), np.asarray(s.y, float), pw)
        finite = np.isfinite(y)
        px, py = sx(x[finite]), sy(y[finite])
        idx = simplify(px, py)
        pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(px[idx], py[idx]))
        dash = ' stroke-dasharray="5 3"' if s.dashed else ""
        width_px = "1.3" if s.dashed else "1.6"
        out.append(f'<polyline fill="none" stroke="{s.colour}" stroke-width="{width_px}"{dash} '
                   f'stroke-linejoin="round" points="{pts}"><title>{_esc(s.label)}</title>'
                   f'</polyline>')
    out.append(f'<text x="{left}" y="14" class="ctitle">{_esc(title)}</text>')
    if y_label:
        out.append(f'<text x="{width - right}" y="14" text-anchor="end" class="tick">'
                   f'{_esc(y_label)}</text>')
    out.append(f'<text x="{left + pw / 2}" y="{height - 4}" text-anchor="middle" class="tick">'
               f'{_esc(x_label)}</text>')
    out.append("</svg>")
    return "".join(out)


def paired_bar_chart(rows: "list[tuple[str, float, float]]", *, width: int = 560,
                     value_format=str, title: str = "") -> str:
    """Horizontal paired bars (original grey, replanned green) for ``(label, original, replanned)``
    rows, on one linear scale, with the value printed at the end of each bar."""
    # the labels (12 px text, ~7 px a character) end at the bars: wide enough for the longest
    # (a machine's name: vmc-yaskawa-sgmsh-4axis), the bars keep at least half the width
    longest = max((len(label) for label, _, _ in rows), default=0)
    label_w = min(max(110, 7 * longest + 12), width // 2)
    right, bar_h, gap, top = 90, 11, 10, 24 if title else 6
    pw = width - label_w - right
    vmax = max([abs(v) for _, a, b in rows for v in (a, b)] + [1e-12])
    height = top + len(rows) * (2 * bar_h + gap) + 4
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'viewBox="0 0 {width} {height}" role="img" aria-label="{_esc(title)}" class="chart">']
    if title:
        out.append(f'<text x="0" y="14" class="ctitle">{_esc(title)}</text>')
    y = top
    for label, a, b in rows:
        out.append(f'<text x="{label_w - 6}" y="{y + bar_h + 4}" text-anchor="end" '
                   f'class="blabel">{_esc(label)}</text>')
        for k, (v, colour, name) in enumerate(((a, ORIGINAL_COLOUR, "original"),
                                               (b, REPLANNED_COLOUR, "replanned"))):
            w = max(0.0, abs(v) / vmax * pw)
            yy = y + k * bar_h
            out.append(f'<rect x="{label_w}" y="{yy}" width="{w:.1f}" height="{bar_h - 1}" '
                       f'fill="{colour}"><title>{_esc(label)} {name}: '
                       f'{_esc(value_format(v))}</title></rect>')
            out.append(f'<text x="{label_w + w + 4:.1f}" y="{yy + bar_h - 2}" class="tick">'
                       f'{_esc(value_format(v))}</text>')
        y += 2 * bar_h + gap
    out.append("</svg>")
    return "".join(out)
