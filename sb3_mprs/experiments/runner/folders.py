"""The run folders: the layout of ``out_dir`` (see :mod:`~sb3_mprs.experiments.runner`), the paths of a run, and
the rows of the finished ones.

A run is finished exactly when ``runs/<run_id>/done.json`` (:data:`MARKER`) exists; its rows are that folder's
``results.csv`` (:data:`RESULT_FIELDS`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from sb3_mprs.experiments.lock import LOCK_SUFFIX
from sb3_mprs.experiments.metrics import ROW_TYPES
from sb3_mprs.experiments.spec import RunSpec
from sb3_mprs.experiments.storage import read_rows

RESULTS = "results.csv"
"""A run's rows (and, under ``<name>/``, an experiment's): one per evaluation point, then the final evaluation."""
FINAL = "final"
"""Column of ``results.csv`` that marks a run's final evaluation on ``final_eval_episodes`` episodes (``true``;
empty on every other row, and absent from the files of runs stored before it): the reports take that row as
the run's final point (:func:`~sb3_mprs.experiments.report.stats.final_rows`) and leave it off the learning
curves (:func:`~sb3_mprs.experiments.report.stats.curve_rows`)."""
RESULT_TYPES: dict[str, type] = {**ROW_TYPES, FINAL: bool}
"""Columns of a run's (and an experiment's) ``results.csv`` and their types: the evaluation rows'
(:data:`~sb3_mprs.experiments.metrics.ROW_TYPES`) and :data:`FINAL`."""
RESULT_FIELDS: tuple[str, ...] = tuple(RESULT_TYPES)
"""Column order of ``results.csv``."""
MARKER = "done.json"
"""The marker of a finished run, written last (run time, versions, sha256 of ``results.csv``)."""
SPEC = "spec.json"
"""A run's spec and what it resolved to (:meth:`.RunSpec.record`)."""
PARTIAL_SUFFIX = ".partial"
"""Suffix of the folder a run works in (``runs/<run_id>.partial``) until it is renamed, finished."""


def run_dir(out_dir: str | os.PathLike, spec: RunSpec) -> Path:
    """Folder of a finished run: ``out_dir/runs/<run_id>``."""
    return Path(out_dir) / "runs" / spec.run_id


def lock_path(out_dir: str | os.PathLike, spec: RunSpec) -> Path:
    """The run's lock file: ``out_dir/runs/<run_id>.lock`` (present while a runner works on it)."""
    return Path(out_dir) / "runs" / (spec.run_id + LOCK_SUFFIX)


def spec_differences(recorded: dict[str, Any], spec: RunSpec) -> list[str]:
    """The fields in which a recorded ``spec.json`` differs from ``spec``, as ``"field: old -> new"``.

    ``spec.json`` holds :meth:`.RunSpec.record`: the spec's fields and what they resolved to (the whole world,
    the shaping config, the algorithm's arguments), so a folder made under other defaults differs in
    ``resolved`` (a ``spec.json`` written before that record existed too).
    """
    new = spec.record()
    return [
        f"{key}: {recorded.get(key)!r} -> {new.get(key)!r}"
        for key in sorted(set(recorded) | set(new))
        if recorded.get(key) != new.get(key)
    ]


def check_recorded_spec(directory: str | os.PathLike, spec: RunSpec) -> None:
    """``ValueError`` if ``directory/spec.json`` exists and records another spec than ``spec``."""
    path = Path(directory) / SPEC
    if not path.is_file():
        return
    try:
        recorded = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise ValueError(f"{path} is not a readable spec ({err}); delete {Path(directory)} to redo the run") from err
    diff = spec_differences(recorded if isinstance(recorded, dict) else {}, spec)
    if diff:
        raise ValueError(
            f"{path} records another spec than this run's ({'; '.join(diff)}): the folder was made by "
            f"another version of sb3_mprs or edited; delete {Path(directory)} to redo the run"
        )


def is_finished(out_dir: str | os.PathLike, spec: RunSpec) -> bool:
    """Whether the run's marker exists (the run completed and its results are whole)."""
    return (run_dir(out_dir, spec) / MARKER).is_file()


def load_rows(out_dir: str | os.PathLike, spec: RunSpec) -> list[dict[str, Any]]:
    """Rows of a finished run (``FileNotFoundError`` naming the run if it has not finished)."""
    if not is_finished(out_dir, spec):
        raise FileNotFoundError(f"run {spec.run_id} has not finished under {Path(out_dir) / 'runs'}")
    return read_results(run_dir(out_dir, spec) / RESULTS)


def read_results(path: str | os.PathLike) -> list[dict[str, Any]]:
    """The rows of a ``results.csv`` (:data:`RESULT_TYPES`); a file written before :data:`FINAL` gets it empty."""
    return [{**row, FINAL: row.get(FINAL)} for row in read_rows(path, RESULT_TYPES)]
