"""Shared test fixtures: the real-program corpus (read-only, beside the repository) and samples."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "samples"
CORPUS = ROOT.parent / "shared" / "corpus"

#: G1s at F3000 that ``--fast-feed 2000`` runs as rapids: the XY ones are replanned (more axis
#: energy, far less time), the Z ones single-axis; the spindle turns throughout.
FAST_FEEDS = """G21 G90 G17
G0 Z10
M3 S1000
G1 X40 Y30 F3000
G1 Z-1 F200
G1 X60 F300
G1 Z10 F3000
G1 X0 Y0 F3000
M5
M2
"""


def corpus_manifest() -> list[dict]:
    """Rows of the corpus manifest (empty when the corpus is absent: a user's fresh clone)."""
    path = CORPUS / "manifest.tsv"
    if not path.exists():
        return []
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh, delimiter="\t"))


def corpus_files() -> list[Path]:
    return [CORPUS / row["file"] for row in corpus_manifest()]


@pytest.fixture
def corpus() -> Path:
    if not (CORPUS / "manifest.tsv").exists():
        pytest.skip("the shared corpus (../shared/corpus) is not present")
    return CORPUS


def needs_rs274():
    return pytest.mark.skipif(shutil.which("rs274") is None, reason="LinuxCNC rs274 not installed")


# Property tests: random in a developer's runs (to find new cases), fixed in CI (a red CI must be
# reproducible, and a run must not depend on luck). CI=true is set by the CI runner.
import os  # noqa: E402

from hypothesis import settings as _hsettings  # noqa: E402

_hsettings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    _hsettings.load_profile("ci")


# The live LinuxCNC runs (tests/linuxcnc_live.py): started as soon as the tests are collected, and
# their tests moved to the end, so that the ~3.5 minutes the simulator waits for the clock overlap
# the other tests instead of adding to them. Under pytest-xdist the controller process runs them
# (it starts them when the first worker has collected) and the workers wait for their files.
import linuxcnc_live  # noqa: E402


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(items):
    # (a stable sort: the order within each part is kept)
    items.sort(key=lambda item: item.path.name == linuxcnc_live.MODULE)


def pytest_configure(config):
    if hasattr(config, "workerinput"):
        linuxcnc_live.use_folder(config.workerinput[linuxcnc_live.WORKER_KEY])


def pytest_collection_finish(session):
    if not hasattr(session.config, "workerinput") and not session.config.option.collectonly:
        linuxcnc_live.start(linuxcnc_live.names_of([item.nodeid for item in session.items]))


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node):                    # xdist controller: a worker is starting
    node.workerinput[linuxcnc_live.WORKER_KEY] = str(linuxcnc_live.folder())


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_node_collection_finished(node, ids):   # xdist controller
    if not node.config.option.collectonly:
        linuxcnc_live.start(linuxcnc_live.names_of(ids))


def pytest_sessionfinish(session):
    if not hasattr(session.config, "workerinput"):
        linuxcnc_live.finish()
