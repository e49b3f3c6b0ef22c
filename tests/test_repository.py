"""The repository stays light: the recorded results that git tracks are small files, and not many megabytes in all.

A fresh clone carries every tracked file of ``results/`` and ``docs/results/``; what a report needs
(each run's ``results.csv``, ``spec.json``, ``done.json``, ``trajectory.json``, the experiments' rows,
the reports and their figures) is small, and what is large is regenerated or stays on disk
(models, checkpoints, SB3's training logs: ``.gitignore``).  Skipped outside a git checkout.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TRACKED = ("results", "docs/results")

FILE_LIMIT = 1_000_000
"""Bytes a tracked results file may have.  The largest now is an experiment's ``results.csv``, which
holds the rows of all its runs (872 KB: ``results/calibrated_5m/fig12``, 60 runs); the reports' figures
are 256-colour PNGs under 200 KB (:data:`sb3_mprs.experiments.report.figures.PNG_COLOURS`).  A model, a
checkpoint, a TensorBoard events file or a folder's logs is larger: it belongs on disk, not in git."""
TOTAL_LIMIT = 15_000_000
"""Bytes all tracked results files may have together (11.3 MB when this test was written: 6.3 MB of
rows and run records under ``results/``, 5.0 MB of reports and figures under ``docs/results/``; 9.7 MB
once the reports' figures became palette PNGs, 7.8 MB of RGBA PNGs becoming 2.7 MB).  SB3's training
logs of those runs would add 49 MB plain, 19 MB gzip-compressed: they are not tracked
(:mod:`sb3_mprs.experiments.progress_log`)."""


def _tracked_sizes() -> dict[str, int]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    out = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files", "-z", "--", *TRACKED], capture_output=True, check=True
    ).stdout
    names = [name for name in out.decode().split("\0") if name]
    return {name: (ROOT / name).stat().st_size for name in names if (ROOT / name).is_file()}


def test_no_tracked_results_file_is_large():
    sizes = _tracked_sizes()
    assert sizes, "git tracks no results file"
    large = {name: size for name, size in sizes.items() if size > FILE_LIMIT}
    assert not large, f"tracked files over {FILE_LIMIT:,} bytes (keep them on disk, untracked): {large}"


def test_tracked_results_stay_under_the_total():
    sizes = _tracked_sizes()
    total = sum(sizes.values())
    biggest = sorted(sizes.items(), key=lambda item: -item[1])[:5]
    assert total <= TOTAL_LIMIT, f"tracked results hold {total:,} bytes (limit {TOTAL_LIMIT:,}); largest: {biggest}"
