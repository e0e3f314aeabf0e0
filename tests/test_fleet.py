"""Library audits (energy.fleet, ``offcut audit FILE_OR_DIR... --fleet``).

References: the single-program ``offcut audit --json`` of each program (a library row must hold the
same figures), the per-rapid rows summed against the program's rapid energy, and the same library
audited in one process, in a two-worker local Dask cluster and on a ``dask scheduler`` +
``dask worker`` started here (identical to the last digit). Faults: a malformed program, a worker
killed mid-run, a worker that dies on every try, an interrupted run. The programs are small and the
clusters have two workers; what takes the time is starting worker processes (each imports the
solvers and the simulation kernels: a few seconds, more on a loaded machine), so the fault tests
share one cluster."""

from __future__ import annotations

import contextlib
import gc
import html
import io
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
import weakref
from pathlib import Path

import pandas as pd
import pytest

from energy.cli import main
from energy.fleet import (FleetUsageError, audit_many, discover, looks_like_gcode,
                          make_tasks, run_on_client, run_task)
from energy.fleet_tables import RAPID_COLUMNS, flatten_summary
from conftest import CORPUS
from test_audit_cli import SMALL_PROGRAM

pytest.importorskip("pyarrow")

#: Figures that are not results (time taken, cache look-ups): excluded from identity checks.
NOT_RESULTS = ("wall_s", "cpu_s", "plan_cache_hits", "plan_cache_misses", "result_cached")


def program_text(dx: float) -> str:
    """SMALL_PROGRAM with its traverses moved by ``dx`` mm: different rapid lengths."""
    return (SMALL_PROGRAM.replace("X20 Y10", f"X{20 + dx:g} Y10")
            .replace("X-10 Y-15", f"X{-10 - dx:g} Y-15"))


@pytest.fixture
def library(tmp_path, monkeypatch):
    """Three good programs (one in a sub-folder, one without a suffix), one malformed, and files
    that are not programs; the plan cache in a fresh folder."""
    monkeypatch.setenv("OFFCUT_CACHE_DIR", str(tmp_path / "cache"))
    lib = tmp_path / "lib"
    (lib / "sub").mkdir(parents=True)
    (lib / "a.ngc").write_text(program_text(0))
    (lib / "sub" / "b.nc").write_text(program_text(7))
    (lib / "sub" / "O1001").write_text("%\nO1001\n" + program_text(13) + "%\n")
    (lib / "bad.tap").write_text("G21 G90\nG0 X10 Y10 Z5\nG12.7 X3\nM2\n")
    (lib / "notes.md").write_text("G0 X1\n")
    (lib / "sub" / "README").write_text("how to run these programs\n")
    (lib / ".hidden").mkdir()
    (lib / ".hidden" / "c.nc").write_text(program_text(2))
    return lib


def results(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.drop(columns=list(NOT_RESULTS)).reset_index(drop=True)


def single_audit_json(path: Path) -> dict:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["audit", str(path), "--json"]) == 0
    return json.loads(buf.getvalue())


# ------------------------------------------------------------------------------------- discovery

def test_discover(library):
    found = discover([library])
    assert [p.relative_to(library).as_posix() for p in found] == \
        ["a.ngc", "bad.tap", "sub/O1001", "sub/b.nc"]
    assert looks_like_gcode(library / "sub" / "O1001")
    assert not looks_like_gcode(library / "sub" / "README")
    # a file is taken as named, once even when its folder is given too
    assert discover([library / "notes.md", library / "sub"]) == \
        [library / "notes.md", library / "sub" / "O1001", library / "sub" / "b.nc"]
    assert discover([library], glob="*.nc") == [library / "sub" / "b.nc"]
    assert discover([library], glob=["*.md", "O*"]) == [library / "notes.md",
                                                        library / "sub" / "O1001"]
    with pytest.raises(FileNotFoundError):
        discover([library / "nope"])


def test_a_txt_file_in_a_folder_is_a_program_only_when_it_looks_like_one(tmp_path):
    """CamBam writes its programs as ``.txt``; a shop's program folder also holds setup sheets and
    tool lists as ``.txt``, which are not programs (each was an audit that failed, and a library run
    that exited 1). Named on the command line, a file is taken as it is."""
    (tmp_path / "setup sheet.txt").write_text("clamp the plate on the left stop\n")
    (tmp_path / "engrave.TXT").write_text("( Made using CamBam )\nG21 G90\nG0 Z5\nM2\n")
    assert discover([tmp_path]) == [tmp_path / "engrave.TXT"]
    assert discover([tmp_path / "setup sheet.txt"]) == [tmp_path / "setup sheet.txt"]
    corpus_txt = CORPUS / "cambam_shapeoko_engrave_inch.txt"
    if corpus_txt.exists():
        assert looks_like_gcode(corpus_txt)


def test_usage_errors(library, capsys):
    assert main(["audit", str(library), "--jobs", "0"]) == 2
    assert "--jobs 0" in capsys.readouterr().err
    assert main(["audit", str(library), "--reports"]) == 2
    assert "--fleet" in capsys.readouterr().err
    assert main(["audit", str(library), "--report", "x.html"]) == 2
    assert "for one program" in capsys.readouterr().err
    assert main(["audit", str(library), "--glob", "*.none"]) == 2
    assert "no programs found" in capsys.readouterr().err
    assert main(["audit", str(library), "-m", "thesis-dc", "-m", "no-such-machine"]) == 2
    assert "no-such-machine" in capsys.readouterr().err
    (library / "file").write_text("x")
    assert main(["audit", str(library), "--fleet", str(library / "file")]) == 2
    assert "is a file" in capsys.readouterr().err


def test_empty_folder(tmp_path):
    with pytest.raises(FleetUsageError, match="no programs found"):
        audit_many([tmp_path])


def test_jobs_without_dask(library, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)      # as if not installed
    assert main(["audit", str(library), "--jobs", "2"]) == 2
    assert "pip install 'offcut[fleet]'" in capsys.readouterr().err


# ------------------------------------------------------------------------------ one process

@pytest.fixture
def in_process_run(library, tmp_path):
    """The library on the default machine in this process (``--jobs 1``), with its outputs."""
    out = tmp_path / "out"
    argv = ["audit", str(library), "--jobs", "1", "--fleet", str(out), "--reports"]
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        status = main(argv)
    return status, stdout.getvalue(), stderr.getvalue(), out


def test_library_rows_match_single_audits(library, in_process_run):
    status, stdout, stderr, out = in_process_run
    assert status == 1                                  # one program failed, the others written
    # the malformed program: one positioned line on stderr, an error row
    bad = [line for line in stderr.splitlines() if "bad.tap" in line]
    assert bad == [f"offcut: {library / 'bad.tap'}:3:1: unknown G code G12.7 [machine thesis-dc]"]
    frame = pd.read_parquet(out / "programs.parquet")
    csv = pd.read_csv(out / "programs.csv")
    assert list(frame["file"]) == [str(p) for p in discover([library])]
    assert list(frame["status"]) == ["ok", "error", "ok", "ok"]
    assert frame.loc[1, "error"].startswith(f"{library / 'bad.tap'}:3:1: unknown G code G12.7")
    assert math.isnan(frame.loc[1, "total_energy_j_original"])
    assert list(csv.columns) == list(frame.columns)
    for i in (0, 2, 3):
        row = frame.loc[i]
        ref = single_audit_json(Path(row["file"]))
        flat = flatten_summary(ref)
        for key, value in flat.items():
            if isinstance(value, float):
                assert row[key] == value, key                   # exact, from parquet
                assert float(csv.loc[i, key]) == value, key     # and the CSV keeps every digit
            elif key not in ("dialect_reason",):
                assert row[key] == value, key
        assert row["cycle_time_s_original"] == ref["cycle_time_s"]["original"]
        assert row["savings_pct"] == ref["savings_pct"]
        data = Path(row["file"]).read_bytes()
        assert row["bytes"] == len(data) and row["lines"] == data.count(b"\n")
        import hashlib
        assert row["sha256"] == hashlib.sha256(data).hexdigest()
    assert "Library audit: 4 programs x 1 machine = 4 audits, 3 ok, 1 failed" in stdout


def test_rapids_table(in_process_run):
    out = in_process_run[3]
    frame = pd.read_parquet(out / "programs.parquet")
    rapids = pd.read_parquet(out / "rapids.parquet")
    assert tuple(rapids.columns) == RAPID_COLUMNS
    for _, row in frame[frame["status"] == "ok"].iterrows():
        mine = rapids[rapids["program"] == row["file"]]
        assert len(mine) == row["rapids"] == 5
        assert int(mine["replanned"].sum()) == row["replanned_rapids"] == 3
        for v in ("original", "replanned"):
            assert math.isclose(mine[f"energy_{v}_j"].sum(),
                                row[f"energy_by_category_j_rapids_{v}"], rel_tol=1e-12)
        not_replanned = json.loads(row["not_replanned"])
        codes = mine.loc[~mine["replanned"], "reason_code"].value_counts().to_dict()
        assert codes == not_replanned        # the grouped reasons, when no stable code exists


def test_reports_and_page_written(in_process_run):
    out = in_process_run[3]
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["programs.parquet", "programs.csv", "rapids.parquet", "fleet.html",
                            "a.thesis-dc.html", "sub__O1001.thesis-dc.html",
                            "sub__b.thesis-dc.html"])      # no report for the failed program,
    page = (out / "fleet.html").read_text()               # no staging folder left
    for name in names:
        if name.endswith(".thesis-dc.html"):
            assert f'href="{name}"' in page


def test_second_run_solves_nothing(library, tmp_path, monkeypatch):
    """A warm plan cache: not one solver call in a new run (the in-memory caches cleared, as in a
    new process), and the same figures."""
    from planner import dc_solver, rapid
    calls = []
    for module, name in ((dc_solver, "min_steps"), (dc_solver, "solve_ot"),
                         (dc_solver, "solve_oe")):
        real = getattr(module, name)
        monkeypatch.setattr(module, name,
                            lambda *a, _r=real, _n=name, **k: calls.append(_n) or _r(*a, **k))
    rapid.clear_cache()
    first = audit_many([library], jobs=1, result_cache=False)
    cold = len(calls)
    assert cold > 0 and first["plan_cache_misses"].sum() > 0
    rapid.clear_cache()
    second = audit_many([library], jobs=1, result_cache=False)
    assert len(calls) == cold
    ok = second["status"] == "ok"
    assert (second.loc[ok, "plan_cache_misses"] == 0).all()
    assert second.loc[ok, "plan_cache_hits"].sum() > 0
    pd.testing.assert_frame_equal(results(first), results(second))
    rapid.clear_cache()


def test_parent_keeps_no_outcome(library, tmp_path):
    """Each outcome (rapid rows, report text) is dropped once written: the parent keeps rows."""
    refs = []
    frame = audit_many([library], jobs=1, fleet_dir=tmp_path / "o", reports=True,
                       progress=lambda done, total, outcome: refs.append(weakref.ref(outcome)))
    gc.collect()
    assert len(refs) == len(frame) == 4
    assert all(r() is None for r in refs)


def test_interrupted_run_leaves_no_partial_file(library, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "programs.csv").write_text("an earlier run\n")

    def interrupt(done, total, outcome):
        if done == 2:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        audit_many([library], jobs=1, fleet_dir=out, progress=interrupt)
    assert sorted(p.name for p in out.iterdir()) == ["programs.csv"]
    assert (out / "programs.csv").read_text() == "an earlier run\n"


# ------------------------------------------------------------------------------ Dask clusters

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The library audited in this process, the reference for the clusters."""
    lib = tmp_path_factory.mktemp("lib")
    for k, dx in enumerate((0, 5, 9, 14)):
        (lib / f"p{k}.ngc").write_text(program_text(dx))
    (lib / "zz_bad.ngc").write_text("G0 X1\nG1 X2 F-5\nM2\n")
    frame = audit_many([lib], jobs=1, plan_cache=tmp_path_factory.mktemp("c") / "p.sqlite")
    return lib, frame


def test_local_cluster_matches_one_process(reference, tmp_path):
    lib, ref = reference
    frame = audit_many([lib], jobs=2, plan_cache=tmp_path / "p.sqlite")
    assert list(frame["status"]) == ["ok"] * 4 + ["error"]
    pd.testing.assert_frame_equal(results(frame), results(ref))
    assert frame["wall_s"].notna().sum() == 4


@pytest.fixture(scope="module")
def client():
    """A two-worker local cluster as ``--jobs 2`` starts it, shared by the fault tests."""
    from energy.fleet import local_cluster
    with local_cluster(2) as cluster, distributed.Client(cluster) as c:
        yield c


def test_killed_worker_is_retried_and_every_program_reported_once(reference, client, tmp_path):
    lib, ref = reference
    tasks = make_tasks(discover([lib]), ["thesis-dc"], plan_cache=tmp_path / "p.sqlite")
    client.wait_for_workers(2)
    killed = []
    outcomes = []
    for outcome in run_on_client(client, tasks):
        outcomes.append(outcome)
        if not killed:          # kill a worker while it audits a program
            busy = [w for w, keys in client.processing().items() if keys]
            pids = client.run(os.getpid, workers=busy[:1])
            for pid in pids.values():
                os.kill(pid, signal.SIGKILL)
            killed.extend(pids)
    assert killed
    assert sorted(o.index for o in outcomes) == list(range(len(tasks)))
    frame = pd.DataFrame([o.row for o in sorted(outcomes, key=lambda o: o.index)])
    pd.testing.assert_frame_equal(results(frame[ref.columns]), results(ref), check_dtype=False)


def test_worker_dying_on_every_try_is_reported_failed(reference, client, tmp_path):
    """A program whose worker dies each time: given to a second worker once, then an error row;
    the other programs are not held up."""
    lib, _ = reference
    tasks = make_tasks(discover([lib]), ["thesis-dc"], plan_cache=tmp_path / "p.sqlite")

    def dies_on_p1(task):
        if task.path.endswith("p1.ngc"):
            os._exit(3)
        return run_task(task)
    client.wait_for_workers(2)
    outcomes = list(run_on_client(client, tasks, dies_on_p1))
    assert sorted(o.index for o in outcomes) == list(range(len(tasks)))
    by_path = {Path(o.row["file"]).name: o for o in outcomes}
    assert by_path["p1.ngc"].row["status"] == "error"
    assert "worker process auditing it died" in by_path["p1.ngc"].row["error"]
    assert all(by_path[f"p{k}.ngc"].ok for k in (0, 2, 3))


def _start(cmd: "list[str]", env: dict) -> subprocess.Popen:
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)


def test_dask_scheduler_and_worker_processes(reference, tmp_path):
    """``dask scheduler`` and ``dask worker`` as separate processes on 127.0.0.1, the CLI sent to
    them with --scheduler; the same rows as in one process."""
    lib, ref = reference
    env = dict(os.environ, OFFCUT_CACHE_DIR=str(tmp_path / "cache"))
    sched_file = tmp_path / "scheduler.json"
    procs = [_start([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                     "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)], env)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(_start([sys.executable, "-m", "distributed.cli.dask_worker", address,
                             "--nworkers", "2", "--nthreads", "1", "--host", "127.0.0.1",
                             "--no-dashboard", "--memory-limit", "0"], env))
        with distributed.Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        out = tmp_path / "out"
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
            status = main(["audit", str(lib), "--scheduler", address, "--fleet", str(out)])
        assert status == 1                          # the malformed program
        frame = pd.read_parquet(out / "programs.parquet")
        pd.testing.assert_frame_equal(results(frame), results(ref))
    finally:
        for p in reversed(procs):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(10)


def test_terminal_progress_and_json_lines(library, monkeypatch, capsys):
    """On a terminal: the run's bar counts programs; a failure is its own line; --json prints one
    object per audit. The process's plan cache is as it was before the run."""
    from planner import plan_cache
    plan_cache.disable()

    class Tty(io.StringIO):
        def isatty(self):
            return True
    err = Tty()
    monkeypatch.setattr(sys, "stderr", err)
    assert main(["audit", str(library), "--jobs", "1", "--json"]) == 1
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["status"] for r in rows] == ["ok", "error", "ok", "ok"]
    assert rows[1]["total_energy_j_original"] is None
    text = err.getvalue()
    assert "programs 4/4" in text and "bad.tap:3:1: unknown G code G12.7" in text
    assert not plan_cache.enabled()


def test_warnings_of_a_lathe_program_are_in_the_tables_and_the_page(tmp_path, monkeypatch):
    """A lathe program (a construct offcut does not simulate among its Haas G71/G75 cycles and
    G96) in a small library: its row names what was not simulated and its share of the lines, as its own ``audit --json`` does; the milling program's
    row has none; fleet.html shows the warning in the program's row and in full."""
    from test_audit_cli import LATHE
    monkeypatch.setenv("OFFCUT_CACHE_DIR", str(tmp_path / "cache"))
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "lathe.nc").write_text(LATHE)
    (lib / "mill.ngc").write_text(program_text(0))
    out = tmp_path / "out"
    audit_many([lib], jobs=1, fleet_dir=out)
    frame = pd.read_parquet(out / "programs.parquet")
    csv = pd.read_csv(out / "programs.csv", keep_default_na=False)
    lathe, mill = (frame[frame["file"].str.endswith(n)].iloc[0] for n in ("lathe.nc", "mill.ngc"))
    ref = single_audit_json(lib / "lathe.nc")
    codes = [r["code"] for r in ref["not_simulated"]]
    assert codes
    assert lathe["not_simulated_codes"] == " ".join(codes)
    assert lathe["not_simulated_lines_pct"] == ref["not_simulated_lines_pct"] > 0
    assert json.loads(lathe["warnings"]) == ref["warnings"]
    # what was not simulated, and that a lathe program ran on a mill (the default machine)
    assert lathe["warning_count"] == len(ref["warnings"]) == 2
    assert "lathe-yaskawa-sgmsh" in ref["warnings"][1]
    assert mill["warning_count"] == 0 and mill["not_simulated_codes"] == ""
    assert mill["not_simulated_lines_pct"] == 0.0
    assert list(csv["not_simulated_codes"]) == list(frame["not_simulated_codes"])
    page = (out / "fleet.html").read_text()
    assert 'data-key="warnings.audits" data-value="1"' in page
    assert f"not simulated: {' '.join(codes)}" in page          # in the program's row
    assert html.escape(ref["warnings"][0]) in page              # in full


def test_each_program_row_names_the_dialect_it_was_read_as_and_why(in_process_run):
    """The tables and both rankings of fleet.html give each program the dialect its own
    ``audit --json`` reports and the sign that chose it: O1001 (a program-number line) as fanuc,
    the others (no sign) as linuxcnc, the default machine's controller."""
    out = in_process_run[3]
    frame = pd.read_parquet(out / "programs.parquet")
    csv = pd.read_csv(out / "programs.csv", keep_default_na=False)
    page = (out / "fleet.html").read_text()
    tables = [re.search(rf'<table id="{t}">(.*?)</table>', page, re.S).group(1)
              for t in ("by-energy", "by-saving")]
    seen = set()
    for i in (0, 2, 3):
        path = Path(frame.loc[i, "file"])
        ref = single_audit_json(path)
        assert (frame.loc[i, "dialect"], frame.loc[i, "dialect_reason"]) == \
            (csv.loc[i, "dialect"], csv.loc[i, "dialect_reason"]) == \
            (ref["dialect"], ref["dialect_reason"])
        seen.add(ref["dialect"])
        cell = (f'<td class="dialect">{html.escape(ref["dialect"])} '
                f'<small>{html.escape(ref["dialect_reason"])}</small></td>')
        for table in tables:
            row, = [r for r in table.split("<tr>") if f">{html.escape(str(path))}</a>" in r]
            assert cell in row
    assert seen == {"fanuc", "linuxcnc"}
    assert all("<th>Dialect</th>" in t for t in tables)
