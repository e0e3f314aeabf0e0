"""The stock block of the terminal summary."""

from __future__ import annotations


def _volume(mm3: float) -> str:
    return f"{mm3 / 1000:.2f} cm3" if mm3 >= 1000 else f"{mm3:.1f} mm3"


def _energy(j: float) -> str:
    return f"{j / 1000:.2f} kJ" if abs(j) >= 1000 else f"{j:.1f} J"


def format_stock(stock: dict) -> "list[str]":
    """Lines (indented like the summary) for the ``"stock"`` block of an audit summary."""
    box = stock["box_mm"]
    head = (f"  Stock {box[3] - box[0]:g} x {box[4] - box[1]:g} x {box[5] - box[2]:g} mm"
            f"{' (guessed: --stock auto)' if stock.get('auto') else ''}, "
            f"{stock['resolution_mm']:g} mm cells")
    lines = [head]
    if not stock.get("modelled", True):
        lines.append(f"    material removal not modelled: {stock['why_not']}")
        return lines
    lines.append(f"    Volume removed   {_volume(stock['volume_removed_mm3'])}")
    ft, at = stock["feed_time_s"]["original"], stock["air_feed_time_s"]["original"]
    lines.append(f"    Air cuts         {stock['air_feeds']['original']} feed moves, {at:.1f} s of "
                 f"{ft:.1f} s feed time ({stock['air_feed_time_share_pct']:.1f} %), "
                 f"{stock['air_feed_energy_share_pct']:.1f} % of the feed energy")
    if stock.get("cutting_energy_j") is not None:
        spec = stock.get("specific_energy_j_mm3")
        lines.append(f"    Cutting energy   {_energy(stock['cutting_energy_j'])} "
                     f"({stock['material']}, {stock['specific_cutting_energy_j_mm3']:g} J/mm3)"
                     + (f"; whole program {spec:.2f} J/mm3 removed" if spec else ""))
    replanned = stock["air_feed_time_s"]["replanned"]
    if abs(replanned - at) > 1e-9:
        ae = stock["air_feed_energy_j"]
        # every air cut's time and energy (axes, stand-by, spindle), the replanned ones' changed
        n, of = stock.get("replanned_air_feeds", 0), stock["air_feeds"]["original"]
        lines.append(f"    Air cuts replanned: {n} of {of} (--replan-air-cuts), all air cuts "
                     f"{at:.1f} s -> {replanned:.1f} s, "
                     f"{_energy(ae['original'])} -> {_energy(ae['replanned'])} in total")
    elif stock.get("replannable_air_feeds"):
        lines.append(f"    {stock['replannable_air_feeds']} air feeds are clear of the stock: "
                     f"--replan-air-cuts would plan them as rapids")
    for w in stock.get("warnings", []):
        lines.append(f"    warning: {w}")
    return lines
