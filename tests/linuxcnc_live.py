"""The live LinuxCNC runs of ``test_controller_linuxcnc.py``, started in the background.

LinuxCNC's simulator runs in real time: the 13 programs take ~3.5 minutes of wall time, almost all
of it waiting for the clock (its processes used 17 s of CPU in all). ``conftest`` starts them as
soon as the session's tests are collected, in a thread that runs them one after the other (one
simulator per machine: the harness takes ``/tmp/linuxcnc.lock``), and moves that file's tests to
the end of the session, so that the wait overlaps the other tests. Each finished run leaves
``NAME.status.json`` beside the harness's ``NAME.tsv``; the tests' fixture (:func:`results`) waits
for those files, so it works the same in the process that runs the simulator and in a
pytest-xdist worker (the runs then belong to the controller process, which starts them when the
first worker has collected). Nothing is kept across sessions: every session asks LinuxCNC again.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from pathlib import Path

from gcode.atomic_file import write_text_atomic

HERE = Path(__file__).resolve().parent
PROGRAMS = HERE / "linuxcnc_programs"
HARNESS = HERE.parent / ".." / "shared" / "tools" / "linuxcnc-tp" / "run_program.sh"
MODULE = "test_controller_linuxcnc.py"      # the tests that use the runs
RUN_TIMEOUT_S = 300                         # wall seconds for one program (its LCNC_TIMEOUT: 120)
LOCKED = 75                                 # run_program.sh: another LinuxCNC is running
WORKER_KEY = "offcut_linuxcnc_runs"         # the runs' folder, in an xdist worker's workerinput


def available() -> bool:
    return HARNESS.exists() and (shutil.which("milltask") is not None
                                 or Path("/usr/bin/linuxcnc").exists())


def names_of(nodeids: "list[str]") -> "list[str]":
    """The programs the selected tests (node ids) compare with, in their order (every test of the
    file is parametrised by its program; one that is not would need them all)."""
    names = []
    for nodeid in nodeids:
        path, _, test = nodeid.partition("::")
        if Path(path).name != MODULE:
            continue
        if "[" not in test:
            return sorted(p.stem for p in PROGRAMS.glob("*.ngc"))
        name = test[test.index("[") + 1:-1]
        if name not in names:
            names.append(name)
    return names


class Runs:
    """The programs ``names`` run through the harness into ``out`` by a background thread, in
    order; it stops at the first failure (the tests fail or skip on it) or at :meth:`stop`."""

    def __init__(self, names: "list[str]", out: Path):
        self.out = out
        self._proc: "subprocess.Popen | None" = None
        self._stopping = threading.Event()
        _write_json(out / "names.json", list(names))
        self._thread = threading.Thread(target=self._run_all, args=(list(names),),
                                        name="linuxcnc-runs", daemon=True)
        self._thread.start()

    def _run_all(self, names):
        env = dict(os.environ, LCNC_MDI="G64", LCNC_TIMEOUT="120")
        for name in names:
            if self._stopping.is_set():
                return
            try:
                self._proc = subprocess.Popen(
                    [str(HARNESS), str(PROGRAMS / f"{name}.ngc"), str(self.out / f"{name}.tsv")],
                    env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
                try:
                    _, stderr = self._proc.communicate(timeout=RUN_TIMEOUT_S)
                    rc = self._proc.returncode
                except subprocess.TimeoutExpired:
                    self._proc.send_signal(signal.SIGTERM)  # the harness stops its own LinuxCNC
                    _, stderr = self._proc.communicate()
                    rc = "timeout"
            except OSError as exc:
                rc, stderr = "not started", str(exc)
            _write_json(self.out / f"{name}.status.json", {"rc": rc, "stderr": stderr or ""})
            if rc != 0:
                return

    def stop(self) -> None:
        """Start no further program and stop the one running (the harness's own cleanup ends its
        LinuxCNC and frees the lock)."""
        self._stopping.set()
        proc = self._proc
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        self._thread.join(timeout=60)


def _write_json(path: Path, value) -> None:
    write_text_atomic(path, json.dumps(value))     # a reader sees the whole file or none


_folder: "Path | None" = None       # this session's runs (this process's, or the controller's)
_runs: "Runs | None" = None         # the runs this process started
_owned = False                      # whether this process made _folder (and removes it)
_worker = False                     # an xdist worker: waits for the controller's runs


def folder() -> Path:
    """The session's folder for the runs (made on first use, unless a worker was handed one)."""
    global _folder, _owned
    if _folder is None:
        _folder, _owned = Path(tempfile.mkdtemp(prefix="offcut-linuxcnc-")), True
    return _folder


def use_folder(path: str) -> None:
    """An xdist worker: the runs are the controller's, in ``path``."""
    global _folder, _worker
    _folder, _worker = Path(path), True


def start(names: "list[str]") -> None:
    """Start the runs of ``names`` (once a session; nothing without LinuxCNC or names)."""
    global _runs
    if _runs is None and names and available():
        _runs = Runs(names, folder())


def results(all_names: "list[str]", poll_s: float = 0.5) -> "tuple[dict, tuple | None]":
    """``({name: (summary dict, tsv path)}, failure)`` of the session's runs once they are all
    finished (started now, all of ``all_names``, when the session did not start them); failure is
    ``(name, exit status, stderr)`` of the run that failed, or None."""
    if not _worker and (_folder is None or not (_folder / "names.json").exists()):
        start(all_names)
    out = folder()
    deadline = time.monotonic() + RUN_TIMEOUT_S * (len(all_names) + 1)
    while not (out / "names.json").exists():
        assert time.monotonic() < deadline, f"the LinuxCNC runs never started ({out})"
        time.sleep(poll_s)
    names = json.loads((out / "names.json").read_text())
    done = {}
    for name in names:
        status = out / f"{name}.status.json"
        while not status.exists():
            assert time.monotonic() < deadline, f"the LinuxCNC run of {name} did not finish"
            time.sleep(poll_s)
        st = json.loads(status.read_text())
        if st["rc"] != 0:
            return done, (name, st["rc"], st["stderr"])
        tsv = out / f"{name}.tsv"
        done[name] = (json.loads(Path(str(tsv) + ".summary.json").read_text()), tsv)
    return done, None


def finish() -> None:
    """At the session's end: stop this process's runs, remove the folder it made."""
    global _runs, _folder, _owned
    if _runs is not None:
        _runs.stop()
        _runs = None
    if _owned and _folder is not None:
        shutil.rmtree(_folder, ignore_errors=True)
    _folder, _owned = None, False
