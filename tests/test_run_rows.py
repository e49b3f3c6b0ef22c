"""A finished run's rows are checked, not only its checksums (issue 28).

``done.json`` proves a ``results.csv`` is the file that was recorded, not that its rows are this run's whole rows:
a run that wrote a NaN or an infinite number, a hand edit whose checksum was recorded again, another run's rows
pasted in.  Each such run is one damaged-run line naming the run, the file, the row and the column; it is left out
of every table and the other runs are still collected and reported.
"""

from __future__ import annotations

import csv
import json
import shutil
import warnings
from pathlib import Path

import pytest
from test_verified_runs import TINY  # the same two heuristic runs on a tiny world

from sb3_mprs.experiments import experiment
from sb3_mprs.experiments.runner import (
    MARKER,
    RESULTS,
    SPEC,
    DamagedRunWarning,
    ExperimentError,
    checksums,
    collect,
    damage,
    is_finished,
    read_results,
    run_dir,
    run_experiment,
)
from sb3_mprs.experiments.storage import DamagedFileError


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    spec = experiment("table3", **TINY)
    out = tmp_path_factory.mktemp("made")
    run_experiment(spec, out, workers=0, progress=False)
    return spec, out


@pytest.fixture
def finished(made, tmp_path):
    """A copy of :func:`made` to damage: (spec, out_dir, the damaged run's folder, the other run's id)."""
    spec, out = made
    shutil.copytree(out, tmp_path / "out")
    damaged, whole = spec.runs()
    return spec, tmp_path / "out", run_dir(tmp_path / "out", damaged), whole.run_id


def edit_rows(folder: Path, edit) -> None:
    """Edit ``folder/results.csv`` with ``edit(rows, fields)`` and record its checksum again, as a user who
    "fixes" ``done.json`` after a hand edit would (and as a run that really wrote such rows would have)."""
    path = folder / RESULTS
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        fields, rows = list(reader.fieldnames or ()), list(reader)
    fields = edit(rows, fields) or fields
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields, lineterminator="\n", extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    marker = folder / MARKER
    marker.write_text(json.dumps({**json.loads(marker.read_text()), **checksums(folder)}))


def left_out(spec, out, folder: Path, whole: str, file: str = RESULTS) -> str:
    """Collect as ``--report-only`` does; check the damaged run is left out and the other kept; its one line."""
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("default")
        rows = collect(spec, out)
        assert not is_finished(out, spec.runs()[0])  # and reproduce redoes it
    lines = [str(w.message) for w in record if issubclass(w.category, DamagedRunWarning)]
    assert len(lines) == 1 and "\n" not in lines[0]
    assert lines[0].startswith(f"damaged run {folder}: {file} ")
    assert {r["run_id"] for r in rows} == {whole}  # the other run is still collected
    assert {r["run_id"] for r in read_results(out / spec.name / RESULTS)} == {whole}  # nothing rewritten with it
    return lines[0].split(": ", 1)[1].split("; not taken as finished")[0]


@pytest.mark.parametrize(("column", "text"), [("detection_rate", "nan"), ("global_return", "inf")])
def test_a_number_that_is_not_finite_is_a_damaged_run(finished, column, text):
    spec, out, folder, whole = finished

    def put(rows, fields):
        rows[0][column] = text

    edit_rows(folder, put)
    assert damage(folder) == f"{RESULTS} row 1, column {column}: {text!r} is not a finite number"
    left_out(spec, out, folder, whole)


def test_a_renamed_or_missing_column_is_a_damaged_run_not_a_key_error(finished):
    spec, out, folder, whole = finished

    def rename(rows, fields):
        for row in rows:
            row["detection"] = row.pop("detection_rate")
        return [("detection" if f == "detection_rate" else f) for f in fields]

    edit_rows(folder, rename)
    assert left_out(spec, out, folder, whole) == (
        f"{RESULTS} has no column detection_rate (its header was edited or cut?)"
    )


def test_another_runs_rows_pasted_in_are_a_damaged_run_not_counted_twice(finished):
    spec, out, folder, whole = finished
    other = read_results(out / "runs" / whole / RESULTS)

    def paste(rows, fields):
        rows += [
            {k: ("" if v is None else str(v).lower() if isinstance(v, bool) else v) for k, v in r.items()}
            for r in other
        ]

    edit_rows(folder, paste)
    n = len(read_results(folder / RESULTS)) - len(other) + 1
    assert left_out(spec, out, folder, whole) == (
        f"{RESULTS} row {n}, column run_id: {whole!r}, not this run's {folder.name!r} (another run's rows pasted in)"
    )
    with pytest.raises(DamagedFileError, match=r"column run_id"):
        read_results(folder / RESULTS, run_id=folder.name)


@pytest.mark.parametrize("where", ["typo", "train"])
def test_report_only_on_a_folder_without_runs_is_a_usage_error_that_writes_nothing(tmp_path, capsys, where):
    from sb3_mprs.cli import main

    out, rep = tmp_path / "out", tmp_path / "rep"
    argv = ["reproduce", "table3", "--methods", "scanline", "--seeds", "0", "--budget", "2048", "--eval-every"]
    argv += ["1024", "--eval-episodes", "2", "--env", "grid_size=6", "--workers", "0", "--no-progress"]
    argv += ["--report-dir", str(rep)]
    assert main([*argv, "--out-dir", str(out)]) == 0  # one heuristic run, and its report
    report = (rep / "table3.md").read_bytes()
    assert b"| Scanline | " in report
    capsys.readouterr()
    elsewhere = tmp_path / "nope"  # a mistyped --out-dir, or a train --out-dir (a run's files, no runs/)
    if where == "train":
        elsewhere.mkdir()
        shutil.copy(next(out.glob(f"runs/*/{RESULTS}")), elsewhere / RESULTS)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    assert main([*argv, "--out-dir", str(elsewhere), "--report-only"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"sb3-mprs: error: --out-dir {str(elsewhere)!r} holds no runs of table3 (none of its 1 run")
    assert len(err.splitlines()) == 1 and "nothing was written" in err
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before  # no folder made, nothing written
    assert (rep / "table3.md").read_bytes() == report  # the last report is left as it was


def test_a_spec_edited_with_its_checksum_recorded_again_names_another_run(finished):
    """``done.json`` proves ``spec.json`` is the file recorded, not that it is this folder's run: its spec and what
    it resolved to must hash to the folder's name."""
    spec, out, folder, whole = finished
    recorded = json.loads((folder / SPEC).read_text())
    edited = {**recorded, "method": "greedy"}
    (folder / SPEC).write_text(json.dumps(edited))
    marker = folder / MARKER
    marker.write_text(json.dumps({**json.loads(marker.read_text()), **checksums(folder)}))
    from sb3_mprs.experiments.spec import RESOLVED, RunSpec

    other = RunSpec.from_dict(edited).id_with(edited[RESOLVED])
    assert other != folder.name and other.startswith("greedy-")
    assert left_out(spec, out, folder, whole, file=SPEC) == (
        f"{SPEC} records the spec of run {other!r}, not this folder's (edited?)"
    )
    (folder / SPEC).write_text(json.dumps({**recorded, "seed": "x"}))
    marker.write_text(json.dumps({**json.loads(marker.read_text()), **checksums(folder)}))
    assert damage(folder).startswith(f"{SPEC} is not a run's spec (RunSpec.seed must be an int")
    older = {k: v for k, v in recorded.items() if k != RESOLVED}  # written before it recorded what it resolved to
    (folder / SPEC).write_text(json.dumps(older))
    marker.write_text(json.dumps({**json.loads(marker.read_text()), **checksums(folder)}))
    assert damage(folder) is None  # nothing to hash it with: checked on its checksum only
    (folder / SPEC).write_text(json.dumps({**older, "method": "greedy"}))
    marker.write_text(json.dumps({**json.loads(marker.read_text()), **checksums(folder)}))
    assert damage(folder) == (  # but its rows, of another method, contradict it
        f"{RESULTS} row 1, column method: 'scanline', not this run's 'greedy' (as its {SPEC} records; edited?)"
    )


def test_every_run_folder_in_the_repository_is_whole():
    """The runs committed under ``results/`` (made by many versions of the code) are whole by today's checks, so
    the reports built from them read every one: their specs hash to their folders' names, their rows are theirs."""
    root = Path(__file__).resolve().parent.parent / "results"
    folders = [marker.parent for marker in root.glob(f"**/runs/*/{MARKER}")]
    assert len(folders) > 100
    assert {str(folder.relative_to(root)): damage(folder) for folder in folders if damage(folder) is not None} == {}


def test_an_emptied_results_file_says_so(finished):
    spec, out, folder, whole = finished
    n = len(read_results(folder / RESULTS))
    (folder / RESULTS).write_bytes(b"")
    assert left_out(spec, out, folder, whole) == f"{RESULTS} is empty (0 bytes), {MARKER} records {n} rows"


def test_a_run_that_evaluates_to_a_non_finite_number_fails_and_is_never_finished(made, tmp_path, monkeypatch):
    """A run whose evaluation gave inf (or a NaN mean) fails in one line naming the run, the evaluation and the
    column, instead of writing a file that every later ``reproduce`` would read back as damaged and redo."""
    import sb3_mprs.experiments.metrics as metrics

    spec, _ = made
    row = metrics.evaluation_row

    def infinite(*args, **kwargs):
        return {**row(*args, **kwargs), "global_return": float("inf")}

    monkeypatch.setattr(metrics, "evaluation_row", infinite)
    out = tmp_path / "out"
    with pytest.raises(ExperimentError, match=r"2 run\(s\) failed") as raised:
        run_experiment(spec, out, workers=0, progress=False)
    failures = raised.value.failures
    assert set(failures) == {run.run_id for run in spec.runs()}
    run = spec.runs()[0]
    assert failures[run.run_id] == (
        f"RuntimeError: run {run.run_id}: its evaluation at 0 agent-steps gave global_return = inf, not a finite "
        f"number; the run is not recorded as finished"
    )
    assert not is_finished(out, run) and not run_dir(out, run).exists()
    assert json.loads((out / spec.name / "experiment.json").read_text())["failed"] == failures


@pytest.mark.parametrize(
    ("column", "value", "problem"),
    [
        ("detection_rate", "1.5", "column detection_rate: 1.5 cannot be (it is in [0, 1])"),
        ("detection_rate_ci_high", "-0.1", "column detection_rate_ci_high: -0.1 cannot be (it is in [0, 1])"),
        ("episode_length", "-3.0", "column episode_length: -3.0 cannot be (it is >= 0)"),
        ("n_episodes", "0", "column n_episodes: 0 cannot be (it is >= 1)"),
        ("timesteps", "-1", "column timesteps: -1 cannot be (it is >= 0)"),
        ("weight_edge", "2.0", "column weight_edge: 2.0 cannot be (it is in [0, 1])"),
        ("global_return_ci_low", "1e9", "columns global_return_ci_low/_ci_high: 1000000000.0 > "),
    ],
)
def test_a_cell_that_cannot_be_is_a_damaged_run_out_of_the_tables(finished, column, value, problem):
    """A rate above 1 (shown as 150.0 in Table 3), a negative count, a CI upside down: never written by a run, so
    a hand edit whose checksum was recorded again; the run is left out with a line naming the row and the column."""
    spec, out, folder, whole = finished

    def put(rows, fields):
        rows[0][column] = value

    edit_rows(folder, put)
    assert damage(folder).startswith(f"{RESULTS} row 1, {problem}")
    assert left_out(spec, out, folder, whole).startswith(f"{RESULTS} row 1, {problem}")
    with pytest.raises(DamagedFileError, match=rf"row 1, columns? {column.split('_ci')[0]}"):
        read_results(folder / RESULTS)  # an experiment's file is checked alike


@pytest.mark.parametrize(("column", "value"), [("method", "greedy"), ("scenario", "6v9"), ("seed", "7")])
def test_a_row_of_another_method_or_scenario_than_the_runs_spec_is_a_damaged_run(finished, column, value):
    """The run id in each row is the folder's, but its method (or scenario) was edited: the row went into the
    experiment's results.csv under another method, and the run's Table 3 cell turned blank without a word."""
    spec, out, folder, whole = finished
    before = read_results(folder / RESULTS)[0][column]

    def put(rows, fields):
        rows[-1][column] = value

    edit_rows(folder, put)
    n = len(read_results(folder / RESULTS))
    wanted = int(value) if column == "seed" else value
    assert left_out(spec, out, folder, whole) == (
        f"{RESULTS} row {n}, column {column}: {wanted!r}, not this run's {before!r} (as its {SPEC} records; edited?)"
    )


@pytest.mark.parametrize(
    ("column", "text", "warning", "absent", "present"),
    [
        ("global_return", "inf", r"column global_return: 'inf' is not a finite number", "inf", "Scanline"),
        ("detection_rate", "1.5", r"column detection_rate: 1.5 cannot be", "150.0", "| Scanline | "),
    ],
)
def test_a_report_is_built_from_the_other_runs_and_leaves_the_damaged_one_out(
    finished, tmp_path, column, text, warning, absent, present
):
    """A run holding inf, or a rate that cannot be, is left out of the report built from the others."""
    from sb3_mprs.experiments.report import write_report

    spec, out, folder, _ = finished

    def put(rows, fields):
        for row in rows:
            row[column] = text

    edit_rows(folder, put)
    with pytest.warns(DamagedRunWarning, match=warning):
        report = write_report(spec, out, tmp_path / "rep", trajectories=False).read_text()
    assert present in report and absent not in report


def test_a_damaged_run_redone_by_a_pool_worker_is_said_once(finished, capfd):
    """The plan looks at the runs silently; the worker that sets the damaged folder aside says it, in one line (the
    parent and its worker both said it before)."""
    spec, out, folder, _ = finished
    cut = (folder / RESULTS).read_bytes().splitlines(keepends=True)
    (folder / RESULTS).write_bytes(b"".join(cut[:-1]))  # its last row lost
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("default")
        run_experiment(spec, out, workers=1, progress=False)
    assert [w for w in record if issubclass(w.category, DamagedRunWarning)] == []  # the parent is silent
    lines = [line for line in capfd.readouterr().err.splitlines() if "damaged run" in line]
    assert len(lines) == 1 and lines[0].startswith(f"sb3-mprs: damaged run {folder}: {RESULTS} has "), lines
    assert damage(folder) is None and len(list(folder.parent.glob(f"{folder.name}.damaged-*"))) == 1
