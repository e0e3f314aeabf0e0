"""Audit a shop's program library: every program on every machine, in parallel.

``audit_many(paths, machines)`` finds the programs (:func:`discover`), makes one task per program
and machine and runs :func:`run_task` on each — in this process (``jobs=1``), in a local Dask
cluster of ``jobs`` worker processes, or on a running Dask cluster (``client=`` a
``distributed.Client``, ``scheduler="tcp://host:port"``) — and returns the programs table: one row
per program × machine (see ``energy.fleet_tables.BASE_COLUMNS`` and the flattened ``audit --json``
summary figures).

Why Dask's distributed engine for local jobs as well, not ``concurrent.futures``: one engine and one
code path for a laptop and a cluster, and its fault handling is the one wanted here — when a worker
process dies, its nanny starts a new one and the scheduler gives the lost task to a worker again,
up to ``distributed.scheduler.allowed-failures`` times (1 for the clusters this module starts),
then fails it with ``KilledWorker``, which becomes that program's error row. A
``ProcessPoolExecutor`` whose worker dies breaks as a whole (every pending future fails), and
retrying would be a task queue of our own.

As many tasks are sent to the cluster as it has worker threads (:func:`run_on_client`). Each task
returns only its summary row, its rapids' rows and (with ``reports``) its HTML report;
the parent streams the rapids and reports to disk as they arrive (``energy.fleet_tables``), so it
holds summaries only. Workers share the on-disk plan cache (``planner.plan_cache``) and the result
cache (``energy.fleet_cache``: a program audited before, unchanged, is not audited again). Results do not
depend on the number of workers or the order tasks run in: each DC axis move is solved for its
cache key alone by deterministic solvers (PMSM NLPs warm-start from earlier solutions, so their
last digits may depend on the order).

The workers of a remote cluster must see the program files at the same paths (a shared folder).
"""

from __future__ import annotations

import fnmatch
import hashlib
import itertools
import os
import re
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator, Sequence

import pandas as pd

from energy.fleet_errors import FleetUsageError  # noqa: F401  (raised here, caught by the CLI)

#: Suffixes searched in folders (case-insensitive); files without a suffix, and ``SNIFFED_SUFFIXES``
#: (CamBam writes ``.txt``, but so does every setup sheet and tool list beside the programs), are
#: taken when they look like G-code (:func:`looks_like_gcode`).
PROGRAM_SUFFIXES = (".nc", ".ngc", ".tap", ".gcode", ".cnc", ".txt")
SNIFFED_SUFFIXES = ("", ".txt")
SNIFF_BYTES = 4096
_GCODE_LINE = re.compile(rb"^\s*(?:%|[oO]\d+|(?:[nN]\d+\s*)?[gGmM]\d)", re.MULTILINE)
#: How many times a task whose worker died is given to a worker again (clusters started here).
ALLOWED_FAILURES = 1



# ------------------------------------------------------------------------------------- discovery

def looks_like_gcode(path: Path) -> bool:
    """Text (no NUL byte in its first 4 KB) with a line that starts like G-code: ``%``, ``O123``,
    ``N10 G0``, ``G1``, ``M3``."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(SNIFF_BYTES)
    except OSError:
        return False
    return b"\0" not in head and _GCODE_LINE.search(head) is not None


def _is_program(path: Path, patterns: "Sequence[str] | None") -> bool:
    if patterns:
        return any(fnmatch.fnmatch(path.name, p) for p in patterns)
    suffix = path.suffix.lower()
    if suffix in SNIFFED_SUFFIXES:
        return looks_like_gcode(path)
    return suffix in PROGRAM_SUFFIXES


def discover(paths: Iterable["str | os.PathLike"], glob: "str | Sequence[str] | None" = None
             ) -> "list[Path]":
    """The programs named by ``paths``: a file is taken as it is; a folder is searched
    recursively for ``PROGRAM_SUFFIXES`` (``.txt`` and suffix-less files when they look like
    G-code), or for the names matching
    ``glob`` (``"*.nc"``, or several patterns). In the order given, folders sorted; each file once.
    Raises FileNotFoundError for a path that does not exist."""
    patterns = [glob] if isinstance(glob, str) else list(glob or [])
    found: "list[Path]" = []
    seen: "set[Path]" = set()
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            raise FileNotFoundError(2, "no such file or folder", str(path))
        if path.is_dir():
            candidates = sorted((p for p in path.rglob("*")
                                 if p.is_file() and not any(part.startswith(".") for part in
                                                            p.relative_to(path).parts)),
                                key=lambda p: p.relative_to(path).parts)
            candidates = [p for p in candidates if _is_program(p, patterns)]
        else:
            candidates = [path]
        for p in candidates:
            real = p.resolve()
            if real not in seen:
                seen.add(real)
                found.append(p)
    return found


# ------------------------------------------------------------------------------------------ tasks

@dataclass(frozen=True)
class AuditTask:
    """One program on one machine. ``machine`` is a loaded ``planner.Machine`` (the workers need no
    machine file); ``plan_cache`` the store's path (None: no on-disk plan cache)."""
    index: int
    path: str
    machine: object
    dialect: str = "auto"
    replan_options: object = None
    report: bool = False
    plan_cache: "str | None" = None
    size_bytes: int = 0               # the file's size: the largest programs are sent first
    settings: object = None           # gcode.Settings (tool table, block bound, subprogram path)
    result_cache: "str | None" = None  # the result store's path (None: audit every time)


@dataclass
class AuditOutcome:
    """What a task hands back: its programs-table row, the columns of its rapids' rows, and its
    HTML report when asked for."""
    index: int
    row: dict
    rapids: "dict[str, Sequence]" = field(default_factory=dict)      # lists, numpy arrays
    report_html: "str | None" = None

    @property
    def ok(self) -> bool:
        return self.row.get("status") == "ok"


def file_facts(path: str) -> dict:
    """``lines``, ``bytes`` and ``sha256`` of a file, in one streaming pass."""
    h = hashlib.sha256()
    n_bytes = n_lines = 0
    last = b"\n"
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
            n_bytes += len(chunk)
            n_lines += chunk.count(b"\n")
            last = chunk[-1:]
    if last != b"\n":
        n_lines += 1                     # a last line without its line end
    return {"lines": n_lines, "bytes": n_bytes, "sha256": h.hexdigest()}


def failed_outcome(task: AuditTask, message: str, facts: "dict | None" = None) -> AuditOutcome:
    from energy.fleet_tables import base_row
    return AuditOutcome(task.index, base_row(task, "error", message, facts or {}))


def _heap_for_large_arrays() -> None:
    """In a Dask worker, undo the ``MALLOC_TRIM_THRESHOLD_`` its nanny sets (64 KiB, so workers
    give memory back): a fixed trim threshold also fixes glibc's mmap threshold at 128 KiB, so
    every simulation batch's arrays are mapped and unmapped afresh, page faults and all — the
    audit runs ~2.5x slower. Large fixed thresholds keep such arrays on the heap."""
    global _heap_fixed
    if (_heap_fixed or not os.environ.get("MALLOC_TRIM_THRESHOLD_")
            or not sys.platform.startswith("linux") or not _in_dask_worker()):
        return
    _heap_fixed = True
    try:
        import ctypes
        libc = ctypes.CDLL(None)
        libc.mallopt(-3, 32 << 20)       # M_MMAP_THRESHOLD: its largest value, 32 MiB
        libc.mallopt(-1, 64 << 20)       # M_TRIM_THRESHOLD
    except (OSError, AttributeError):    # not glibc
        pass


_heap_fixed = False


def _in_dask_worker() -> bool:
    if "distributed" not in sys.modules:
        return False
    try:
        sys.modules["distributed"].get_worker()
    except ValueError:
        return False
    return True


def run_task(task: AuditTask) -> AuditOutcome:
    """Audit one program on one machine (in a worker). A user's mistake or an internal failure
    becomes an error row with its message; only the process dying loses the task."""
    from energy import fleet_cache
    from energy.fleet_tables import base_row
    from planner import conventional, plan_cache

    # a fresh conventional-profile cache per program: its entries are a function of their key
    # (planner.conventional), so this only frees the previous program's profiles
    conventional.clear_cache()
    _heap_for_large_arrays()
    if task.plan_cache:
        plan_cache.enable(task.plan_cache)
    else:
        plan_cache.disable()
    before = plan_cache.stats()
    t0, cpu0 = time.perf_counter(), time.process_time()
    try:
        facts = file_facts(task.path)
    except OSError as exc:
        return failed_outcome(task, f"{task.path}: {exc.strerror or exc}")
    cached = fleet_cache.lookup(task, facts)
    if cached is not None:
        figures, rapids, html = cached
        row = base_row(task, "ok", "", facts)
        row.update(figures)
        row.update(plan_cache_hits=0, plan_cache_misses=0, result_cached=True)
    else:
        from gcode.subprogram_files import recording
        with recording() as looked_for:
            outcome = _audit(task, facts)
        if not outcome.ok:
            return outcome
        row, rapids, html = outcome.row, outcome.rapids, outcome.report_html
        fleet_cache.store(task, row, rapids, html, looked_for)
        after = plan_cache.stats()
        row["plan_cache_hits"] = after["hits"] - before["hits"]
        row["plan_cache_misses"] = after["misses"] - before["misses"]
        row["result_cached"] = False
    row["wall_s"] = time.perf_counter() - t0
    row["cpu_s"] = time.process_time() - cpu0
    return AuditOutcome(task.index, row, rapids, html)


def _audit(task: AuditTask, facts: dict) -> AuditOutcome:
    """The audit itself: its row (base and figures), rapids and report, or an error row."""
    from energy.fleet_tables import base_row, flatten_summary, rapid_columns, warning_columns
    from energy.pipeline import audit
    from gcode.errors import GCodeError
    from planner.errors import MachineError
    try:
        result = audit(task.path, task.machine, dialect=task.dialect,
                       replan_options=task.replan_options, keep_top=10 if task.report else 0,
                       settings=task.settings, axis_accounts=False)
        html = None
        if task.report:
            from energy.report_html import render_report
            html = render_report(result)
    except (GCodeError, MachineError) as exc:
        return failed_outcome(task, str(exc), facts)
    except OSError as exc:
        return failed_outcome(task, f"{exc.filename or task.path}: {exc.strerror or exc}", facts)
    except Exception as exc:              # an internal failure: reported, the others go on
        return failed_outcome(task, f"{task.path}: internal error: {type(exc).__name__}: {exc}",
                              facts)
    row = base_row(task, "ok", "", facts)
    row.update(flatten_summary(result.summary))
    row.update(warning_columns(result.summary))
    return AuditOutcome(task.index, row, rapid_columns(task, result.segments), html)


# ---------------------------------------------------------------------------------------- engines

def _require_distributed(what: str):
    try:
        import distributed
    except ImportError:
        raise FleetUsageError(f"{what} needs Dask's distributed package: "
                              f"pip install 'offcut[fleet]'") from None
    return distributed


def have_distributed() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def default_jobs(n_tasks: int) -> int:
    """One worker per core when there is more than one task and Dask is installed, else 1."""
    if n_tasks <= 1 or not have_distributed():
        return 1
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    return max(1, min(cores, n_tasks))


def local_cluster(jobs: int):
    """A Dask cluster of ``jobs`` single-threaded worker processes on this computer (loopback
    only, no dashboard), whose scheduler retries a task whose worker died ``ALLOWED_FAILURES``
    time(s)."""
    distributed = _require_distributed(f"--jobs {jobs}")
    import dask
    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES,
                          "distributed.scheduler.worker-saturation": 1.0,
                          # the statistical profiler samples the task's stack every 10 ms and
                          # takes the GIL from it: it slows the pure-Python interpreter down
                          "distributed.worker.profile.enabled": False}):
        return distributed.LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                        host="127.0.0.1", dashboard_address=None,
                                        memory_limit=0, silence_logs=40)


def run_in_process(tasks: Sequence[AuditTask]) -> Iterator[AuditOutcome]:
    """The tasks one after the other in this process, which keeps the plan cache it had."""
    from planner import plan_cache
    with plan_cache.kept():
        for task in tasks:
            yield run_task(task)


def run_on_client(client, tasks: Sequence[AuditTask], function: Callable = run_task
                  ) -> Iterator[AuditOutcome]:
    """The tasks on a Dask cluster (``function`` of each, :func:`run_task`), outcomes in the order
    they finish; a task the cluster gave up on (its workers died) becomes an error row.

    As many tasks are in the cluster as it has worker threads, the next one (largest program
    first) sent as one finishes:
    a worker then holds only the program it audits, so a worker that dies takes no other program's
    attempt with it (and the scheduler holds no more than that)."""
    from distributed import as_completed
    token = uuid.uuid4().hex[:8]
    # longest first (program size as the guess): the last audits to start are short ones, so the
    # workers finish close together
    waiting = iter(sorted(tasks, key=lambda t: (-t.size_bytes, t.index)))
    task_of: "dict[str, AuditTask]" = {}
    queue = as_completed()

    def send(n: int) -> None:
        for task in itertools.islice(waiting, max(n, 0)):
            fut = client.submit(function, task, pure=False, key=f"offcut-audit-{token}-{task.index}")
            task_of[fut.key] = task
            queue.add(fut)

    send(_slots(client))
    for fut in queue:
        task = task_of.pop(fut.key)
        try:
            outcome = fut.result()
        except Exception as exc:          # KilledWorker, a lost scheduler connection, ...
            outcome = failed_outcome(task, _cluster_failure(task, exc))
        fut.release()                 # the cluster forgets the result: the parent has it
        del fut
        send(_slots(client) - len(task_of))
        yield outcome


def _slots(client) -> int:
    """Worker threads of the cluster now (at least 1: tasks wait for a worker to join)."""
    return max(1, sum(client.nthreads().values()))


def _cluster_failure(task: AuditTask, exc: BaseException) -> str:
    name = type(exc).__name__
    if name == "KilledWorker":
        return (f"{task.path}: the worker process auditing it died each time it was tried "
                f"({name}); the program may need more memory than a worker has")
    return f"{task.path}: the cluster could not run it ({name}: {exc})"


def execute(tasks: Sequence[AuditTask], *, jobs: "int | None" = None, client=None,
            scheduler: "str | None" = None) -> Iterator[AuditOutcome]:
    """Run the tasks and yield their outcomes as they finish: on ``client`` (a
    ``distributed.Client``), on the cluster at ``scheduler``, in ``jobs`` local worker processes,
    or in this process (``jobs=1``)."""
    if client is not None:
        yield from run_on_client(client, tasks)
        return
    if scheduler is not None:
        distributed = _require_distributed("--scheduler")
        with distributed.Client(scheduler, timeout=30) as remote:
            yield from run_on_client(remote, tasks)
        return
    jobs = default_jobs(len(tasks)) if jobs is None else int(jobs)
    if jobs < 1:
        raise FleetUsageError(f"--jobs {jobs}: must be at least 1")
    if jobs == 1:
        yield from run_in_process(tasks)
        return
    distributed = _require_distributed(f"--jobs {jobs}")
    with local_cluster(min(jobs, max(1, len(tasks)))) as cluster, \
            distributed.Client(cluster) as local:
        yield from run_on_client(local, tasks)


# ------------------------------------------------------------------------------------------- API

Progress = Callable[[int, int, AuditOutcome], None]


def make_tasks(programs: Sequence[Path], machines: Sequence, *, dialect: str = "auto",
               replan_options=None, reports: bool = False,
               plan_cache: "str | os.PathLike | bool | None" = True,
               settings=None, result_cache: "str | os.PathLike | bool | None" = None
               ) -> "list[AuditTask]":
    """One task per program × machine (programs outer). ``machines``: ``Machine`` objects, preset
    names or TOML paths (loaded here, so a bad machine file is one error, before any work);
    ``plan_cache``: True (the default store), a path, or False/None (off); ``result_cache``
    (``energy.fleet_cache``): None (beside the plan store, off when it is off), True (beside the
    default plan store), a path, or False (off)."""
    from energy import fleet_cache
    from planner import load_machine
    from planner.machine import Machine
    from planner import plan_cache as store
    loaded = [m if isinstance(m, Machine) else load_machine(m) for m in machines]
    cache = None
    if plan_cache is True:
        cache = str(store.default_path())
    elif plan_cache:
        cache = str(plan_cache)
    if result_cache is None:
        results = fleet_cache.beside(cache) if cache else None
    elif result_cache is True:
        results = fleet_cache.beside(store.default_path())
    else:
        results = str(result_cache) if result_cache else None
    sizes = {p: _size(p) for p in programs}
    return [AuditTask(i, str(path), machine, dialect, replan_options, reports, cache, sizes[path],
                      settings, results)
            for i, (path, machine) in enumerate((p, m) for p in programs for m in loaded)]


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return 0


def audit_many(paths: Iterable["str | os.PathLike"], machines: "Sequence | None" = None, *,
               jobs: "int | None" = None, client=None, scheduler: "str | None" = None,
               glob: "str | Sequence[str] | None" = None, dialect: str = "auto",
               replan_options=None, fleet_dir: "str | os.PathLike | None" = None,
               reports: bool = False, plan_cache: "str | os.PathLike | bool | None" = True,
               progress: "Progress | None" = None, settings=None,
               result_cache: "str | os.PathLike | bool | None" = None) -> pd.DataFrame:
    """Audit every program under ``paths`` on every machine of ``machines`` (default: the package's
    default machine) and return the programs table (one row per program × machine, in program then
    machine order). ``fleet_dir``: also write the fleet outputs there (``energy.fleet_tables``),
    ``reports``: with a per-program HTML report each. ``progress(done, total, outcome)`` is called
    as each task finishes. ``plan_cache`` / ``result_cache``: see :func:`make_tasks` (a program
    whose results are in the result cache is not audited again). Raises FleetUsageError / FileNotFoundError / MachineError for a bad
    request; a program that fails is an error row, not an exception."""
    from energy.fleet_tables import FleetWriter, programs_frame
    from planner import DEFAULT_MACHINE

    programs = discover(paths, glob)
    if not programs:
        raise FleetUsageError("no programs found" + (f" matching {glob!r}" if glob else ""))
    if reports and fleet_dir is None:
        raise FleetUsageError("per-program reports are written beside the fleet report: "
                              "give a fleet folder (--fleet OUT_DIR)")
    tasks = make_tasks(programs, list(machines or [DEFAULT_MACHINE]), dialect=dialect,
                       replan_options=replan_options, reports=reports, plan_cache=plan_cache,
                       settings=settings, result_cache=result_cache)
    writer = FleetWriter(fleet_dir, tasks) if fleet_dir is not None else None
    rows: "dict[int, dict]" = {}
    t0 = time.perf_counter()
    try:
        for outcome in execute(tasks, jobs=jobs, client=client, scheduler=scheduler):
            if outcome.index in rows:
                continue                  # a task is reported once, whatever the cluster did
            rows[outcome.index] = outcome.row
            if writer is not None:
                writer.add(outcome)
            if progress is not None:
                progress(len(rows), len(tasks), outcome)
        for task in tasks:                # never lost silently
            if task.index not in rows:
                rows[task.index] = failed_outcome(task, f"{task.path}: no result came back").row
        frame = programs_frame([rows[t.index] for t in tasks])
        if writer is not None:
            writer.finish(frame, wall_s=time.perf_counter() - t0)
    finally:
        if writer is not None:
            writer.close()
    return frame
