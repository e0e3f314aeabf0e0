"""``offcut machines``: list the machine presets; ``offcut machines show NAME|FILE`` prints one as TOML.

``show`` prints a preset's own file (with the source of every number in its comments);
``show --resolved`` prints the validated values with every default filled in (the same machine when
loaded back). A preset's ``name = "..."`` line is printed as a comment: a copy saved as
``my_mill.toml`` is then named ``my_mill`` (a machine file without a ``name`` is named by its file),
not labelled as the preset it was copied from in every header, JSON and library table.
"""

from __future__ import annotations

import argparse
import re
import sys

from planner.machine_file import (DEFAULT_MACHINE, PRESETS_DIR, list_presets, load_machine,
                                  machine_to_toml, resolve)

#: A top-level ``name = "..."`` line (before the first table header).
_NAME_LINE = re.compile(r'^name\s*=\s*"(?P<name>[^"]*)"[ \t]*(?:#.*)?$', re.M)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("machines", help="list machine presets, or show one as TOML",
                              description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="machines_command", metavar="SUBCOMMAND")
    show = sub.add_parser("show", help="print a preset (or a machine file) as TOML",
                          description="Print a preset (or a machine file) as TOML. A preset's "
                                      "name line is commented out: saved as my_mill.toml, the copy "
                                      "is named my_mill unless you give it a name = \"...\" line.")
    show.add_argument("machine", help="preset name (see `offcut machines`) or path to a TOML file")
    show.add_argument("--resolved", action="store_true",
                      help="print the validated values with defaults filled in, not the file")
    show.set_defaults(func=run_show)
    p.set_defaults(func=run_list)


def run_list(args: argparse.Namespace) -> int:
    presets = list_presets()
    width = max((len(n) for n, _ in presets), default=0)
    for name, description in presets:
        mark = " (default)" if name == DEFAULT_MACHINE else ""
        first = description.split(". ")[0].rstrip(".")
        print(f"{name:<{width}}  {first}{mark}")
    return 0


def unnamed_copy(text: str) -> str:
    """``text`` (a preset's TOML) with its top-level ``name`` line commented out and a note why:
    saved and edited, the copy is named by its own file, never labelled as the preset."""
    table = re.search(r"^\s*\[", text, re.M)
    head, rest = (text[:table.start()], text[table.start():]) if table else (text, "")

    def note(m: re.Match) -> str:
        return (f"# {m.group(0).strip()}   # the preset's name. A copy saved as my_mill.toml is "
                f"named my_mill\n# (its file name); write a name = \"...\" line to name it "
                f"otherwise.")
    return _NAME_LINE.sub(note, head, count=1) + rest


def run_show(args: argparse.Namespace) -> int:
    machine = load_machine(args.machine)       # validates: a bad file is reported, not printed
    path, source = resolve(args.machine)
    text = machine_to_toml(machine) if args.resolved else path.read_text(encoding="utf-8")
    # a preset shown is a starting point for a file of one's own; a file shown is already that
    is_preset = path.resolve().parent == PRESETS_DIR.resolve()
    sys.stdout.write(unnamed_copy(text) if is_preset else text)
    return 0
