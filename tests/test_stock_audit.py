"""The stock model in the audit: the JSON block, the CSV columns, the energy balance, air-cut
replanning, and the options' errors."""

from __future__ import annotations

import json
import math

import pandas as pd
import pytest

from energy.pipeline import audit
from energy.stock import StockBox, material
from energy.stock.audit import StockOptions
from gcode import Source

BOX = StockBox(0.0, 0.0, -10.0, 40.0, 30.0, 0.0)
SLOT_TWICE = """G21 G90
(T1 D=6. CR=0. - ZMIN=-2. - flat end mill)
T1 M6
M3 S10000
G0 Z5
G0 X10 Y10
G1 Z-2 F300
G1 X30
G0 Z5
G0 X10 Y10
G1 Z-2 F300
G1 X30
G0 Z5
M5
M2
"""
FACE_THEN_AIR = """G21 G90
T1 M6
G0 Z5
G0 X-6 Y0
G1 Z-1 F300
""" + "".join(f"G1 X{46 if k % 2 == 0 else -6}\nG1 Y{6 * (k + 1)}\n" for k in range(5)) + """G1 X-6
G1 Z0.5
G1 X35 Y25 F300
G0 Z5
M2
"""


def src(text):
    return Source.from_text(text, name="t.ngc")


def test_cutting_energy_is_k_times_the_volume_and_joins_the_total():
    k = material("aluminium-6061")
    plain = audit(src(SLOT_TWICE), "thesis-dc")
    res = audit(src(SLOT_TWICE), "thesis-dc", stock=StockOptions(BOX, material=k))
    st = res.summary["stock"]
    slot = (20 * 6 + math.pi * 9) * 2
    assert st["volume_removed_mm3"] == pytest.approx(slot, rel=0.01)
    assert st["cutting_energy_j"] == pytest.approx(k.specific_energy_j_mm3 * st["volume_removed_mm3"],
                                                   rel=1e-12)
    for v in ("original", "replanned"):
        assert res.summary["total_energy_j"][v] == pytest.approx(
            plain.summary["total_energy_j"][v] + st["cutting_energy_j"], rel=1e-12)
    assert sum(st["cutting_energy_by_tool_j"].values()) == pytest.approx(st["cutting_energy_j"])
    assert list(st["cutting_energy_by_tool_j"]) == [1]
    assert st["tools"]["T1"].startswith("6 mm flat")
    assert st["specific_energy_j_mm3"] == pytest.approx(
        res.summary["total_energy_j"]["original"] / st["volume_removed_mm3"])


def test_the_summary_table_shows_the_cutting_energy_its_total_holds():
    """The terminal table's energy rows add up to its total: with a material, the cutting
    energy is a row of its own; without one there is no such row."""
    from energy.terminal import format_energy, format_summary
    res = audit(src(SLOT_TWICE), "thesis-dc",
                stock=StockOptions(BOX, material=material("steel-1045")))
    s = res.summary
    text = format_summary(s)
    row = next(line for line in text.splitlines() if line.strip().startswith("Cutting energy"))
    assert row.split()[2:4] == format_energy(s["cutting_energy_j"]["original"]).split()
    parts = sum(s[k]["original"] for k in ("axis_energy_j", "standby_energy_j", "spindle_energy_j",
                                           "cutting_energy_j"))
    assert parts == pytest.approx(s["total_energy_j"]["original"], rel=1e-12)
    per_tool = sum(t["energy_j"]["original"] for t in s["by_tool"].values())
    assert per_tool == pytest.approx(s["total_energy_j"]["original"], rel=1e-12)
    plain = audit(src(SLOT_TWICE), "thesis-dc")
    assert "Cutting energy" not in format_summary(plain.summary)


def test_second_pass_is_air_time_and_energy():
    res = audit(src(SLOT_TWICE), "thesis-dc", stock=StockOptions(BOX))
    st = res.summary["stock"]
    table = res.accounts[res.accounts["version"] == "original"].groupby("segment").agg(
        kind=("kind", "first"), line=("line", "first"), duration_s=("duration_s", "max"))
    # the second plunge and the second slot pass (lines 11, 12) cut air; they are feed moves
    air_lines = sorted(table.loc[sorted(res.stock.air_segments), "line"])
    assert air_lines == [11, 12]
    assert st["air_feed_time_s"]["original"] == pytest.approx(
        table.loc[sorted(res.stock.air_segments), "duration_s"].sum())
    assert st["air_feed_time_share_pct"] == pytest.approx(50.0, abs=0.5)
    assert st["cutting_energy_j"] if "cutting_energy_j" in st else True


def test_replan_air_cuts_plans_the_clear_air_feed_only():
    opts = StockOptions(BOX, replan_air_cuts=True)
    res = audit(src(FACE_THEN_AIR), "thesis-dc", stock=opts)
    recs = {r.line: r for r in res.segments}
    lift = recs[17]                     # G1 Z0.5: the Z lift off the faced floor (Z-1), in air
    assert lift.rapid_class == "air-feed" and lift.replanned
    assert lift.duration_replanned_s < lift.duration_original_s / 5
    diagonal = recs[18]                 # G1 X35 Y25 at Z0.5, above the faced floor
    assert diagonal.rapid_class == "air-feed" and diagonal.replanned
    last_pass = recs[16]                # G1 X-6 at Y30 and Z-1: the last facing pass, cutting
    assert not last_pass.replanned      # the stock's edge (Y 0..30): not an air cut
    cutting = [r for r in res.segments if r.kind == "feed" and r.index not in res.stock.air_segments]
    assert cutting and not any(r.replanned for r in cutting)
    st = res.summary["stock"]
    assert st["air_feed_time_s"]["replanned"] < st["air_feed_time_s"]["original"]
    assert st["air_feed_energy_j"]["replanned"] < st["air_feed_energy_j"]["original"]
    # the saving in time and energy, in the terminal and the report
    from energy.report_html import render_report
    from energy.stock.text import _energy, format_stock
    line = next(t for t in format_stock(st) if "Air cuts replanned" in t)
    assert (f"{_energy(st['air_feed_energy_j']['original'])} -> "
            f"{_energy(st['air_feed_energy_j']['replanned'])}") in line
    assert "Air feeds replanned as rapids" in render_report(res)
    without = audit(src(FACE_THEN_AIR), "thesis-dc", stock=StockOptions(BOX))
    assert not any(r.rapid_class == "air-feed" for r in without.segments)
    assert without.summary["stock"]["replannable_air_feeds"] == 0     # not asked, not looked for


def test_cli_json_csv_and_errors(tmp_path, capsys):
    from energy.cli import main
    prog = tmp_path / "slot.ngc"
    prog.write_text(SLOT_TWICE)
    out = tmp_path / "seg.csv"
    assert main(["audit", str(prog), "--stock", "0,0,-10,40,30,0", "--material", "steel-1045",
                 "--json", "--csv", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    st = summary["stock"]
    for key in ("volume_removed_mm3", "feed_time_s", "air_feed_time_s", "cutting_energy_j",
                "specific_energy_j_mm3", "resolution_mm"):
        assert key in st
    table = pd.read_csv(out)
    assert {"removed_mm3", "air"} <= set(table.columns)
    orig = table[table["version"] == "original"]
    assert orig["removed_mm3"].sum() == pytest.approx(st["volume_removed_mm3"])
    assert set(orig.loc[orig["air"], "line"]) == {11, 12}
    cut = orig[orig["removed_mm3"] > 0]
    assert len(cut) and list(cut["mrr_mm3_s"]) == pytest.approx(
        list(cut["removed_mm3"] / cut["duration_s"]), rel=1e-6)
    assert (orig.loc[orig["removed_mm3"] == 0, "mrr_mm3_s"] == 0).all()
    # per tool and per operation (the comment line before the cut): k x the volume each removed
    assert st["cutting_energy_by_operation_j"] == pytest.approx(
        {"T1 D=6. CR=0. - ZMIN=-2. - flat end mill": st["cutting_energy_j"]})
    for bad, msg in ((["--stock", "1,2,3"], "six numbers"),
                     (["--material", "x"], "--material needs --stock"),
                     (["--stock", "auto", "--material", "unobtainium"], "unknown material"),
                     (["--stock", "auto", "--resolution", "0"], "--resolution")):
        assert main(["audit", str(prog), *bad]) == 2
        err = capsys.readouterr().err
        assert msg in err and "Traceback" not in err, err


def test_optimize_annotate_marks_the_air_lines(tmp_path):
    from energy.optimize import optimize
    from gcode import interpret
    prog = tmp_path / "slot.ngc"
    prog.write_text(SLOT_TWICE)
    out = tmp_path / "out.ngc"
    optimize(str(prog), out, "thesis-dc", stock=StockOptions(BOX))
    text = out.read_text().splitlines()
    marked = [line for line in text if "air cut" in line]
    assert [m.split("(")[0].strip() for m in marked] == ["G1 Z-2 F300", "G1 X30"]
    moves = lambda p: [(s.kind, s.line) for s in interpret(str(p)) if s.kind in ("rapid", "feed")]
    assert len(moves(out)) == len(moves(prog))


def test_mcap_log_carries_the_stock_grid_and_the_removal(tmp_path, capsys):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
    from energy.cli import main
    import numpy as np
    prog = tmp_path / "slot.ngc"
    prog.write_text(SLOT_TWICE)
    log = tmp_path / "a.mcap"
    assert main(["audit", str(prog), "--stock", "0,0,-10,40,30,0", "--log", str(log), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    with open(log, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        grids = [decoded for _, _, _, decoded in reader.iter_decoded_messages(topics=["/stock"])]
    with open(log, "rb") as fh:
        removal = [json.loads(m.data) for _, _, m in make_reader(fh).iter_messages(
            topics=["/stock/removal"])]
    assert len(grids) == 1
    g = grids[0]
    h = np.frombuffer(g.data, dtype=np.float32).reshape(-1, g.column_count) * 1000.0
    assert h.shape == (120, 160)
    removed_mm3 = float(np.sum(0.0 - h)) * 0.25 * 0.25      # stock top at Z0
    assert removed_mm3 == pytest.approx(summary["stock"]["volume_removed_mm3"], rel=1e-5)
    assert sum(r["removed_mm3"] for r in removal) == pytest.approx(
        summary["stock"]["volume_removed_mm3"])
    assert sorted(r["line"] for r in removal if r["air"]) == [11, 12]


def _png_pixels(data: bytes):
    """(height, width, 3) uint8 of an 8-bit truecolour PNG without filters (as the report writes)."""
    import struct
    import zlib
    import numpy as np
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat = 8, b""
    w = h = 0
    while pos < len(data):
        n = struct.unpack(">I", data[pos:pos + 4])[0]
        tag, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        if tag == b"IHDR":
            w, h = struct.unpack(">II", body[:8])
        elif tag == b"IDAT":
            idat += body
        pos += 12 + n
    raw = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(h, 1 + 3 * w)
    assert not raw[:, 0].any()                      # filter type 0 on every row
    return raw[:, 1:].reshape(h, w, 3)


def test_html_report_shows_the_stock_from_above_with_the_air_cuts_drawn(tmp_path):
    """The report's stock section: its figures, the height field seen from above (the slot's
    cells shaded as cut, the rest as untouched stock, north up) and the two air moves of the
    second pass drawn where they are (560 px for the 40 mm block: 14 px/mm, Y up)."""
    import base64
    import re
    from energy.report_html import write_report
    res = audit(src(SLOT_TWICE), "thesis-dc", stock=StockOptions(BOX))
    out = tmp_path / "r.html"
    write_report(res, out)
    text = out.read_text()
    section = re.search(r'<section id="stock">.*?</section>', text, re.S).group(0)
    vol = res.summary["stock"]["volume_removed_mm3"] / 1000
    assert f"{vol:,.2f} cm³" in section and "Feed time cutting air" in section
    assert "guess" not in section
    png = base64.b64decode(re.search(r'href="data:image/png;base64,([^"]+)"', section).group(1))
    px = _png_pixels(png)
    assert px.shape == (120, 160, 3)                # 40 x 30 mm at 0.25 mm
    untouched = (222, 222, 216)
    row = lambda y_mm: 119 - int(y_mm / 0.25)       # north up: row 0 is the top (Y30)
    col = lambda x_mm: int(x_mm / 0.25)
    assert tuple(px[row(10.1), col(20.1)]) != untouched          # in the slot (Y 7-13, X 7-33)
    assert tuple(px[row(25.1), col(35.1)]) == untouched
    assert tuple(px[row(10.1), col(36.1)]) == untouched          # beyond the slot's end
    lines = re.findall(r'<line x1="([\d.]+)" y1="([\d.]+)" x2="([\d.]+)" y2="([\d.]+)"/>', section)
    assert sorted(tuple(map(float, line)) for line in lines) == [
        (140.0, 280.0, 140.0, 280.0), (140.0, 280.0, 420.0, 280.0)]
    with_k = audit(src(SLOT_TWICE), "thesis-dc",
                   stock=StockOptions(BOX, material=material("aluminium-6061")))
    write_report(with_k, out)
    e = f'{with_k.summary["stock"]["cutting_energy_j"]:,.1f} J'
    assert f"<tr><th>Cutting energy, tool T1</th><td>{e}</td></tr>" in out.read_text()
    assert ("<tr><th>Cutting energy, operation T1 D=6. CR=0. - ZMIN=-2. - flat end mill</th>"
            f"<td>{e}</td></tr>") in out.read_text()
    guessed = audit(src(SLOT_TWICE), "thesis-dc", stock=StockOptions("auto"))
    write_report(guessed, out)
    assert "The stock is a guess" in out.read_text()


def test_lathe_and_rotary_programs_say_removal_is_not_modelled_in_every_output(tmp_path, capsys):
    from energy.cli import main
    prog = tmp_path / "rot.ngc"
    prog.write_text("G21 G90\nG0 Z5\nG0 X10 Y10\nG1 Z-1 F300\nG1 X20 A90\nG0 Z5\nM2\n")
    report = tmp_path / "r.html"
    assert main(["audit", str(prog), "--machine", "vmc-yaskawa-sgmsh-4axis", "--stock",
                 "0,0,-10,40,30,0", "--report", str(report)]) == 0
    out = capsys.readouterr().out
    assert "material removal not modelled: line 5 moves a rotary axis" in out
    assert "Volume removed" not in out
    assert "Material removal is not modelled: line 5 moves a rotary axis" in report.read_text()
    assert main(["audit", str(prog), "--machine", "vmc-yaskawa-sgmsh-4axis", "--stock",
                 "0,0,-10,40,30,0", "--json"]) == 0
    st = json.loads(capsys.readouterr().out)["stock"]
    assert st["modelled"] is False and "rotary" in st["why_not"] and "volume_removed_mm3" not in st


def test_the_machine_files_tool_list_sizes_the_tools_no_table_or_comment_describes(tmp_path):
    """A machine file's ``[tools.N]``: T2 (no comment) cuts with the machine's 10 mm ball; T1 keeps
    its CAM comment; a bad entry is refused with its field; the tools survive ``machines show
    --resolved`` (machine_to_toml) and the base preset."""
    from planner import load_machine
    from planner.errors import MachineError
    from planner.machine_file import loads_machine, machine_to_toml
    mill = tmp_path / "mill.toml"
    mill.write_text('base = "thesis-dc"\n[tools.2]\ndiameter_mm = 10.0\ncorner_radius_mm = 5.0\n'
                    '[tools.1]\ndiameter_mm = 20.0\n')
    machine = load_machine(mill)
    assert machine.tools[2].diameter_mm == 10.0 and machine.tools[2].corner_radius_mm == 5.0
    assert loads_machine(machine_to_toml(machine)).tools == machine.tools
    prog = SLOT_TWICE.replace("G0 Z5\nG0 X10 Y10\nG1 Z-2 F300\nG1 X30\nG0 Z5\nM5",
                              "G0 Z5\nT2 M6\nG0 X10 Y20\nG1 Z-2 F300\nG1 X30\nG0 Z5\nM5")
    res = audit(src(prog), machine, stock=StockOptions(BOX))
    st = res.summary["stock"]
    assert st["tools"]["T1"].startswith("6 mm flat (comment")
    assert st["tools"]["T2"] == "10 mm ball (machine file T2)"
    R, depth, length = 5.0, 2.0, 20.0        # the ball's groove (as test_stock's) beside the slot
    segment = R * R * math.acos((R - depth) / R) - (R - depth) * math.sqrt(2 * R * depth - depth ** 2)
    groove = segment * length + math.pi * depth ** 2 * (3 * R - depth) / 3
    slot = (20 * 6 + math.pi * 9) * 2
    assert st["volume_removed_mm3"] == pytest.approx(slot + groove, rel=0.01)
    assert not any("no size known" in w for w in st["warnings"])
    for body, field in (("[tools.3]\ncorner_radius_mm = 1.0\n", "tools.3.diameter_mm"),
                        ("[tools.3]\ndiameter_mm = 4.0\ncorner_radius_mm = 3.0\n",
                         "tools.3.corner_radius_mm"),
                        ("[tools.x]\ndiameter_mm = 4.0\n", "tools.x"),
                        ("[tools.3]\ndiameter_mm = 4.0\nflutes = 2\n", "tools.3.flutes")):
        with pytest.raises(MachineError) as err:
            loads_machine('base = "thesis-dc"\n' + body)
        assert err.value.field == field


def test_replanned_air_cuts_get_a_savings_line_and_are_counted_apart_from_the_g0s():
    """``--replan-air-cuts`` runs feeds as rapids, as ``--fast-feed`` does: the summary's
    ``air_feed`` block says what they gain (their time, the stand-by and spindle power over it,
    their axis energy), the Rapids line names them among the rapids, and a feed that does not move
    (a repeated ``G1 X35 Y25``, as Fusion writes repeated Z words) is not an air cut to replan (it
    was counted as a zero-length "rapid" kept as G00)."""
    from energy.terminal import format_summary
    program = FACE_THEN_AIR.replace("G1 X35 Y25 F300\n", "G1 X35 Y25 F300\nG1 X35 Y25\n")
    res = audit(src(program), "thesis-dc", stock=StockOptions(BOX, replan_air_cuts=True))
    s, st = res.summary, res.summary["stock"]
    air = [r for r in res.segments if r.rapid_class == "air-feed"]
    assert 18 in [r.line for r in air] and 19 not in [r.line for r in air]   # not the repeat
    assert all(r.replanned for r in air) and "zero_length" not in s["not_replanned"]
    g0s = sum(1 for r in res.segments if r.kind == "rapid")
    assert s["rapids"] == g0s + len(air)
    ff, machine = s["air_feed"], res.machine
    dt = sum(r.duration_original_s - r.duration_replanned_s for r in air)
    assert ff["replanned"] == st["replanned_air_feeds"] == len(air)
    assert ff["time_saved_s"] == pytest.approx(dt, rel=1e-9) and dt > 8.0
    assert not any(r.spindle_on for r in air)
    assert ff["standby_spindle_saved_j"] == pytest.approx(machine.standby_power_w * dt, rel=1e-9)
    text = format_summary(s)
    n = len(air)
    assert f"--replan-air-cuts: {n} air feeds run as rapids" in text
    assert (f"replanned: {n} (of them {n} air feeds run as rapids), "
            f"not replanned: {s['rapids'] - n}") in text
    from energy.report_html import render_report
    page = render_report(res)
    assert f"--replan-air-cuts: {n} air feeds run as rapids" in page
    assert f"Air feeds replanned as rapids: {n} of {st['air_feeds']['original']}; all air cuts" in page
    # the air feeds have their own energy category, in both versions: "Rapids (G00)" holds the
    # G00s alone (it read 219 -> 243 J with the air feeds run as rapids counted in it)
    cats = s["energy_by_category_j"]
    for v in ("original", "replanned"):
        assert cats["rapid_feeds"][v] == pytest.approx(
            sum(getattr(r, f"energy_{v}_j") for r in air), rel=1e-9)
        assert cats["rapids"][v] == pytest.approx(
            sum(getattr(r, f"energy_{v}_j") for r in res.segments if r.kind == "rapid"), rel=1e-9)
    assert ">Rapids (G00)<" in page and ">G01 run as rapids (--fast-feed, air cuts)<" in page
    from energy.stock.text import format_stock
    assert any(f"Air cuts replanned: {n} of " in t for t in format_stock(st))


def test_an_inch_stock_given_in_inches_gets_the_box_in_mm_to_give():
    """The stock box is in mm whatever the program's units; the user of an inch program who writes
    the plate as 4 x 3 x 0.5 (inches) gets a box the program never touches, and the warning now
    gives the same box in mm, which the program does cut."""
    from conftest import SAMPLES
    program = Source.from_path(SAMPLES / "inch_plate.ngc")
    res = audit(program, "thesis-dc", stock=StockOptions(StockBox(0, 0, -0.5, 4, 3, 0)))
    st = res.summary["stock"]
    assert st["volume_removed_mm3"] == 0.0
    warning = next(w for w in st["warnings"] if "never touches" in w)
    given = warning.rsplit("--stock ", 1)[1]
    assert given == "0,0,-12.7,101.6,76.2,0"
    box = StockBox(*(float(v) for v in given.split(",")))
    cut = audit(program, "thesis-dc", stock=StockOptions(box)).summary["stock"]
    assert cut["volume_removed_mm3"] > 0.0
    assert not any("never touches" in w for w in cut["warnings"])
    # a box that is wrong in mm and in inches alike gets no such hint
    far = audit(program, "thesis-dc", stock=StockOptions(StockBox(500, 500, -10, 600, 600, 0)))
    assert not any("read in inches" in w for w in far.summary["stock"]["warnings"])
