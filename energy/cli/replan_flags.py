"""The replanning opt-in flags (``--allow-retract``, ``--allow-approach``, ``--fast-feed``,
``--clearance``) shared by ``audit``, ``optimize``, ``diff`` and library audits, and their reading into
``planner.replan.ReplanOptions``."""

from __future__ import annotations

import argparse

from energy.cli import UsageError


def add_replan_options(parser: argparse.ArgumentParser, title: str) -> None:
    """The replanning opt-ins (read back by :func:`replan_options`), shared by audit and optimize."""
    g = parser.add_argument_group(title)
    g.add_argument("--allow-retract", action="store_true",
                   help="also replan retracts (Z rises while other axes move; on a lathe X rises)")
    g.add_argument("--allow-approach", action="store_true",
                   help="also replan approaches (Z falls while other axes move; on a lathe X falls)")
    g.add_argument("--fast-feed", metavar="MM_PER_MIN", type=float, default=None,
                   help="treat G1 moves at or above this feed (mm/min) as rapids; a replanned "
                        "one runs at the drives' limits, not at its F, so its saving is mostly "
                        "time (stand-by, spindle), which the savings line says")
    g.add_argument("--clearance", metavar="MM", type=float, default=None,
                   help="Z (machine coordinates, mm) at or above which traverses are safe; on a "
                        "lathe the face's Z (default: from the machine file, else from the "
                        "program's retracts)")


def replan_options(args):
    """The planner's ReplanOptions from the opt-in flags (None when none is given)."""
    values = dict(allow_retract=args.allow_retract, allow_approach=args.allow_approach,
                  fast_feed_mm_min=args.fast_feed, clearance_mm=args.clearance)
    if args.fast_feed is not None and not args.fast_feed > 0:
        raise UsageError(f"--fast-feed {args.fast_feed:g}: must be a positive feed in mm/min")
    if not any(v not in (None, False) for v in values.values()):
        return None   # the planner's defaults
    # the submodule path, not the package's lazy attribute: ``planner.replan`` names both a module
    # and a function, and the module wins once imported
    from planner.replan import ReplanOptions
    return ReplanOptions(**values)
