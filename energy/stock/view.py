"""The stock as pictures: the final height field as a PNG (depth shaded), the air-cut moves drawn
over it as SVG, for the HTML report's stock section."""

from __future__ import annotations

import base64
import html
import struct
import zlib

import numpy as np

MAX_PIXELS_WIDE = 640
MAX_AIR_DRAWN = 4000


def png_bytes(rgb: np.ndarray) -> bytes:
    """A truecolour PNG of an (h, w, 3) uint8 array (row 0 at the top)."""
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[i].tobytes() for i in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + tag + data
                + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


def shaded(field_mm: np.ndarray, z_floor: float, z_top: float) -> np.ndarray:
    """Depth shading of a height field (ny × nx, row 0 = lowest Y) as an RGB image with north up,
    block-averaged down to at most ``MAX_PIXELS_WIDE`` pixels across: untouched stock light grey,
    deeper cuts darker blue, cut-through black."""
    ny, nx = field_mm.shape
    step = max(1, int(np.ceil(nx / MAX_PIXELS_WIDE)))
    h = field_mm[: ny - ny % step or ny, : nx - nx % step or nx]
    if step > 1:
        h = h.reshape(h.shape[0] // step, step, h.shape[1] // step, step).mean(axis=(1, 3))
    depth = np.clip((z_top - h) / max(z_top - z_floor, 1e-12), 0.0, 1.0)
    cut = depth > 1e-9
    rgb = np.empty(h.shape + (3,), dtype=np.float64)
    untouched = np.array([222.0, 222.0, 216.0])
    shallow = np.array([150.0, 190.0, 230.0])
    deep = np.array([10.0, 40.0, 110.0])
    t = depth[..., None]
    rgb[:] = shallow * (1 - t) + deep * t
    rgb[~cut] = untouched
    rgb[h <= z_floor + 1e-9] = 0.0
    return np.ascontiguousarray(rgb[::-1].round().astype(np.uint8))


def stock_svg(field_mm: np.ndarray, box, res_mm: float, air_moves, *, width_px: int = 560) -> str:
    """An SVG of the stock seen from above with the air-cut moves (``(x0, y0, x1, y1)`` mm) in
    orange; the picture scales with the box's aspect."""
    x0, y0, z0, x1, y1, z1 = box
    ny, nx = field_mm.shape
    w_mm, h_mm = nx * res_mm, ny * res_mm
    height_px = max(60, int(round(width_px * h_mm / w_mm)))
    png = base64.b64encode(png_bytes(shaded(field_mm, z0, z1))).decode("ascii")
    sx = width_px / w_mm
    sy = height_px / h_mm
    drawn = list(air_moves)[:MAX_AIR_DRAWN]
    lines = "".join(
        f'<line x1="{(a - x0) * sx:.1f}" y1="{height_px - (b - y0) * sy:.1f}" '
        f'x2="{(c - x0) * sx:.1f}" y2="{height_px - (d - y0) * sy:.1f}"/>' for a, b, c, d in drawn)
    title = html.escape(f"stock {x1 - x0:g} x {y1 - y0:g} mm seen from above; orange: air cuts")
    return (f'<svg xmlns="http://www.w3.org/2000/svg" role="img" width="{width_px}" '
            f'height="{height_px}" viewBox="0 0 {width_px} {height_px}" class="stock-view">'
            f"<title>{title}</title>"
            f'<image href="data:image/png;base64,{png}" x="0" y="0" width="{width_px}" '
            f'height="{height_px}" preserveAspectRatio="none"/>'
            f'<g stroke="#e8590c" stroke-width="1.2" stroke-linecap="round">{lines}</g></svg>')


def _fmt(v: "float | None", unit: str, digits: int = 1) -> str:
    return "–" if v is None else f"{v:,.{digits}f} {unit}"


def stock_section(stock_result, stock: "dict | None") -> str:
    """The HTML report's stock section (empty without a stock model)."""
    if stock is None or stock_result is None:
        return ""
    box = stock["box_mm"]
    head = (f"<p>Stock {box[3] - box[0]:g} × {box[4] - box[1]:g} × {box[5] - box[2]:g} mm at "
            f"X{box[0]:g} Y{box[1]:g} Z{box[2]:g}, a height field of {stock['resolution_mm']:g} mm "
            f"cells.")
    if stock.get("auto"):
        head += (" <b>The stock is a guess</b> (<code>--stock auto</code>: the box around the "
                 "cutting moves); give <code>--stock X0,Y0,Z0,X1,Y1,Z1</code> for real figures.")
    head += "</p>"
    if not stock.get("modelled", True):
        return (f'<section id="stock"><h2>Stock</h2>{head}<p>Material removal is not modelled: '
                f'{html.escape(stock["why_not"])}.</p></section>')
    rows = [("Volume removed", _fmt(stock["volume_removed_mm3"] / 1000, "cm³", 2)),
            ("Feed time", _fmt(stock["feed_time_s"]["original"], "s")),
            ("Feed time cutting air", f'{_fmt(stock["air_feed_time_s"]["original"], "s")} '
                                      f'({stock["air_feed_time_share_pct"]:.1f} %)'),
            ("Feed energy cutting air", f'{_fmt(stock["air_feed_energy_j"]["original"], "J")} '
                                        f'({stock["air_feed_energy_share_pct"]:.1f} %)')]
    if stock.get("cutting_energy_j") is not None:
        rows.append(("Cutting energy", f'{_fmt(stock["cutting_energy_j"], "J")} '
                                       f'({html.escape(str(stock["material"]))}, '
                                       f'{stock["specific_cutting_energy_j_mm3"]:g} J/mm³)'))
        if stock.get("specific_energy_j_mm3"):
            rows.append(("Specific energy of the program",
                         _fmt(stock["specific_energy_j_mm3"], "J/mm³", 2)))
    if abs(stock["air_feed_time_s"]["replanned"] - stock["air_feed_time_s"]["original"]) > 1e-9:
        # every air cut's time and energy, the replanned ones' changed (as the terminal says it)
        rows.append((f'Air feeds replanned as rapids: {stock.get("replanned_air_feeds", 0)} of '
                     f'{stock["air_feeds"]["original"]}; all air cuts',
                     f'{stock["air_feed_time_s"]["original"]:.1f} s → '
                     f'{stock["air_feed_time_s"]["replanned"]:.1f} s, '
                     f'{_fmt(stock["air_feed_energy_j"]["original"], "J")} → '
                     f'{_fmt(stock["air_feed_energy_j"]["replanned"], "J")}'))
    for title, key, name in (("tool", "cutting_energy_by_tool_j", lambda t: f"T{t}" if t else "no tool"),
                             ("operation", "cutting_energy_by_operation_j", str)):
        for item, e in (stock.get(key) or {}).items():
            rows.append((f"Cutting energy, {title} {name(item)}", _fmt(e, "J")))
    table = "".join(f"<tr><th>{html.escape(k)}</th><td>{v}</td></tr>" for k, v in rows)
    tools = "".join(f"<li>{html.escape(k)}: {html.escape(v)}</li>" for k, v in stock["tools"].items())
    warns = "".join(f"<li>{html.escape(w)}</li>" for w in stock.get("warnings", []))
    picture = ""
    if stock_result.field_mm is not None:
        picture = ("<figure>" + stock_svg(stock_result.field_mm, box, stock["resolution_mm"],
                                          stock_result.air_moves)
                   + "<figcaption>The stock after the program, seen from above (darker = deeper; "
                     "black = cut through); orange lines: feed moves that cut air"
                   + (f" (the first {MAX_AIR_DRAWN})" if len(stock_result.air_segments) > MAX_AIR_DRAWN
                      else "") + ".</figcaption></figure>")
    return (f'<section id="stock"><h2>Stock</h2>{head}<table class="stock">{table}</table>'
            + (f"<p>Tools:</p><ul>{tools}</ul>" if tools else "")
            + (f'<p>Warnings:</p><ul class="warnings">{warns}</ul>' if warns else "")
            + picture + "</section>")
