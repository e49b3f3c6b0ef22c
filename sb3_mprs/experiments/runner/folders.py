"""The run folders: the layout of ``out_dir`` (see :mod:`~sb3_mprs.experiments.runner`), the paths of a run, and
the rows of the finished ones.

A run is finished exactly when ``runs/<run_id>/done.json`` (:data:`MARKER`) exists and the files it records
(:data:`CHECKED`: the row count and sha256 of ``results.csv``, the sha256 of ``spec.json`` and ``trajectory.json``)
match the folder (:func:`damage`); its rows are that folder's ``results.csv`` (:data:`RESULT_FIELDS`).  A folder
whose marker exists but whose files do not match is *damaged*: reported in one line (:class:`DamagedRunWarning`)
and taken as not finished, so ``reproduce`` redoes it (keeping the damaged folder aside, :func:`set_aside`) and
no table reads its rows.
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any

from sb3_mprs.experiments.lock import LOCK_SUFFIX
from sb3_mprs.experiments.metrics import CURVE_METRICS, ROW_TYPES
from sb3_mprs.experiments.spec import RESOLVED, RunSpec
from sb3_mprs.experiments.spec.differences import first_differences, spec_differences
from sb3_mprs.experiments.storage import DamagedFileError, is_run_time, read_rows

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
DAMAGED_SUFFIX = ".damaged-"
"""A damaged finished run is moved to ``runs/<run_id>.damaged-<UTC time>`` before it is redone (:func:`set_aside`)."""
TRAJECTORY = "trajectory.json"
"""A run's recorded evaluation episode (:mod:`~sb3_mprs.experiments.trajectory`)."""
MODEL_ZIP = "model.zip"
"""A learned run's model (:data:`~sb3_mprs.experiments.methods.MODEL`): not in git, checked only when present."""
CHECKED: dict[str, str] = {
    RESULTS: "results_sha256",
    SPEC: "spec_sha256",
    TRAJECTORY: "trajectory_sha256",
    MODEL_ZIP: "model_sha256",
}
"""The files of a run whose sha256 ``done.json`` records (file -> key; with ``n_rows``, the rows of
``results.csv``).  A ``done.json`` written before a key existed is checked on the keys it has; ``model.zip``
(:data:`OPTIONAL`) only when the folder has it: models are left out of git, a clone's run folders have none."""
OPTIONAL = frozenset({MODEL_ZIP})
"""Files of :data:`CHECKED` whose absence is no damage (a cooperation run that needs the model says so)."""
TRAINING_RUN = "training_run_id"
TRAINING_MODEL = "training_model_sha256"
"""What a cooperation run's ``done.json`` records of the model it evaluated: its training run's id
(:data:`TRAINING_RUN`) and the sha256 of that run's ``model.zip``.  Where the training run's ``model.zip`` is present
and differs (retrained since), the cooperation run is damaged: its rows are of another model.  A ``done.json``
written before these keys is checked on the others."""


def training_model(out_dir: str | os.PathLike, spec: RunSpec) -> dict[str, str]:
    """What a cooperation run's ``done.json`` records of its training run's model (:data:`TRAINING_MODEL`), ``{}``
    for another run or when the model is not there."""
    if spec.cooperative is None:
        return {}
    source = spec.training_spec()
    model = run_dir(out_dir, source) / MODEL_ZIP
    if not model.is_file():
        return {}
    return {TRAINING_RUN: source.run_id, TRAINING_MODEL: hashlib.sha256(model.read_bytes()).hexdigest()}


def _stale_model(directory: Path, recorded: dict[str, Any]) -> str | None:
    """Why a cooperation run's rows are not of its training run's model now, or ``None``."""
    run_id, sha = recorded.get(TRAINING_RUN), recorded.get(TRAINING_MODEL)
    if TRAINING_MODEL not in recorded:
        return None
    if not isinstance(run_id, str) or not isinstance(sha, str):
        return f"{MARKER} records {TRAINING_RUN}={run_id!r} and {TRAINING_MODEL}={sha!r}, not a run id and a sha256"
    model = directory.parent / run_id / MODEL_ZIP
    try:
        data = model.read_bytes()
    except OSError:  # no model (a clone: not in git), or no training run: nothing to compare with
        return None
    if hashlib.sha256(data).hexdigest() != sha:
        return (
            f"the model of its training run ({model}) is not the one it evaluated ({TRAINING_MODEL} in {MARKER} "
            f"differs: retrained since)"
        )
    return None


class DamagedRunWarning(UserWarning):
    """A run folder has its marker but its files do not match what the marker records: it is not finished."""


def run_dir(out_dir: str | os.PathLike, spec: RunSpec) -> Path:
    """Folder of a finished run: ``out_dir/runs/<run_id>``."""
    return Path(out_dir) / "runs" / spec.run_id


def lock_path(out_dir: str | os.PathLike, spec: RunSpec) -> Path:
    """The run's lock file: ``out_dir/runs/<run_id>.lock`` (present while a runner works on it)."""
    return Path(out_dir) / "runs" / (spec.run_id + LOCK_SUFFIX)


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
            f"{path} records another spec than this run's ({first_differences(diff)}): the folder was made by "
            f"another version of sb3_mprs or edited; delete {Path(directory)} to redo the run"
        )


def checksums(directory: str | os.PathLike) -> dict[str, Any]:
    """What ``done.json`` records of a run's files: ``n_rows`` and one sha256 per file of :data:`CHECKED` present."""
    directory = Path(directory)
    record: dict[str, Any] = {}
    for name, key in CHECKED.items():
        path = directory / name
        if path.is_file():
            data = path.read_bytes()
            record[key] = hashlib.sha256(data).hexdigest()
            if name == RESULTS:
                record["n_rows"] = _n_rows(data)
    return record


def _n_rows(data: bytes) -> int:
    """Rows of a ``results.csv`` counted as :func:`checksums` counts them (a row cut mid-line counts as missing; an
    empty file, without even its header, has none)."""
    return max(data.count(b"\n") - 1, 0)


def has_marker(directory: str | os.PathLike) -> bool:
    """Whether ``directory/done.json`` is there, as a file or not (a folder under its name is a damaged marker)."""
    return os.path.lexists(Path(directory) / MARKER)


def damage(directory: str | os.PathLike) -> str | None:
    """What is wrong with a finished run folder: ``None`` when its files match its ``done.json`` (or it has none).

    Checks the keys the marker has (:data:`CHECKED`, ``n_rows``, a cooperation run's :data:`TRAINING_MODEL`); a
    marker written before a key existed is checked on the others.

    :return: ``"<file> <what is wrong>"``, e.g. ``"results.csv has 9 rows, done.json records 12 (cut short)"``
    """
    directory = Path(directory)
    marker = directory / MARKER
    if not has_marker(directory):
        return None
    if not marker.is_file():
        return f"{MARKER} is not a file (a folder or a broken link)"
    try:
        recorded = json.loads(marker.read_bytes())
    except (OSError, ValueError) as err:
        return f"{MARKER} is not readable JSON ({err})"
    if not isinstance(recorded, dict):
        return f"{MARKER} is not a JSON object"
    recorded_id = recorded.get("run_id")
    if recorded_id is not None and recorded_id != directory.name:
        how = f"a link to {directory.readlink()}" if directory.is_symlink() else "a copy of another run's files"
        return f"{MARKER} is of run {recorded_id!r}, not of this folder ({how})"
    n_rows = recorded.get("n_rows")
    if "n_rows" in recorded and (not isinstance(n_rows, int) or isinstance(n_rows, bool) or n_rows < 0):
        return f"{MARKER} records n_rows={n_rows!r}, not a row count"
    seconds = recorded.get("seconds")
    if "seconds" in recorded and not is_run_time(seconds):
        return f"{MARKER} records seconds={seconds!r}, not a run time (a finite number of seconds >= 0)"
    earlier = recorded.get("earlier_seconds")
    if earlier is not None and not is_run_time(earlier):
        return f"{MARKER} records earlier_seconds={earlier!r}, not a run time (a finite number of seconds >= 0 or null)"
    bad = [key for key in CHECKED.values() if key in recorded and not isinstance(recorded[key], str)]
    if bad:
        return f"{MARKER} records {bad[0]}={recorded[bad[0]]!r}, not a sha256"
    for name, key in CHECKED.items():
        if key not in recorded and not (name == RESULTS and "n_rows" in recorded):
            continue
        path = directory / name
        if name in OPTIONAL and not path.exists():
            continue
        try:
            data = path.read_bytes()
        except OSError as err:
            return f"{name} is missing or unreadable ({err.strerror or err}), {MARKER} records it"
        if name == RESULTS and not data:
            what = f"{recorded['n_rows']} rows" if "n_rows" in recorded else "its checksum"
            return f"{name} is empty (0 bytes), {MARKER} records {what}"
        if name == RESULTS and "n_rows" in recorded and _n_rows(data) != recorded["n_rows"]:
            found = _n_rows(data)
            how = "cut short" if found < recorded["n_rows"] else "rows added"
            return f"{name} has {found} rows, {MARKER} records {recorded['n_rows']} ({how})"
        if key in recorded and hashlib.sha256(data).hexdigest() != recorded[key]:
            return f"{name} does not match the sha256 {MARKER} records (edited or damaged)"
    other = _other_run(directory)
    if other is not None:
        return other
    try:  # the checksums prove the file is the one written, not that its rows are this run's whole rows
        rows = read_results(directory / RESULTS, run_id=directory.name)
    except DamagedFileError as err:
        return f"{RESULTS} {err.problem}"
    except OSError as err:
        return f"{RESULTS} is missing or unreadable ({err.strerror or err})"
    return _foreign_cell(directory, rows) or _stale_model(directory, recorded)


IDENTITY = ("method", "kind", "scenario", "seed", "cooperative", "n_uavs")
"""Columns of a run's rows that its ``spec.json`` fixes (:meth:`.RunSpec.identity`): a row with another value there
is another run's, or edited (:func:`damage`)."""


def _foreign_cell(directory: Path, rows: list[dict[str, Any]]) -> str | None:
    """Why a row of a run's ``results.csv`` is not this run's (a cell of :data:`IDENTITY` that differs from its
    ``spec.json``), or ``None``; a ``spec.json`` that does not build a spec of today (checked, where it can be,
    by :func:`_other_run`) is not compared with."""
    try:
        identity = RunSpec.from_dict(json.loads((directory / SPEC).read_bytes())).identity()
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return None
    for n, row in enumerate(rows, start=1):
        for name in IDENTITY:
            if name in row and row[name] != identity[name]:
                return (
                    f"{RESULTS} row {n}, column {name}: {row[name]!r}, not this run's {identity[name]!r} (as its "
                    f"{SPEC} records; edited?)"
                )
    return None


def _other_run(directory: Path) -> str | None:
    """Why ``spec.json`` is not of the run its folder names, or ``None``: its spec and what it resolved to must hash
    to the folder's name (:meth:`.RunSpec.id_with`), which an edit whose checksum was re-recorded in ``done.json``
    breaks.  A ``spec.json`` written before it recorded what it resolved to cannot be hashed, and passes."""
    path = directory / SPEC
    try:
        recorded = json.loads(path.read_bytes())
    except OSError:  # absent: done.json records its checksum when the run wrote one (checked above)
        return None
    except ValueError as err:
        return f"{SPEC} is not readable JSON ({err})"
    if not isinstance(recorded, dict):
        return f"{SPEC} is not a JSON object"
    if not isinstance(recorded.get(RESOLVED), dict):
        return None
    try:
        run_id = RunSpec.from_dict(recorded).id_with(recorded[RESOLVED])
    except (TypeError, ValueError) as err:
        return f"{SPEC} is not a run's spec ({err})"
    if run_id != directory.name:
        return f"{SPEC} records the spec of run {run_id!r}, not this folder's (edited?)"
    return None


def damaged_line(directory: str | os.PathLike, problem: str) -> str:
    """The one line that reports a damaged run folder (see :class:`DamagedRunWarning`), its path absolute (one
    text for one folder, however it was reached); a folder that is a link is named, not the folder it points to
    (that one is another run's, and whole)."""
    directory = Path(directory)
    directory = directory.parent.resolve() / directory.name
    return (
        f"damaged run {directory}: {problem}; not taken as finished (reproduce redoes it, keeping this folder "
        f"as {directory.name}{DAMAGED_SUFFIX}<time>; with --keep-damaged it is left as it is)"
    )


def show_damaged_runs_in_one_line(prefix: str = "sb3-mprs: ") -> None:
    """Show each :class:`DamagedRunWarning` once, as one line on stderr (``prefix`` and the message), and the other
    warnings as before: what the CLI and the runner's pool processes set up."""
    show = warnings.showwarning
    shown: set[str] = set()  # Python's "once per place" forgets when any code changes the warning filters

    def showwarning(message: Any, category: type[Warning], *args: Any, **kwargs: Any) -> None:
        if issubclass(category, DamagedRunWarning):
            if str(message) not in shown:
                shown.add(str(message))
                print(f"{prefix}{message}", file=sys.stderr)
        else:
            show(message, category, *args, **kwargs)

    warnings.showwarning = showwarning


def set_aside(directory: str | os.PathLike) -> Path:
    """Rename a damaged run folder to ``<run_id>.damaged-<UTC time>`` (nothing is deleted); return the new path."""
    directory = Path(directory)
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    target = directory.with_name(f"{directory.name}{DAMAGED_SUFFIX}{stamp}")
    n = 1
    while os.path.lexists(target):  # a link set aside the same second, broken or not, is not replaced
        n += 1
        target = directory.with_name(f"{directory.name}{DAMAGED_SUFFIX}{stamp}-{n}")
    os.rename(directory, target)
    return target


def odd_entry(path: str | os.PathLike) -> str | None:
    """What the entry at a run folder's name (``runs/<run_id>`` or its ``.partial``) is when it is no folder to read
    or work in: a file, a symbolic link that loops or is broken (or, for ``.partial``, any link: a run works in a
    folder of its own); ``None`` when it is a folder or absent.  Such an entry is set aside (:func:`set_aside`)
    before the run is redone, never deleted."""
    path = Path(path)
    if not os.path.lexists(path):
        return None
    if path.is_symlink():
        target = os.readlink(path)
        try:
            os.stat(path)
        except OSError as err:
            how = "loops" if err.errno == errno.ELOOP else "is broken"
            return f"{path.name} is a symbolic link that {how} (to {target}), not a run folder"
        if path.name.endswith(PARTIAL_SUFFIX):
            return f"{path.name} is a symbolic link (to {target}), not the folder a run works in"
    if path.is_dir():
        return None
    what = "a file" if path.is_file() else "neither a file nor a folder"
    return f"{path.name} is {what}, not a run folder"


def set_odd_entry_aside(path: str | os.PathLike) -> Path | None:
    """:func:`set_aside` the entry at ``path`` if it is an :func:`odd_entry`, reported in one
    :class:`DamagedRunWarning` line; return where it went (``None``: nothing odd there)."""
    problem = odd_entry(path)
    if problem is None:
        return None
    kept = set_aside(path)
    warnings.warn(
        f"{Path(path).parent.resolve() / Path(path).name}: {problem}; kept as {kept.name} and the run redone "
        f"(nothing was deleted)",
        DamagedRunWarning,
        stacklevel=2,
    )
    return kept


def is_finished(out_dir: str | os.PathLike, spec: RunSpec, report: bool = True) -> bool:
    """Whether the run's marker exists and its files match it (the run completed and its files are whole).

    A damaged folder (:func:`damage`), or a file or a broken link in its place (:func:`odd_entry`), is not
    finished: a :class:`DamagedRunWarning` reports it in one line
    (issued from one place, so Python's default filter shows it once however many callers ask).

    :param report: issue that warning (``False``: for a caller that hands the run to a worker, which reports it
        where it sets the folder aside, so a pool's worker and its parent do not both say it)
    """
    folder = run_dir(out_dir, spec)
    if not has_marker(folder):
        odd = odd_entry(folder)  # a file or a broken link where the folder goes: reported, set aside when redone
        if odd is not None and report:
            warnings.warn(damaged_line(folder, odd), DamagedRunWarning, stacklevel=1)
        return False
    problem = damage(folder)
    if problem is not None:
        if report:
            warnings.warn(damaged_line(folder, problem), DamagedRunWarning, stacklevel=1)
        return False
    return True


def load_rows(out_dir: str | os.PathLike, spec: RunSpec) -> list[dict[str, Any]]:
    """Rows of a finished run (``FileNotFoundError`` naming the run if it has not finished)."""
    if not is_finished(out_dir, spec):
        raise FileNotFoundError(f"run {spec.run_id} has not finished under {Path(out_dir) / 'runs'}")
    return read_results(run_dir(out_dir, spec) / RESULTS, run_id=spec.run_id)


def read_results(path: str | os.PathLike, run_id: str | None = None) -> list[dict[str, Any]]:
    """The rows of a ``results.csv`` (:data:`RESULT_TYPES`); a file written before :data:`FINAL` gets it empty.

    :param path: the file
    :param run_id: the run whose rows these are (a run folder's file), or ``None`` (an experiment's, of many runs)
    :raises ~sb3_mprs.experiments.storage.DamagedFileError: a row is cut short, a cell does not parse, a column
        of :data:`RESULT_FIELDS` is missing (the header renamed or cut), a number is NaN or infinite (never
        written: a NaN is written as an empty cell, and no metric is infinite), or a row is of another run than
        ``run_id`` (another run's rows pasted in)
    """
    rows = read_rows(path, RESULT_TYPES)
    missing = [name for name in RESULT_FIELDS if name != FINAL and rows and name not in rows[0]]
    if missing:
        raise DamagedFileError(path, f"has no column {', '.join(missing)} (its header was edited or cut?)")
    for n, row in enumerate(rows, start=1):
        if run_id is not None and row["run_id"] != run_id:
            problem = f"row {n}, column run_id: {row['run_id']!r}, not this run's {run_id!r}"
            raise DamagedFileError(path, f"{problem} (another run's rows pasted in)")
        for name, kind in RESULT_TYPES.items():
            value = row.get(name)
            if kind is float and value is not None and not math.isfinite(value):
                raise DamagedFileError(path, f"row {n}, column {name}: {str(value)!r} is not a finite number")
        impossible = _impossible_cell(row)
        if impossible is not None:
            raise DamagedFileError(path, f"row {n}, {impossible}")
    return [{**row, FINAL: row.get(FINAL)} for row in rows]


BOUNDS: dict[str, tuple[float, float]] = {
    **{f"detection_rate{end}": (0.0, 1.0) for end in ("", "_ci_low", "_ci_high")},
    **{f"episode_length{end}": (0.0, math.inf) for end in ("", "_ci_low", "_ci_high")},
    **{name: (0.0, 1.0) for name in RESULT_TYPES if name.startswith("weight_")},
    "timesteps": (0, math.inf),
    "budget": (0, math.inf),
    "seed": (0, math.inf),
    "cooperative": (0, math.inf),
    "n_uavs": (1, math.inf),
    "n_episodes": (1, math.inf),
    "false_confirmations": (0.0, math.inf),
    "return_episode_std": (0.0, math.inf),
    "return_std": (0.0, math.inf),
    "fusion_updates": (0, math.inf),
}
"""The values a column of ``results.csv`` can hold (inclusive; an empty cell is no value): a rate and the fusion
weights in [0, 1], counts, lengths and spreads >= 0, at least one episode and one UAV.  A cell outside them was
never written (:func:`read_results`)."""


def _impossible_cell(row: dict[str, Any]) -> str | None:
    """``"column <name>: <value> ..."`` for a cell of ``row`` outside :data:`BOUNDS` or a CI whose low end is above
    its high end, or ``None``."""
    for name, (low, high) in BOUNDS.items():
        value = row.get(name)
        if isinstance(value, (int, float)) and not isinstance(value, bool) and not low <= value <= high:
            allowed = f">= {low:g}" if math.isinf(high) else f"in [{low:g}, {high:g}]"
            return f"column {name}: {value!r} cannot be (it is {allowed})"
    for metric in CURVE_METRICS:
        ci_low, ci_high = row.get(f"{metric}_ci_low"), row.get(f"{metric}_ci_high")
        if isinstance(ci_low, float) and isinstance(ci_high, float) and ci_low > ci_high:
            return f"columns {metric}_ci_low/_ci_high: {ci_low!r} > {ci_high!r}, not a confidence interval"
    return None


def finished_rows(out_dir: str | os.PathLike, spec: RunSpec) -> list[dict[str, Any]] | None:
    """Rows of a finished run, or ``None`` (reported in one :class:`DamagedRunWarning` line) when they cannot be read.

    What the collections of an experiment's rows use, so one damaged run does not stop the others.
    """
    if not is_finished(out_dir, spec):
        return None
    try:
        return load_rows(out_dir, spec)
    except DamagedFileError as err:
        problem = f"{Path(err.path).name} {err.problem}"
        warnings.warn(damaged_line(run_dir(out_dir, spec), problem), DamagedRunWarning, stacklevel=1)
        return None
