"""Subprograms in other files: ``o<name> call`` -> ``name.ngc``, ``M98 P1234`` / ``G65 P1234`` ->
``O1234.nc`` / ``O01234.nc`` / ``1234.nc``, in the program's folder then ``--subroutine-path``;
a miss names the files tried; nothing outside those folders is read."""

from __future__ import annotations

import os
import subprocess

import pytest

from gcode import GCodeError, Settings, Source, interpret
from gcode.subprogram_files import program_file_names
from tests.rs274 import compare, have_rs274, our_moves, parse_canon


def xs(path, **kw) -> list:
    return [round(m.end[0], 6) for m in our_moves(interpret(path, **kw))]


def test_oword_call_reads_name_ngc_from_the_programs_folder_like_rs274(tmp_path):
    (tmp_path / "hop.ngc").write_text("o<hop> sub\nG0 X#1\nG1 Y[#1 * 2] F100\no<hop> endsub\n")
    main = tmp_path / "main.ngc"
    main.write_text("G21\no<hop> call [3]\no<hop> call [4]\nM2\n")
    ours = our_moves(interpret(main, dialect="linuxcnc"))
    assert [m.end[:2] for m in ours] == [(3, 0), (3, 6), (4, 6), (4, 8)]
    if have_rs274():
        # rs274 looks subroutine files up in its working directory
        run = subprocess.run(["rs274", "-g", "main.ngc"], cwd=tmp_path, capture_output=True,
                             text=True, env={**os.environ, "HOME": str(tmp_path)},
                             stdin=subprocess.DEVNULL, timeout=60)
        assert run.returncode == 0, run.stderr
        assert compare(parse_canon(run.stdout), ours) is None


def test_subroutine_path_is_searched_after_the_programs_folder(tmp_path):
    lib, other, prog = tmp_path / "lib", tmp_path / "other", tmp_path / "prog"
    for d in (lib, other, prog):
        d.mkdir()
    (lib / "drill.ngc").write_text("o<drill> sub\nG0 X1\no<drill> endsub\n")
    (other / "drill.ngc").write_text("o<drill> sub\nG0 X2\no<drill> endsub\n")
    main = prog / "main.ngc"
    main.write_text("G21\no<drill> call\nM2\n")
    assert xs(main, dialect="linuxcnc", settings=Settings(subroutine_path=(lib, other))) == [1]
    assert xs(main, dialect="linuxcnc", settings=Settings(subroutine_path=(other, lib))) == [2]
    (prog / "drill.ngc").write_text("o<drill> sub\nG0 X3\no<drill> endsub\n")
    assert xs(main, dialect="linuxcnc", settings=Settings(subroutine_path=(lib,))) == [3]


def test_a_missing_subroutine_names_every_file_tried(tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    main = tmp_path / "main.ngc"
    main.write_text("G21\nG0 X1\no<nothere> call\nM2\n")
    with pytest.raises(GCodeError) as info:
        list(interpret(main, dialect="linuxcnc", settings=Settings(subroutine_path=(lib,))))
    exc = info.value
    assert exc.line == 3 and str(main) in str(exc)
    for folder in (tmp_path, lib):
        for name in ("nothere.ngc", "nothere.nc"):
            assert str(folder / name) in exc.message
    assert "--subroutine-path" in str(exc)


@pytest.mark.parametrize("label", ["../hop", "sub/hop", "..", "a\\\\b"])
def test_names_that_leave_the_folders_are_refused(label, tmp_path):
    (tmp_path / "hop.ngc").write_text("o<hop> sub\nG0 X1\no<hop> endsub\n")
    prog = tmp_path / "prog"
    prog.mkdir()
    (prog / "sub").mkdir()
    (prog / "sub" / "hop.ngc").write_text("o<hop> sub\nG0 X1\no<hop> endsub\n")
    main = prog / "main.ngc"
    main.write_text(f"G21\no<{label}> call\nM2\n")
    with pytest.raises(GCodeError, match="not in this file") as info:
        list(interpret(main, dialect="linuxcnc"))
    assert info.value.line == 2


def test_a_symbolic_link_out_of_the_folder_is_not_followed(tmp_path):
    outside = tmp_path / "outside.ngc"
    outside.write_text("o<hop> sub\nG0 X1\no<hop> endsub\n")
    prog = tmp_path / "prog"
    prog.mkdir()
    os.symlink(outside, prog / "hop.ngc")
    main = prog / "main.ngc"
    main.write_text("G21\no<hop> call\nM2\n")
    with pytest.raises(GCodeError, match="not in this file"):
        list(interpret(main, dialect="linuxcnc"))


def test_a_program_that_is_not_a_file_has_only_the_subroutine_path(tmp_path):
    (tmp_path / "hop.ngc").write_text("o<hop> sub\nG0 X5\no<hop> endsub\n")
    src = Source.from_text("G21\no<hop> call\nM2\n")
    with pytest.raises(GCodeError, match="no --subroutine-path"):
        list(interpret(src, dialect="linuxcnc"))
    src = Source.from_text("G21\no<hop> call\nM2\n")
    assert xs(src, dialect="linuxcnc", settings=Settings(subroutine_path=(tmp_path,))) == [5]


def test_fanuc_m98_prefers_the_same_file_then_o_number_files(tmp_path):
    (tmp_path / "O1234.nc").write_text("%\nO1234 (EXTERNAL)\nG91 G0 X1.\nG90\nM99\n%\n")
    (tmp_path / "O01235.nc").write_text("O1235\nG0 Y2.\nM99\n")
    (tmp_path / "1236.nc").write_text("G0 Z-3.\nM99\n")
    main = tmp_path / "main.nc"
    main.write_text("%\nO1000\nG21 G90 G0 X0 Y0 Z0\nM98 P1234 L3\nM98 P1235\nM98 P1236\n"
                    "M98 P2000\nM30\nO2000 (LOCAL)\nG0 X10.\nM99\n%\n")
    ends = [tuple(round(v, 6) for v in m.end[:3])
            for m in our_moves(interpret(main, dialect="fanuc"))]
    assert ends == [(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0), (3, 2, 0), (3, 2, -3),
                    (10, 2, -3)]


def test_fanuc_g65_reads_its_macro_from_a_file_with_arguments(tmp_path):
    (tmp_path / "O9001.nc").write_text("O9001\nG0 X#24 Y#25\nM99\n")
    main = tmp_path / "main.nc"
    main.write_text("O1000\nG21 G90\nG65 P9001 X4. Y5.\nG0 X#24\nM30\n")
    moves = our_moves(interpret(main, dialect="fanuc"))
    assert moves[0].end[:2] == (4, 5)
    assert moves[1].end[0] == 0.0        # the arguments were the macro's locals


def test_fanuc_missing_program_names_the_files_tried(tmp_path):
    main = tmp_path / "main.nc"
    main.write_text("O1000\nG21\nM98 P77\nM30\n")
    with pytest.raises(GCodeError) as info:
        list(interpret(main, dialect="fanuc"))
    assert info.value.line == 3
    for name in program_file_names(77):
        assert str(tmp_path / name) in info.value.message
    assert program_file_names(77) == ["O77.nc", "O00077.nc", "77.nc"]


def test_a_subprogram_file_that_calls_itself_hits_the_depth_limit(tmp_path):
    (tmp_path / "O10.nc").write_text("O10\nG91 G0 X1.\nM98 P10\nM99\n")
    main = tmp_path / "main.nc"
    main.write_text("O1000\nG21\nM98 P10\nM30\n")
    with pytest.raises(GCodeError, match="nested deeper than 5") as info:
        list(interpret(main, dialect="fanuc", settings=Settings(call_depth_limit=5)))
    assert info.value.file == str(tmp_path / "O10.nc") and info.value.line == 3


def test_subroutine_path_option(tmp_path, capsys):
    from energy.cli import main
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "hop.ngc").write_text("o<hop> sub\nG0 X7\no<hop> endsub\n")
    prog = tmp_path / "main.ngc"
    prog.write_text("G21\no<hop> call\nM2\n")
    assert main(["motion", str(prog)]) == 2
    assert "hop.ngc" in capsys.readouterr().err
    assert main(["motion", str(prog), "--subroutine-path", str(lib)]) == 0
    assert "X7.0000" in capsys.readouterr().out
    assert main(["motion", str(prog), "--subroutine-path", str(tmp_path / "nope")]) == 2
    assert "not a folder" in capsys.readouterr().err
