"""Verified run folders: a run is finished only when its ``done.json`` matches its files.

The files are damaged the way a crash or a partial copy damages them: the last rows of ``results.csv`` lost,
a row cut mid-line, a ``spec.json`` edited by hand inside a finished run.
"""

from __future__ import annotations

import json
import re
import shutil
import warnings
from pathlib import Path

import pytest

from sb3_mprs.experiments import experiment
from sb3_mprs.experiments.runner import (
    DAMAGED_SUFFIX,
    MARKER,
    RESULTS,
    SPEC,
    DamagedRunWarning,
    collect,
    damage,
    finished_rows,
    is_finished,
    read_experiment,
    read_results,
    run_dir,
    run_experiment,
)
from sb3_mprs.experiments.runner.folders import damaged_line
from sb3_mprs.experiments.storage import DamagedFileError

TINY = {
    "methods": ("scanline",),
    "seeds": 2,
    "budget": 2048,
    "eval_every": 1024,
    "eval_episodes": 2,
    "n_envs": 2,
    "scenarios": ("2v3",),
    "env_overrides": {"grid_size": 6},
}
"""Two heuristic runs on a tiny world (one row each): whole run folders without training."""


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """An experiment of two finished runs, made once: (spec, out_dir, the rows of each run)."""
    spec = experiment("table3", **TINY)
    out = tmp_path_factory.mktemp("made")
    result = run_experiment(spec, out, workers=0, progress=False)
    by_run = {run.run_id: [r for r in result.rows if r["run_id"] == run.run_id] for run in spec.runs()}
    assert all(len(rows) >= 1 for rows in by_run.values())
    return spec, out, by_run


@pytest.fixture
def finished(made, tmp_path):
    """A copy of :func:`made` under ``tmp_path``, for a test to damage."""
    spec, out, by_run = made
    shutil.copytree(out, tmp_path / "out")
    return spec, tmp_path / "out", by_run


def cut_last_rows(path: Path, n: int) -> None:
    """Drop the last ``n`` whole rows (a copy that stopped at a line boundary)."""
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(b"".join(lines[:-n]))


def cut_mid_row(path: Path) -> None:
    """Cut the file in the middle of its last row (a crash or a partial copy mid-write)."""
    data = path.read_bytes()
    last = data.rstrip(b"\n").rfind(b"\n") + 1
    path.write_bytes(data[: last + (len(data) - last) // 3])


def damaged_lines(record) -> list[str]:
    return [str(w.message) for w in record if issubclass(w.category, DamagedRunWarning)]


def test_a_new_marker_records_the_checksums_of_every_file_a_report_reads(finished):
    spec, out, _ = finished
    for run in spec.runs():
        marker = json.loads((run_dir(out, run) / MARKER).read_text())
        assert {"n_rows", "results_sha256", "spec_sha256", "trajectory_sha256"} <= set(marker)
        assert damage(run_dir(out, run)) is None and is_finished(out, run)


def test_an_older_marker_is_checked_on_what_it_records(finished):
    spec, out, _ = finished
    run = spec.runs()[0]
    marker = run_dir(out, run) / MARKER
    recorded = json.loads(marker.read_text())
    for key in ("spec_sha256", "trajectory_sha256"):  # as done.json was written before them
        del recorded[key]
    marker.write_text(json.dumps(recorded))
    (run_dir(out, run) / SPEC).write_text((run_dir(out, run) / SPEC).read_text() + "\n")  # not checked
    assert is_finished(out, run)
    marker.write_text("{}")  # nothing recorded: a marker only
    assert is_finished(out, run)


def test_results_that_lost_their_last_rows_are_reported_and_left_out_of_the_collection(finished):
    spec, out, by_run = finished
    damaged, whole = spec.runs()
    folder = run_dir(out, damaged)
    n = len(by_run[damaged.run_id])
    cut_last_rows(folder / RESULTS, 1)
    expected = (
        f"damaged run {folder}: {RESULTS} has {n - 1} rows, {MARKER} records {n} (cut short); not taken as "
        f"finished (reproduce redoes it, keeping this folder as {folder.name}{DAMAGED_SUFFIX}<time>; with "
        f"--keep-damaged it is left as it is)"
    )
    assert damage(folder) == f"{RESULTS} has {n - 1} rows, {MARKER} records {n} (cut short)"
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("default")
        rows = collect(spec, out)  # what --report-only does
    assert damaged_lines(record) == [expected]  # once, however many times the run is looked at
    assert "\n" not in expected
    assert rows == by_run[whole.run_id]  # the damaged run's rows are in no table
    assert read_results(out / spec.name / RESULTS) == by_run[whole.run_id]
    info = json.loads((out / spec.name / "experiment.json").read_text())
    assert info["pending"] == [damaged.run_id]


def test_a_row_cut_mid_line_names_the_file_and_the_row(finished):
    spec, out, by_run = finished
    damaged, whole = spec.runs()
    path = run_dir(out, damaged) / RESULTS
    cut_mid_row(path)
    n = len(by_run[damaged.run_id])
    with pytest.raises(DamagedFileError, match=rf"{path}: row {n} cut short \(\d+ of \d+ cells"):
        read_results(path)
    with pytest.warns(DamagedRunWarning, match=rf"{RESULTS} has {n - 1} rows, {MARKER} records {n} \(cut short\)"):
        assert not is_finished(out, damaged)
    # a marker that records no row count or checksum: the row that cannot be read is reported and skipped
    (run_dir(out, damaged) / MARKER).write_text("{}")
    with pytest.warns(DamagedRunWarning, match=rf"damaged run {run_dir(out, damaged)}: {RESULTS} row {n} cut short"):
        assert finished_rows(out, damaged) is None
    with pytest.warns(DamagedRunWarning):
        assert read_experiment(spec, out) == by_run[whole.run_id]  # the other run is still collected


def test_a_cell_that_does_not_parse_names_the_file_the_row_and_the_column(tmp_path):
    path = tmp_path / RESULTS
    path.write_text("timesteps,detection_rate\n0,0.5\n1024,0.x\n")
    with pytest.raises(DamagedFileError, match=r"results.csv: row 2, column detection_rate: '0.x' is not a float"):
        read_results(path)
    path.write_text("")
    with pytest.raises(DamagedFileError, match="is empty"):
        read_results(path)


def test_a_hand_edited_spec_is_set_aside_and_the_run_redone(finished):
    spec, out, by_run = finished
    damaged, whole = spec.runs()
    folder = run_dir(out, damaged)
    recorded = json.loads((folder / SPEC).read_text())
    recorded["eval_episodes"] = 99
    (folder / SPEC).write_text(json.dumps(recorded))
    edited = (folder / SPEC).read_bytes()
    with pytest.warns(DamagedRunWarning, match=f"{SPEC} does not match the sha256 {MARKER} records"):
        result = run_experiment(spec, out, workers=0, progress=False)
    assert result.executed == [damaged.run_id]  # the whole run is not redone
    (aside,) = folder.parent.glob(f"{folder.name}{DAMAGED_SUFFIX}*")
    assert (aside / SPEC).read_bytes() == edited  # nothing is lost
    assert damage(folder) is None and is_finished(out, damaged)
    assert result.rows == [*by_run[damaged.run_id], *by_run[whole.run_id]]  # the same rows again
    with warnings.catch_warnings():
        warnings.simplefilter("error", DamagedRunWarning)
        assert collect(spec, out) == result.rows  # the folder set aside is no run of the experiment


LINE = "damaged run runs/x: results.csv has 1 rows, done.json records 3 (cut short)"


def test_the_cli_shows_a_damaged_run_in_one_line(capsys):
    from sb3_mprs.cli import _one_line_warnings

    with warnings.catch_warnings():
        warnings.simplefilter("default")
        _one_line_warnings()
        warnings.warn(LINE, DamagedRunWarning, stacklevel=1)
    assert capsys.readouterr().err == f"sb3-mprs: {LINE}\n"


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (b"", "is empty"),
        (b'{"spec": {"name": "table3", "seeds": [0, 1', "is cut short: it ends inside a JSON value after 42 bytes"),
        (b'{"spec": {"name": "tab', "is cut short: it ends inside a JSON value after 22 bytes"),
        (b'{"spec": nope}', "is not JSON: Expecting value at line 1, column 10"),
        (b'{"a": "\xff"}', "is not UTF-8 text (byte 7)"),
    ],
)
def test_a_damaged_json_file_names_itself_and_what_is_wrong(tmp_path, content, problem):
    from sb3_mprs.experiments.storage import read_json

    path = tmp_path / "experiment.json"
    path.write_bytes(content)
    with pytest.raises(DamagedFileError) as caught:
        read_json(path, todo="do this")
    assert str(caught.value) == f"{path}: {problem}; do this"


def test_a_cut_experiment_json_is_reported_and_rewritten_not_a_reason_to_stop(finished):
    spec, out, by_run = finished
    info = out / spec.name / "experiment.json"
    info.write_bytes(info.read_bytes()[: len(info.read_bytes()) // 2])
    with pytest.warns(DamagedRunWarning, match=r"experiment.json: is cut short.*rewritten from the run folders"):
        rows = collect(spec, out)
    assert len(rows) == sum(len(r) for r in by_run.values())
    assert json.loads(info.read_text())["pending"] == []  # rewritten whole


@pytest.mark.parametrize(
    ("edit", "problem"),
    [
        (lambda info: '"hello"', "holds a JSON string, not an experiment summary object"),
        (lambda info: json.dumps({**info, "runs": 7, "failed": "x"}), "its 'runs' is 7, not a list of strings"),
        (lambda info: json.dumps({**info, "failed": "x"}), "its 'failed' is \"x\", not an object of strings"),
    ],
)
def test_an_experiment_json_of_the_wrong_shape_is_reported_and_replaced(finished, tmp_path, edit, problem):
    from sb3_mprs.experiments.report import write_report

    spec, out, by_run = finished
    info = out / spec.name / "experiment.json"
    info.write_text(edit(json.loads(info.read_text())))  # parses, but is no summary (a hand edit)
    with pytest.warns(DamagedRunWarning) as record:
        rows = collect(spec, out)
        path = write_report(spec, out, tmp_path / "rep", trajectories=False)
    assert damaged_lines(record) == [f"{info}: {problem}; it is rewritten from the run folders by the next reproduce"]
    assert len(rows) == sum(len(r) for r in by_run.values()) and "Scanline" in path.read_text()
    assert json.loads(info.read_text())["failed"] == {}  # rewritten whole


def test_a_report_of_a_cut_experiment_json_is_still_built(finished, tmp_path):
    from sb3_mprs.experiments.report import write_report

    spec, out, _ = finished
    info = out / spec.name / "experiment.json"
    info.write_text('{"skipped": {')
    with pytest.warns(DamagedRunWarning, match=r"experiment.json: is cut short"):
        path = write_report(spec, out, tmp_path / "rep", trajectories=False)
    assert "Scanline" in path.read_text()


def test_a_damaged_trajectory_or_resume_record_names_the_file(tmp_path):
    from sb3_mprs.experiments import checkpoint, trajectory

    path = tmp_path / "trajectory.json"
    path.write_text('{"format": 1, "actions": [[0, 1], [2')
    with pytest.raises(DamagedFileError, match=r"trajectory.json: is cut short.*delete its folder and rerun"):
        trajectory.read(path)
    path.write_text("[1, 2]")
    with pytest.raises(DamagedFileError, match=r"holds a JSON list, not a trajectory object"):
        trajectory.read(path)
    run = tmp_path / "run"
    run.mkdir()
    assert checkpoint.resumed_from(run) == []
    (checkpoint.folder(run) / checkpoint.RESUMED).parent.mkdir(parents=True, exist_ok=True)
    (checkpoint.folder(run) / checkpoint.RESUMED).write_text('[1024, "x"]')
    with pytest.raises(DamagedFileError, match=r"is not a list of agent-step counts"):
        checkpoint.resumed_from(run)
    # the earlier attempts' time: 0 when never resumed, unknown (None) when resumed without the record
    (checkpoint.folder(run) / checkpoint.RESUMED).write_text("[1024]")
    assert checkpoint.earlier_seconds(run) is None
    (checkpoint.folder(run) / checkpoint.EARLIER).write_text("12.5")
    assert checkpoint.earlier_seconds(run) == 12.5
    for bad in ('"12"', "-1", "true", "NaN"):
        (checkpoint.folder(run) / checkpoint.EARLIER).write_text(bad)
        with pytest.raises(DamagedFileError, match=r"is not a number of seconds >= 0 or null"):
            checkpoint.earlier_seconds(run)
    shutil.rmtree(checkpoint.folder(run))
    assert checkpoint.earlier_seconds(run) == 0.0


def test_keep_damaged_leaves_a_damaged_run_as_it_is_and_out_of_the_rows(finished):
    spec, out, by_run = finished
    damaged_id, kept_id = list(by_run)
    folder = out / "runs" / damaged_id
    cut_mid_row(folder / RESULTS)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with pytest.warns(DamagedRunWarning):
        result = run_experiment(spec, out, workers=0, progress=False, keep_damaged=True)
    assert result.executed == [] and "damaged, kept as it is (--keep-damaged)" in result.skipped[damaged_id]
    assert {r["run_id"] for r in result.rows} == {kept_id}
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before  # untouched
    assert not list((out / "runs").glob(f"{damaged_id}{DAMAGED_SUFFIX}*"))
    notes = json.loads((out / spec.name / "experiment.json").read_text())["skipped"]
    assert damaged_id in notes


def test_a_learned_runs_model_is_checked_when_present(tmp_path):
    spec = experiment("table3", **{**TINY, "methods": ("none",), "seeds": 1, "budget": 512, "eval_every": 256})
    spec = spec.replace(algo_overrides={"n_steps": 64, "batch_size": 128})
    out = tmp_path / "out"
    run_experiment(spec, out, workers=0, progress=False)
    (run,) = spec.runs()
    folder = run_dir(out, run)
    model = folder / "model.zip"
    assert "model_sha256" in json.loads((folder / MARKER).read_text())
    data = model.read_bytes()
    model.unlink()  # models are not kept in git: a clone's folder without one is still finished
    assert is_finished(out, run) and damage(folder) is None
    model.write_bytes(data[: len(data) // 2])  # a partial copy
    assert damage(folder) == "model.zip does not match the sha256 done.json records (edited or damaged)"
    with pytest.warns(DamagedRunWarning):
        assert not is_finished(out, run)


def test_a_folder_holding_another_runs_files_is_damaged(finished):
    spec, out, by_run = finished
    first, second = list(by_run)
    shutil.rmtree(out / "runs" / second)
    shutil.copytree(out / "runs" / first, out / "runs" / second)
    assert damage(out / "runs" / second) == (
        f"done.json is of run {first!r}, not of this folder (a copy of another run's files)"
    )
    with pytest.warns(DamagedRunWarning):
        rows = collect(spec, out)
    assert {r["run_id"] for r in rows} == {first}  # never the first run's rows twice


def test_a_run_folder_that_links_to_another_run_is_named_itself(finished):
    spec, out, by_run = finished
    first, second = list(by_run)
    shutil.rmtree(out / "runs" / second)
    (out / "runs" / second).symlink_to(first)  # a copy made with links, or a hand "fix" of a missing run
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("default")
        rows = collect(spec, out)
    (line,) = damaged_lines(record)
    assert line.startswith(
        f"damaged run {out.resolve() / 'runs' / second}: done.json is of run {first!r}, not of this folder (a link "
        f"to {first}); not taken as finished (reproduce redoes it, keeping this folder as {second}{DAMAGED_SUFFIX}"
    )
    assert {r["run_id"] for r in rows} == {first}
    with pytest.warns(DamagedRunWarning, match=f"damaged run {out.resolve() / 'runs' / second}: "):
        result = run_experiment(spec, out, workers=0, progress=False)
    (aside,) = (out / "runs").glob(f"{second}{DAMAGED_SUFFIX}*")
    assert aside.is_symlink() and not (out / "runs" / first).is_symlink()  # the link is set aside, not its target
    assert result.executed == [second] and damage(out / "runs" / first) is None


def test_a_marker_with_a_mistyped_count_is_damage_not_a_crash(finished):
    spec, out, by_run = finished
    first = next(iter(by_run))
    marker = out / "runs" / first / MARKER
    marker.write_text(json.dumps({**json.loads(marker.read_text()), "n_rows": "2"}))
    assert damage(marker.parent) == "done.json records n_rows='2', not a row count"
    with pytest.warns(DamagedRunWarning):
        assert len(collect(spec, out)) == len(next(iter(list(by_run.values())[1:])))


def test_a_run_folder_without_a_marker_is_kept_aside_not_deleted(finished):
    spec, out, by_run = finished
    first = next(iter(by_run))
    folder = out / "runs" / first
    (folder / MARKER).unlink()
    (folder / "NOTES.txt").write_text("mine")
    with pytest.warns(DamagedRunWarning, match=r"had no readable done.json .*kept as"):
        run_experiment(spec, out, workers=0, progress=False)
    kept = [p for p in (out / "runs").glob(f"{first}{DAMAGED_SUFFIX}*")]
    assert len(kept) == 1 and (kept[0] / "NOTES.txt").read_text() == "mine" and is_finished(out, spec.runs()[0])


def test_a_lock_that_does_not_read_as_one_is_named_with_what_to_do_at_once(tmp_path):
    import time

    from sb3_mprs.experiments.runner import ExperimentError

    spec = experiment("table3", **TINY)
    out = tmp_path / "out"
    first = spec.runs()[0]
    lock = out / "runs" / f"{first.run_id}.lock"
    lock.parent.mkdir(parents=True)
    lock.write_bytes(b"\x00\xffnot a lock")
    start = time.monotonic()
    with pytest.raises(ExperimentError) as caught:  # with wait=True: was a wait of STALE_AFTER_S (10 minutes)
        run_experiment(spec, out, workers=0, progress=False)
    assert time.monotonic() - start < 60
    assert caught.value.failures == {
        first.run_id: f"{lock}: does not read as a lock (12 bytes, not its JSON), so it is not a lock a runner keeps "
        "(they are whole JSON); delete it if no sb3-mprs command is running on this folder, and rerun"
    }
    assert is_finished(out, spec.runs()[1]) and lock.read_bytes() == b"\x00\xffnot a lock"  # the others ran; kept


def test_a_marker_that_is_a_folder_is_a_damaged_run_not_silence(finished):
    spec, out, by_run = finished
    damaged_id, whole_id = list(by_run)
    folder = out / "runs" / damaged_id
    (folder / MARKER).unlink()
    (folder / MARKER).mkdir()  # a done.json that is a folder: was taken for a run not yet done, without a word
    problem = f"{MARKER} is not a file (a folder or a broken link)"
    assert damage(folder) == problem
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("default")
        rows = collect(spec, out)  # what --report-only does
    assert damaged_lines(record) == [damaged_line(folder, problem)]  # one line naming the run and the file
    assert {r["run_id"] for r in rows} == {whole_id}
    with pytest.warns(DamagedRunWarning, match=r"done.json is not a file"):
        result = run_experiment(spec, out, workers=0, progress=False)
    assert result.executed == [damaged_id] and is_finished(out, spec.runs()[0])
    (kept,) = (out / "runs").glob(f"{damaged_id}{DAMAGED_SUFFIX}*")  # set aside, as every damaged run
    assert (kept / MARKER).is_dir()


def test_an_experiment_json_that_is_a_folder_is_named_before_any_run(finished):
    from sb3_mprs.experiments.runner.resume import experiment_notes

    spec, out, by_run = finished
    first = next(iter(by_run))
    shutil.rmtree(out / "runs" / first)  # a run to do: it must not run before the summary fails to be written
    info = out / spec.name / "experiment.json"
    info.unlink()
    info.mkdir()  # was silent (experiment_notes asked is_file()), and failed only when written, after the runs
    message = rf"{info} is a folder, where the experiment {spec.name} writes its experiment.json file; move or delete"
    with pytest.raises(IsADirectoryError, match=message):
        run_experiment(spec, out, workers=0, progress=False)
    assert not (out / "runs" / first).exists() and not list((out / "runs").glob(f"{first}*"))
    with pytest.raises(IsADirectoryError, match=message):
        collect(spec, out)  # what --report-only does first
    with pytest.raises(IsADirectoryError, match=rf"{info} is a folder, .* move or delete it"):
        experiment_notes(info)
    assert info.is_dir() and not list(info.iterdir())


def test_a_recorded_spec_of_another_run_is_named_by_its_first_differences(tmp_path):
    from sb3_mprs.experiments.runner import check_recorded_spec
    from sb3_mprs.experiments.spec.differences import first_differences, spec_differences

    recorded = experiment("table3", **TINY).runs()[0]
    other = experiment("table3", **{**TINY, "env_overrides": {"grid_size": 8}, "budget": 4096, "eval_every": 2048})
    spec = other.runs()[1]
    (tmp_path / SPEC).write_text(json.dumps(recorded.record()))
    diff = spec_differences(recorded.record(), spec)
    assert len("; ".join(diff)) > 1000  # the whole diff (the resolved world among it) was the message
    with pytest.raises(ValueError) as caught:
        check_recorded_spec(tmp_path, spec)
    message = str(caught.value)
    assert len(message) < 500 and "\n" not in message, message
    assert f"({first_differences(diff)}): the folder was made by another version" in message
    assert message.startswith(f"{tmp_path / SPEC} records another spec than this run's (seed: 0 -> 1; budget: ")
    assert re.search(r"; and \d+ more\): .*delete ", message)
