"""The stock-model options of ``offcut audit`` (``--stock``, ``--material``,
``--resolution``, ``--air-margin``, ``--replan-air-cuts``) and their reading into
``energy.stock.audit.StockOptions``."""

from __future__ import annotations

import argparse

from energy.cli import UsageError


def add_stock_options(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("stock model (what is cut: volume removed, cutting energy, air cuts)")
    g.add_argument("--stock", metavar="X0,Y0,Z0,X1,Y1,Z1|auto", default=None,
                   help="the raw stock as a box in the program's coordinates (mm, as `offcut motion` "
                        "prints them), or 'auto' to guess it from the cutting moves")
    g.add_argument("--material", metavar="NAME|J_PER_MM3", default=None,
                   help="material for the cutting energy: aluminium-6061, aluminium-7075, magnesium, "
                        "brass, cast-iron, steel-1018, steel-1045, stainless-304, titanium-6al4v, or "
                        "a specific cutting energy in J/mm3")
    g.add_argument("--resolution", metavar="MM", type=float, default=None,
                   help="cell size of the stock's height field (default 0.25 mm, finer for tools under 2 mm: "
                        "an eighth of the smallest tool's diameter)")
    g.add_argument("--air-margin", metavar="MM", type=float, default=None,
                   help="how far above the stock (plus the corner radius) a feed move must stay to "
                        "count as an air cut (default 1 mm)")
    g.add_argument("--replan-air-cuts", action="store_true",
                   help="also replan feed moves that cut air, as rapids, when their whole box is "
                        "clear of the stock (opt-in)")


def stock_options(args):
    """``StockOptions`` from the flags, ``None`` when no stock is given (the other stock flags then
    are a usage error)."""
    # (--tool-table, from energy.cli.add_interpreter_options, also gives the stock model its
    # cutter diameters; otherwise the CAM's tool comments, else a 6 mm flat end mill)
    given = [f for f, v in (("--material", args.material), ("--resolution", args.resolution),
                            ("--air-margin", args.air_margin),
                            ("--replan-air-cuts", args.replan_air_cuts)) if v not in (None, False)]
    if args.stock is None:
        if given:
            raise UsageError(f"{', '.join(given)} need{'s' if len(given) == 1 else ''} "
                             "--stock X0,Y0,Z0,X1,Y1,Z1 or --stock auto")
        return None
    from energy.stock import DEFAULT_AIR_MARGIN_MM, material, parse_stock
    from energy.stock.audit import StockOptions
    box = parse_stock(args.stock)
    mat = material(args.material) if args.material is not None else None
    res = args.resolution
    if res is not None and not 0.001 <= res <= 50.0:
        raise UsageError(f"--resolution {res:g}: must be between 0.001 and 50 mm")
    margin = DEFAULT_AIR_MARGIN_MM if args.air_margin is None else args.air_margin
    if not 0.0 <= margin <= 100.0:
        raise UsageError(f"--air-margin {margin:g}: must be between 0 and 100 mm")
    if args.tool_table is not None and not args.tool_table.is_file():
        raise UsageError(f"--tool-table {args.tool_table}: no such file")
    return StockOptions(stock=box, tool_table=args.tool_table, material=mat, resolution_mm=res,
                        air_margin_mm=margin, replan_air_cuts=bool(args.replan_air_cuts))
