"""Energy accounts: per segment and axis, per segment, and per program (numpy; pandas frames on demand).

The long table (``accounts``) has one row per (version, segment, axis), ``version`` in
{"original", "replanned"}; it is the one table the report, the CSV, the diff and the MCAP summary are
views of. Columns (units in the names):

* keys: ``version``, ``segment`` (index in the program), ``axis``, ``line``, ``kind`` (segment kind:
  rapid, feed, arc, dwell, tool_change), ``tool`` (tool in the spindle; 0 = none), ``rapid_class``
  (None for non-rapids), ``replanned`` (bool: this segment's replanned version is an OT/OE plan),
  ``reason_code`` (the ``planner.errors.Reason`` a rapid kept its G00 for, else ""), ``reason``
  (the same in words, with the move's numbers), ``spindle_on`` (bool), ``t0_s`` (start time
  of the segment in that version's program);
* :func:`axis_account`'s values: ``duration_s``, ``input_energy_j`` (∫v·i dt, net: regenerated
  energy counts negative), ``input_energy_noregen_j`` (only the control periods drawing energy
  count — a drive that burns regenerated energy in a braking resistor), ``regenerated_j`` (what
  the drive gave back: the difference of the two), ``copper_loss_j``,
  ``mech_work_j`` (shaft work ∫T_motor·ω dt), ``friction_loss_j`` (viscous, ∫Bω² dt),
  ``static_work_j`` (work against static friction and gravity), ``kinetic_change_j``,
  ``magnetic_change_j``, ``peak_current_a``, ``peak_voltage_v``, ``saturated_s`` (time at the
  voltage limit), ``final_error_mm`` (reference − simulated position at the end), ``max_error_mm``.

Balance (exact per segment, ``tests/test_energy_balance.py``): input = copper + magnetic change +
mech work; mech work = friction + static + kinetic change.
"""

from __future__ import annotations

import numpy as np

from energy.columns import ColumnStore, StringColumn  # noqa: F401 (StringColumn: shared)

from planner.errors import describe_group, is_opt_in, reason_code, reason_hint
from planner.replan import AIR_FEED, FAST_FEED

VERSIONS = ("original", "replanned")

#: Segment kind -> energy category of the summary. A G1 taken as a rapid (``--fast-feed``, an air
#: cut under ``--replan-air-cuts``) is in ``rapid_feeds`` in both versions, never in ``rapids``:
#: each category holds the same moves in the original and the replanned program, and
#: ``rapids`` only G00s (``rapid_feeds`` is left out of a summary without such G1s).
CATEGORY_OF_KIND = {"rapid": "rapids", "feed": "feeds", "arc": "arcs", "dwell": "dwell",
                    "tool_change": "tool_change"}
CATEGORIES = ("rapids", "rapid_feeds", "feeds", "arcs", "dwell", "tool_change", "standby",
              "spindle")

AXIS_VALUES = ("duration_s", "input_energy_j", "input_energy_noregen_j", "regenerated_j",
               "copper_loss_j",
               "mech_work_j", "friction_loss_j", "static_work_j", "kinetic_change_j",
               "magnetic_change_j", "peak_current_a", "peak_voltage_v", "saturated_s",
               "final_error_mm", "max_error_mm")
_FLOAT_KEYS = ("t0_s",) + AXIS_VALUES
_INT_KEYS = ("segment", "line", "tool")
_BOOL_KEYS = ("replanned", "spindle_on")
_STR_KEYS = ("version", "axis", "kind", "rapid_class", "reason_code", "reason")
COLUMNS = ("version", "segment", "axis", "line", "kind", "tool", "rapid_class", "replanned",
           "reason_code", "reason", "spindle_on", "t0_s") + AXIS_VALUES


def axis_account(axis, sim) -> dict:
    """The account of one simulated axis over one segment (``sim``: ``energy.simulate.SimulatedAxis``;
    ``axis`` is the machine's Axis, kept for the signature's symmetry with the planner)."""
    return {
        "duration_s": sim.duration_s,
        "input_energy_j": sim.input_energy_j,
        "input_energy_noregen_j": sim.input_energy_noregen_j,
        "regenerated_j": sim.input_energy_noregen_j - sim.input_energy_j,
        "copper_loss_j": sim.copper_loss_j,
        "mech_work_j": sim.mech_work_j,
        "friction_loss_j": sim.friction_loss_j,
        "static_work_j": sim.static_work_j,
        "kinetic_change_j": sim.kinetic_change_j,
        "magnetic_change_j": sim.magnetic_change_j,
        "peak_current_a": sim.peak_current_a,
        "peak_voltage_v": sim.peak_voltage_v,
        "saturated_s": sim.saturated_s,
        "final_error_mm": sim.final_error_mm,
        "max_error_mm": sim.max_error_mm,
    }


class AccountsBuilder:
    """Collects account rows column by column in compact arrays (a million-segment program makes
    millions of rows: no dict per row is kept, text columns are codes; ``energy.columns``).
    ``store`` is the :class:`~energy.columns.ColumnStore` (the pipeline spills it to disk)."""

    def __init__(self):
        self.store = ColumnStore(ACCOUNT_SCHEMA)

    def add(self, *, version: str, segment: int, axis: str, line: int, kind: str,
            tool: "int | None", rapid_class: "str | None", replanned: bool, reason: str,
            spindle_on: bool, t0_s: float, values: dict, reason_code: str = "") -> None:
        put = self.store.put
        put["version"](version)
        put["axis"](axis)
        put["kind"](kind)
        put["rapid_class"](rapid_class)
        put["reason"](reason)
        put["reason_code"](reason_code)
        put["segment"](segment)
        put["line"](line)
        put["tool"](0 if tool is None else int(tool))
        put["replanned"](bool(replanned))
        put["spindle_on"](bool(spindle_on))
        put["t0_s"](t0_s)
        for k in AXIS_VALUES:
            put[k](values[k])

    def __len__(self) -> int:
        return len(self.store)

    def frame(self, *, release: bool = False) -> "pd.DataFrame":
        """The table (``release``: the builder is emptied)."""
        out = self.store.frame(list(COLUMNS))
        if release:
            self.store = ColumnStore(ACCOUNT_SCHEMA)
        return out


ACCOUNT_SCHEMA = {k: ("f" if k in _FLOAT_KEYS else "q" if k in _INT_KEYS else
                      "b" if k in _BOOL_KEYS else "s") for k in COLUMNS}


_SEGMENT_FIRST = ("line", "kind", "tool", "rapid_class", "replanned", "reason_code", "reason",
                  "spindle_on", "t0_s")
_SEGMENT_MAX = ("duration_s", "peak_current_a", "peak_voltage_v", "saturated_s")


SEGMENT_SCHEMA = {"segment": "q", "version": "s", "line": "q", "kind": "s", "tool": "q",
                  "rapid_class": "s", "replanned": "b", "reason_code": "s", "reason": "s",
                  "spindle_on": "b", "t0_s": "f", **{c: "f" for c in AXIS_VALUES}}


def _run_starts(seg: np.ndarray, ver: np.ndarray) -> np.ndarray:
    """The first row of each run of rows with the same (segment, version)."""
    change = np.empty(len(seg), dtype=bool)
    change[:1] = True
    change[1:] = (seg[1:] != seg[:-1]) | (ver[1:] != ver[:-1])
    return np.flatnonzero(change)


def _reduce_runs(column, starts: np.ndarray) -> "dict[str, np.ndarray]":
    """The axis values of each run of rows (``column(name)``: the rows' values): sums, or the
    largest value (durations, peaks, saturated time, errors; ``final_error_mm`` by magnitude)."""
    out = {}
    for c in AXIS_VALUES:
        values = column(c)
        if c == "final_error_mm":
            out[c] = np.maximum.reduceat(np.abs(values), starts)
        elif c in _SEGMENT_MAX or c.endswith("_error_mm"):
            out[c] = np.maximum.reduceat(values, starts)
        else:
            out[c] = np.add.reduceat(values, starts)
    return out


def segment_table(accounts: "pd.DataFrame") -> "pd.DataFrame":
    """One row per (segment, version) summed over the axes (durations, peaks and saturated time
    are the largest over the axes, ``final_error_mm`` / ``max_error_mm`` the largest magnitude),
    ordered by segment then version.

    The rows of one (segment, version) are usually consecutive (the pipeline adds them so): then
    each column is reduced over its runs with numpy, without copying the table; otherwise pandas
    groups them. (The pipeline builds the same table as it goes: :class:`SegmentTableBuilder`.)"""
    import pandas as pd
    if accounts.empty:
        return pd.DataFrame(columns=["segment", "version", *_SEGMENT_FIRST,
                                     *(c for c in AXIS_VALUES)])
    seg = accounts["segment"].to_numpy()
    ver = accounts["version"].to_numpy()
    starts = _run_starts(seg, ver)
    keys = pd.MultiIndex.from_arrays([seg[starts], ver[starts]])
    if not keys.is_unique:
        return _segment_table_grouped(accounts)
    out = {"segment": seg[starts], "version": ver[starts]}
    for c in _SEGMENT_FIRST:
        if c in accounts.columns:
            out[c] = accounts[c].to_numpy()[starts]
    out.update(_reduce_runs(lambda c: accounts[c].to_numpy(), starts))
    table = pd.DataFrame(out)
    order = np.lexsort((table["version"].to_numpy(), table["segment"].to_numpy()))
    if not np.array_equal(order, np.arange(len(order))):
        table = table.iloc[order].reset_index(drop=True)
    return table


class SegmentTableBuilder:
    """:func:`segment_table` built batch by batch as the audit goes, into a
    :class:`~energy.columns.ColumnStore` (``SEGMENT_SCHEMA``) spilled to disk: the audit never
    holds the table of a long program in memory. Each batch's account rows (the rows of one
    (segment, version) consecutive, no segment in two batches) are reduced as
    :func:`segment_table` reduces them."""

    SPILL_ROWS = 1 << 14

    def __init__(self) -> None:
        self.store = ColumnStore(SEGMENT_SCHEMA)

    def add_runs(self, rows: ColumnStore) -> None:
        """Reduce the account rows ``rows`` holds in memory (an ``ACCOUNT_SCHEMA`` store)."""
        if not rows.held():
            return
        column = rows.memory_column
        starts = _run_starts(column("segment"), column("version"))
        for c, kind in SEGMENT_SCHEMA.items():
            if c in AXIS_VALUES:
                continue
            if kind == "s":
                self.store.extend_text(c, column(c)[starts], rows.text_values(c))
            else:
                self.store.extend(c, column(c)[starts])
        for c, values in _reduce_runs(column, starts).items():
            self.store.extend(c, values)
        if self.store.held() >= self.SPILL_ROWS:
            self.store.spill()

    def finish(self) -> ColumnStore:
        """The table, ordered by segment then version."""
        store = self.store
        store.spill()
        seg = store.codes("segment")
        values = store.text_values("version")
        rank = np.argsort(np.argsort(np.array(values, dtype=object))) if values else \
            np.empty(0, dtype=np.int64)
        ver = rank[store.codes("version")] if len(seg) else seg
        order = np.lexsort((ver, seg))
        if not np.array_equal(order, np.arange(len(order))):
            store = store.take(order)
            store.spill()
        return store


def kahan_group_sums(labels, values, groups: int) -> "list[float]":
    """The sum of ``values`` per label (0 .. groups-1; others skipped), compensated in row order
    exactly as pandas' ``groupby().sum()`` does (so its figures stay those of the pandas table)."""
    total = [0.0] * groups
    comp = [0.0] * groups
    for label, x in zip(labels, values):
        if not 0 <= label < groups:
            continue
        y = x - comp[label]
        t = total[label] + y
        c = t - total[label] - y
        comp[label] = 0.0 if c != c else c          # an infinite value: no compensation
        total[label] = t
    return total


def _table_access(table):
    """``(number(name) -> numpy array, text(name) -> (codes, values))`` of a segment table: a
    :class:`~energy.columns.ColumnStore` or a pandas DataFrame (missing text is None)."""
    if isinstance(table, ColumnStore):
        return table.codes, lambda name: (table.codes(name), table.text_values(name))

    def text(name):
        index: dict = {}
        raw = table[name].to_numpy(dtype=object)
        codes = np.fromiter((index.setdefault(v if isinstance(v, str) else None, len(index))
                             for v in raw), dtype=np.int64, count=len(raw))
        return codes, list(index)
    return (lambda name: table[name].to_numpy()), text


def _segment_table_grouped(accounts: pd.DataFrame) -> pd.DataFrame:
    """:func:`segment_table` for rows in any order (pandas groupby; copies the table)."""
    acc = accounts.assign(final_error_mm=accounts["final_error_mm"].abs())
    agg = {c: "first" for c in _SEGMENT_FIRST if c in acc.columns}
    for c in AXIS_VALUES:
        agg[c] = "max" if c in _SEGMENT_MAX or c.endswith("_error_mm") else "sum"
    out = acc.groupby(["segment", "version"], as_index=False, sort=True, dropna=False).agg(agg)
    return out.reset_index(drop=True)


def segment_total_energy_j(machine, duration_s: float, axis_energy_j: float,
                           spindle_on: bool) -> float:
    """A segment's total energy: the axes' input energy plus stand-by (``machine.standby_power_w``)
    and, while the spindle turns, spindle power over its duration — the terms :func:`summarize` sums
    for the program."""
    return (axis_energy_j + machine.standby_power_w * duration_s
            + (machine.spindle_power_w * duration_s if spindle_on else 0.0))


def segment_saving_j(machine, duration_s: "dict[str, float]", axis_energy_j: "dict[str, float]",
                     spindle_on: bool) -> float:
    """What a segment's replanned version saves in total energy against its original (J,
    negative when it costs more): :func:`segment_total_energy_j` of each version
    (``duration_s`` / ``axis_energy_j`` per version), the figure a plan is kept and ranked by."""
    return (segment_total_energy_j(machine, duration_s["original"], axis_energy_j["original"],
                                   spindle_on)
            - segment_total_energy_j(machine, duration_s["replanned"], axis_energy_j["replanned"],
                                     spindle_on))


def _pair(values: dict) -> dict:
    return {v: float(values.get(v, 0.0)) for v in VERSIONS}


def _pct(o: float, r: float) -> float:
    return (o - r) / o * 100.0 if o else 0.0


def reason_group(code: str) -> str:
    """The group a kept rapid counts in: its reason code (``planner.errors.Reason``; an empty or
    unknown code is ``"rejected"``)."""
    return reason_code(code).value


class ReasonGroups:
    """The rapids kept as G00, counted by reason code, with the range of the numbers each was
    judged by (heights, limits, times: ``PlannedSegment.reason_values``)."""

    def __init__(self) -> None:
        self._groups: "dict[str, list]" = {}     # code -> [count, value lo, hi, limit lo, hi]

    def add(self, code: str, value: "float | None" = None, limit: "float | None" = None) -> None:
        g = self._groups.setdefault(reason_group(code), [0, None, None, None, None])
        g[0] += 1
        for k, x in ((1, value), (3, limit)):
            if x is not None:
                g[k] = x if g[k] is None else min(g[k], x)
                g[k + 1] = x if g[k + 1] is None else max(g[k + 1], x)

    def counts(self) -> "dict[str, int]":
        return {code: g[0] for code, g in self.groups_sorted()}

    def groups_sorted(self) -> "list[tuple[str, list]]":
        """(code, stats) with the groups the user can opt in first, then by count."""
        return sorted(self._groups.items(), key=lambda kv: (not is_opt_in(kv[0]), -kv[1][0], kv[0]))

    def table(self, *, with_count: bool = True) -> "list[dict]":
        """The groups as the summary carries them: ``code``, ``count``, ``text`` (one readable line
        with the value range, the count unless ``with_count=False``, and the hint), ``hint``,
        ``opt_in``, ``value_range`` / ``limit_range`` ([min, max] or None)."""
        out = []
        for code, (n, vlo, vhi, llo, lhi) in self.groups_sorted():
            value = None if vlo is None else (vlo, vhi)
            limit = None if llo is None else (llo, lhi)
            out.append({"code": code, "count": n,
                        "text": describe_group(code, n, value, limit, with_count=with_count),
                        "hint": reason_hint(code), "opt_in": is_opt_in(code),
                        "value_range": list(value) if value else None,
                        "limit_range": list(limit) if limit else None})
        return out


def summarize(accounts: "pd.DataFrame | None", machine, *, file: str = "",
              rapids: "int | None" = None, replanned_rapids: "int | None" = None,
              not_replanned: "ReasonGroups | None" = None, segments=None) -> dict:
    """The program totals, ``{"original": .., "replanned": ..}`` each (see the module docstring
    of ``energy.pipeline`` for the keys). Stand-by energy = ``machine.standby_power_w`` × cycle
    time; spindle energy = ``machine.spindle_power_w`` × the time the spindle turns. Rapid counts
    default to those in the table (``rapid_class`` not None); the pipeline passes its own, which
    also count rapids of zero duration. ``segments``: :func:`segment_table` of ``accounts`` when
    the caller has it already (a DataFrame, or the pipeline's ``ColumnStore``).

    numpy over the columns, no pandas: each figure is the sum pandas made of the table (a column's
    ``sum()``, pairwise; a ``groupby().sum()``, compensated: :func:`kahan_group_sums`)."""
    seg = segment_table(accounts) if segments is None else segments
    number, text = _table_access(seg)
    ver_codes, ver_values = text("version")
    in_version = {v: ver_codes == (ver_values.index(v) if v in ver_values else -1)
                  for v in VERSIONS}
    duration = np.asarray(number("duration_s"), dtype=float)
    energy = np.asarray(number("input_energy_j"), dtype=float)
    noregen = np.asarray(number("input_energy_noregen_j"), dtype=float)
    spinning = np.asarray(number("spindle_on")).astype(bool)
    tools = np.asarray(number("tool"))
    class_codes, class_values = text("rapid_class")

    def rows_of_class(test) -> np.ndarray:
        """Per row: whether its rapid class (None for a move that is no rapid) passes ``test``."""
        return (np.array([test(v) for v in class_values], dtype=bool)[class_codes]
                if len(class_codes) else np.zeros(0, dtype=bool))
    is_rapid = rows_of_class(lambda v: v is not None)
    replanned = np.asarray(number("replanned")).astype(bool)
    out: dict = {}
    cycle = {v: float(duration[m].sum()) for v, m in in_version.items()}
    axis_e = {v: float(energy[m].sum()) for v, m in in_version.items()}
    axis_noregen = {v: float(noregen[m].sum()) for v, m in in_version.items()}
    spin_t = {v: float(duration[m & spinning].sum()) for v, m in in_version.items()}
    standby = {v: machine.standby_power_w * cycle[v] for v in VERSIONS}
    spindle = {v: machine.spindle_power_w * spin_t[v] for v in VERSIONS}
    total = {v: axis_e[v] + standby[v] + spindle[v] for v in VERSIONS}
    out["cycle_time_s"] = _pair(cycle)
    out["axis_energy_j"] = _pair(axis_e)
    out["axis_energy_noregen_j"] = _pair(axis_noregen)
    out["standby_energy_j"] = _pair(standby)
    out["spindle_energy_j"] = _pair(spindle)
    out["spindle_time_s"] = _pair(spin_t)
    out["total_energy_j"] = _pair(total)
    out["total_kwh"] = {v: total[v] / 3.6e6 for v in VERSIONS}
    out["savings_pct"] = _pct(total["original"], total["replanned"])
    out["axis_savings_pct"] = _pct(axis_e["original"], axis_e["replanned"])
    out["time_savings_pct"] = _pct(cycle["original"], cycle["replanned"])
    orig = in_version["original"]
    out["rapids"] = int((orig & is_rapid).sum()) if rapids is None else int(rapids)
    out["replanned_rapids"] = (int((orig & is_rapid & replanned).sum())
                               if replanned_rapids is None else int(replanned_rapids))
    if not_replanned is None:
        not_replanned = ReasonGroups()
        code_codes, code_values = text("reason_code")
        for code in code_codes[orig & is_rapid & ~replanned]:
            not_replanned.add(code_values[code])
    for rapid_class, key in ((FAST_FEED, "fast_feed"), (AIR_FEED, "air_feed")):
        # G1s run as rapids (--fast-feed) and feeds that cut air (--replan-air-cuts): a plan moves
        # at the drives' limits, not the programmed F, so their saving is mostly time (stand-by,
        # spindle), which the output says
        fast = rows_of_class(lambda v: v == rapid_class) & replanned
        if not (fast & orig).any():
            continue
        t = {v: float(duration[m & fast].sum()) for v, m in in_version.items()}
        spin = {v: float(duration[m & fast & spinning].sum()) for v, m in in_version.items()}
        e = {v: float(energy[m & fast].sum()) for v, m in in_version.items()}
        out[key] = {
            "replanned": int((fast & orig).sum()),
            "time_saved_s": t["original"] - t["replanned"],
            "axis_energy_saved_j": e["original"] - e["replanned"],
            "standby_spindle_saved_j": (machine.standby_power_w * (t["original"] - t["replanned"])
                                        + machine.spindle_power_w
                                        * (spin["original"] - spin["replanned"]))}
    out["not_replanned"] = not_replanned.counts()
    out["not_replanned_groups"] = not_replanned.table()
    # energy category of each row: a rapid (any kind replanned as one) or its kind's; -1: none
    kind_codes, kind_values = text("kind")
    category_of_code = np.array([CATEGORIES.index(CATEGORY_OF_KIND[k])
                                 if k in CATEGORY_OF_KIND else -1 for k in kind_values],
                                dtype=np.int64)
    g1_rapid = rows_of_class(lambda v: v in (FAST_FEED, AIR_FEED))
    category = np.where(g1_rapid, CATEGORIES.index("rapid_feeds"),
                        np.where(is_rapid, CATEGORIES.index("rapids"),
                                 category_of_code[kind_codes] if len(kind_codes) else kind_codes))
    cats: dict = {c: {v: 0.0 for v in VERSIONS} for c in CATEGORIES}
    for v, m in in_version.items():
        sums = kahan_group_sums(category[m].tolist(), energy[m].tolist(), len(CATEGORIES))
        present = np.unique(category[m])
        for k in present[present >= 0]:
            cats[CATEGORIES[k]][v] = float(sums[k])
        cats["standby"][v] = standby[v]
        cats["spindle"][v] = spindle[v]
    if not any(cats["rapid_feeds"].values()):
        del cats["rapid_feeds"]         # (no G1 was taken as a rapid: the summary has no row)
    out["energy_by_category_j"] = cats
    by_tool: dict = {}
    for v, m in in_version.items():
        for tool in np.unique(tools[m]):
            entry = by_tool.setdefault(int(tool), {"time_s": {x: 0.0 for x in VERSIONS},
                                                   "energy_j": {x: 0.0 for x in VERSIONS},
                                                   "axis_energy_j": {x: 0.0 for x in VERSIONS}})
            rows = m & (tools == tool)
            t = float(duration[rows].sum())
            e_axis = float(energy[rows].sum())
            t_spin = float(duration[rows & spinning].sum())
            entry["time_s"][v] = t
            entry["axis_energy_j"][v] = e_axis
            entry["energy_j"][v] = (e_axis + machine.standby_power_w * t
                                    + machine.spindle_power_w * t_spin)
    out["by_tool"] = dict(sorted(by_tool.items()))
    out["machine"] = getattr(machine, "name", str(machine))
    out["file"] = str(file)
    return out


def write_segment_csv(table, fh, float_format: str = "%.9g") -> None:
    """Write the segment table (a :class:`~energy.columns.ColumnStore` of ``SEGMENT_SCHEMA``) as
    CSV, chunk by chunk, byte for byte as pandas' ``to_csv(index=False, float_format=...)``
    writes it (numbers with ``float_format``, booleans True/False, missing text empty)."""
    import csv
    writer = csv.writer(fh, lineterminator="\n", quoting=csv.QUOTE_MINIMAL)
    names = list(table.schema)
    writer.writerow(names)
    for start, stop in table.chunks(4096):      # a chunk as strings: ~1 kB a row
        columns = []
        for name in names:
            kind = table.schema[name]
            if kind == "f":
                columns.append(["" if x != x else float_format % x
                                for x in table.codes(name, start, stop).tolist()])
            elif kind == "b":
                columns.append(table.codes(name, start, stop).astype(bool).tolist())
            elif kind == "s":
                values = ["" if v is None else v for v in table.text_values(name)]
                columns.append([values[k] for k in table.codes(name, start, stop).tolist()])
            else:
                columns.append(table.codes(name, start, stop).tolist())
        writer.writerows(zip(*columns))
