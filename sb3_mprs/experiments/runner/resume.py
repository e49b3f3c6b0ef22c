"""Resuming an experiment: which of its runs are still to do (:func:`plan`), the rows of those finished
(:func:`read_experiment`), and its own files, ``<name>/results.csv`` and ``<name>/experiment.json``
(:func:`write_experiment`, :func:`collect`).
"""

from __future__ import annotations

import json
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_mprs.experiments import methods
from sb3_mprs.experiments.lock import LOCK_SUFFIX
from sb3_mprs.experiments.runner.folders import (
    PARTIAL_SUFFIX,
    RESULT_FIELDS,
    RESULTS,
    DamagedRunWarning,
    damage,
    finished_rows,
    has_marker,
    is_finished,
    odd_entry,
    run_dir,
)
from sb3_mprs.experiments.spec import ExperimentSpec, RunSpec
from sb3_mprs.experiments.storage import DamagedFileError, atomic_write_json, read_json, write_rows

EXPERIMENT_INFO = "experiment.json"
"""An experiment's summary under ``<out_dir>/<name>/``, beside its ``results.csv``: the spec, its run ids, the runs
skipped, failed and pending (:func:`write_experiment`)."""
EXPERIMENT_FILES = (RESULTS, EXPERIMENT_INFO)
"""The files an experiment writes under ``<out_dir>/<name>/`` (:func:`write_experiment`)."""


def check_experiment_files(spec: ExperimentSpec, out_dir: Path) -> None:
    """``IsADirectoryError`` naming the path when ``<out_dir>/<name>/results.csv`` or ``experiment.json`` is a
    folder: writing them is the last thing an experiment does, so such a folder would fail it only after every run.
    """
    for name in EXPERIMENT_FILES:
        path = Path(out_dir) / spec.name / name
        if path.is_dir():
            raise IsADirectoryError(
                f"{path} is a folder, where the experiment {spec.name} writes its {name} file; move or delete it "
                f"and rerun"
            )


def plan(spec: ExperimentSpec, out_dir: Path, keep_damaged: bool = False) -> tuple[list[list[RunSpec]], dict[str, str]]:
    """Phases of runs still to do (training runs, then cooperation runs), and the runs skipped with why.

    :param keep_damaged: a damaged finished run (:func:`~sb3_mprs.experiments.runner.folders.damage`) is skipped
        and left as it is (``False``: it is redone, its folder set aside)
    """
    skipped: dict[str, str] = {}
    first: dict[str, RunSpec] = {}
    second: dict[str, RunSpec] = {}
    unavailable: dict[methods.Kind, str | None] = {}
    for run in spec.runs():
        kind = run.method_info.kind
        if kind not in unavailable:
            unavailable[kind] = kind.unavailable()
        reason = unavailable[kind]
        if reason is not None:
            skipped[run.run_id] = f"{run.method}: {reason}"
            continue
        folder = run_dir(out_dir, run)
        broken = (damage(folder) if has_marker(folder) else odd_entry(folder)) if keep_damaged else None
        if broken is not None:
            is_finished(out_dir, run)  # reports it, in the one line every damaged run gets
            skipped[run.run_id] = f"{run.run_id}: damaged, kept as it is (--keep-damaged): {broken}"
            continue
        # a damaged run is said where it is set aside, when it is claimed (a pool's worker): not here as well
        if run.cooperative is not None:
            source = run.training_spec()
            retrained = not is_finished(out_dir, source, report=False)
            if retrained:
                first.setdefault(source.run_id, source)
            # its training run (re)trained first: looked at again then (a new model makes it stale, and redone)
            if retrained or not is_finished(out_dir, run, report=False):
                second.setdefault(run.run_id, run)
        elif not is_finished(out_dir, run, report=False):
            first.setdefault(run.run_id, run)
    return [list(first.values()), list(second.values())], skipped


def write_experiment(
    spec: ExperimentSpec,
    out_dir: Path,
    rows: list[dict[str, Any]],
    skipped: dict[str, str],
    failed: dict[str, str],
    pending: Sequence[str] = (),
) -> None:
    """Write ``<name>/results.csv`` (``rows``) and ``<name>/experiment.json``: the spec, its run ids, the runs
    skipped, failed and pending, and the command line."""
    folder = out_dir / spec.name
    write_rows(folder / RESULTS, rows, RESULT_FIELDS)
    atomic_write_json(
        folder / EXPERIMENT_INFO,
        {
            "spec": spec.to_dict(),
            "runs": [run.run_id for run in spec.runs()],
            "skipped": skipped,
            "failed": failed,
            "pending": list(pending),
            "command": " ".join(sys.argv),
        },
    )


def collect(spec: ExperimentSpec, out_dir: str | os.PathLike, keep_damaged: bool = False) -> list[dict[str, Any]]:
    """Rewrite ``<out_dir>/<name>/results.csv`` and ``experiment.json`` from the runs of ``spec`` finished so far.

    Trains nothing. What ``sb3-mprs reproduce --report-only`` does before its report, so the
    experiment's files describe the whole grid again after sessions that ran parts of it (a run of
    ``--methods`` / ``--seeds`` writes its subset there). Unfinished runs are listed as
    ``skipped`` (BenchMARL runs without the extra), ``failed`` (kept from the last
    ``experiment.json`` while they stay unfinished) or ``pending``.

    :param spec: the experiment
    :param out_dir: its output folder
    :return: the rows of the finished runs
    """
    out_dir = Path(out_dir).resolve()
    check_experiment_files(spec, out_dir)
    _, skipped = plan(spec, out_dir, keep_damaged)
    info = out_dir / spec.name / EXPERIMENT_INFO
    previous = experiment_notes(info)
    unfinished = [run.run_id for run in spec.runs() if not is_finished(out_dir, run)]
    failed = {k: v for k, v in previous.get("failed", {}).items() if k in unfinished and k not in skipped}
    pending = [k for k in unfinished if k not in skipped and k not in failed]
    rows = read_experiment(spec, out_dir)
    write_experiment(spec, out_dir, rows, {k: v for k, v in skipped.items() if k in unfinished}, failed, pending)
    return rows


def experiment_notes(info: Path) -> dict[str, Any]:
    """``<name>/experiment.json`` as a dict, or ``{}`` when it is missing or damaged (one warning line).

    The file is a summary that every ``reproduce`` rewrites from the run folders; a damaged one loses only the
    notes of the runs that failed last time, so it is reported and replaced, never a reason to stop.

    :raises IsADirectoryError: ``info`` is a folder (it could not be replaced either: :func:`check_experiment_files`)
    """
    if info.is_dir():
        raise IsADirectoryError(
            f"{info} is a folder, where the experiment writes its summary; move or delete it and rerun"
        )
    if not info.is_file():
        return {}
    todo = "it is rewritten from the run folders by the next reproduce"
    try:
        data = read_json(info, todo=todo)
        problem = _summary_problem(data)
        if problem is not None:
            raise DamagedFileError(info, problem, todo)
    except DamagedFileError as err:
        warnings.warn(str(err), DamagedRunWarning, stacklevel=2)
        return {}
    return data


SUMMARY_TYPES: dict[str, tuple[type, type | None]] = {
    "spec": (dict, None),
    "runs": (list, str),
    "skipped": (dict, str),
    "failed": (dict, str),
    "pending": (list, str),
}
"""What :func:`write_experiment` writes under each key of ``experiment.json`` (a container, and the type of its
items or values): an experiment summary is read back only when each key present holds that."""


def _summary_problem(data: Any) -> str | None:
    """What in parsed ``experiment.json`` is not a summary of :func:`write_experiment`, or ``None``."""
    if not isinstance(data, dict):
        kind = "null" if data is None else {str: "string", bool: "boolean"}.get(type(data), type(data).__name__)
        return f"holds a JSON {kind}, not an experiment summary object"
    for key, (container, item) in SUMMARY_TYPES.items():
        value = data.get(key, container())
        items = value.values() if isinstance(value, dict) else value
        if not isinstance(value, container) or (item is not None and not all(isinstance(v, item) for v in items)):
            what = "an object" if container is dict else "a list"
            return f"its {key!r} is {json.dumps(value)[:60]}, not {what}" + (" of strings" if item else "")
    return None


def has_runs(spec: ExperimentSpec, out_dir: str | os.PathLike) -> bool:
    """Whether ``out_dir/runs/`` holds any run of ``spec``, finished or not (its folder, its ``.partial`` folder or
    its lock): ``False`` for a mistyped ``--out-dir`` or another command's, where ``reproduce --report-only`` would
    write an empty report over the last one."""
    runs = Path(out_dir) / "runs"
    names = [run.run_id + suffix for run in spec.runs() for suffix in ("", PARTIAL_SUFFIX, LOCK_SUFFIX)]
    return runs.is_dir() and any(os.path.lexists(runs / name) for name in names)


def read_experiment(spec: ExperimentSpec, out_dir: str | os.PathLike) -> list[dict[str, Any]]:
    """Rows of the finished runs of ``spec`` under ``out_dir`` (unfinished runs are left out, and so are damaged
    ones, each reported in one :class:`~sb3_mprs.experiments.runner.folders.DamagedRunWarning` line)."""
    rows: list[dict[str, Any]] = []
    for run in spec.runs():
        run_rows = finished_rows(out_dir, run)
        if run_rows is not None:
            rows.extend(run_rows)
    return rows
