"""Odd entries where a run's files go, and fields no check read (issue 28).

A file or a looping link at a run folder's name or at its ``.partial``'s made the run fail at its final rename
after it had been trained again, on every reproduce; a lock that is a folder was waited for forever, its waiting
line printed again and again; a trajectory file that parses but is no trajectory stopped the whole report; a
``done.json`` whose ``seconds`` is NaN printed "took nan min".  Each is one line naming the entry, and nothing is
deleted.
"""

from __future__ import annotations

import json
import os
import socket
import time
import warnings

import pytest
from test_verified_runs import TINY  # the same two heuristic runs on a tiny world

from sb3_mprs.experiments import experiment
from sb3_mprs.experiments.runner import (
    DAMAGED_SUFFIX,
    MARKER,
    PARTIAL_SUFFIX,
    DamagedRunWarning,
    ExperimentError,
    checksums,
    collect,
    damage,
    is_finished,
    odd_entry,
    run_dir,
    run_experiment,
)
from sb3_mprs.experiments.trajectory import TRAJECTORY


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    spec = experiment("table3", **TINY)
    out = tmp_path_factory.mktemp("made")
    run_experiment(spec, out, workers=0, progress=False)
    return spec, out


@pytest.fixture
def finished(made, tmp_path):
    """A copy of :func:`made`: (spec, out_dir, the first run, the other run's id)."""
    import shutil

    spec, out = made
    shutil.copytree(out, tmp_path / "out", symlinks=True)
    first, other = spec.runs()
    return spec, tmp_path / "out", first, other.run_id


def damaged_lines(record) -> list[str]:
    return [str(w.message) for w in record if issubclass(w.category, DamagedRunWarning)]


def no_work_while(final, monkeypatch):
    """Make the run's work check that nothing odd is left at ``final`` or its ``.partial`` when it starts."""
    import sb3_mprs.experiments.runner.run as run_module

    execute = run_module.execute
    seen: list[bool] = []

    def checked(spec, directory, *args, **kwargs):
        seen.append(odd_entry(final) is None and directory.is_dir() and not directory.is_symlink())
        return execute(spec, directory, *args, **kwargs)

    monkeypatch.setattr(run_module, "execute", checked)
    return seen


@pytest.mark.parametrize("what", ["loop", "broken", "file"])
def test_an_odd_entry_at_a_runs_name_is_reported_set_aside_and_the_run_redone(finished, monkeypatch, what):
    spec, out, first, other = finished
    final = run_dir(out, first)
    import shutil

    shutil.rmtree(final)
    if what == "loop":
        final.symlink_to(final.name)
    elif what == "broken":
        final.symlink_to("nowhere")
    else:
        final.write_text("mine")
    problem = odd_entry(final)
    assert problem is not None and problem.startswith(f"{final.name} is ")
    with warnings.catch_warnings(record=True) as record:  # what --report-only does: was "not finished yet" alone
        warnings.simplefilter("default")
        rows = collect(spec, out)
    lines = damaged_lines(record)
    assert len(lines) == 1 and lines[0].startswith(f"damaged run {final}: {problem}; not taken as finished")
    assert {r["run_id"] for r in rows} == {other}
    seen = no_work_while(final, monkeypatch)
    with pytest.warns(DamagedRunWarning, match="not a run folder"):  # was NotADirectoryError after the work
        result = run_experiment(spec, out, workers=0, progress=False)
    assert result.executed == [first.run_id] and seen == [True] and is_finished(out, first)
    kept = list((out / "runs").glob(f"{first.run_id}{DAMAGED_SUFFIX}*"))
    assert len(kept) == 1  # set aside, not deleted
    if what == "file":
        assert kept[0].read_text() == "mine"
    else:
        assert kept[0].is_symlink()


def test_an_odd_entry_is_left_as_it_is_with_keep_damaged(finished):
    spec, out, first, other = finished
    import shutil

    final = run_dir(out, first)
    shutil.rmtree(final)
    final.symlink_to(final.name)
    with pytest.warns(DamagedRunWarning, match="symbolic link that loops"):
        result = run_experiment(spec, out, workers=0, progress=False, keep_damaged=True)
    assert result.executed == [] and first.run_id in result.skipped and final.is_symlink()


@pytest.mark.parametrize("what", ["file", "loop", "link to a folder"])
def test_an_odd_partial_is_set_aside_before_the_run_starts(finished, monkeypatch, tmp_path, what):
    spec, out, first, _ = finished
    import shutil

    shutil.rmtree(run_dir(out, first))
    staging = run_dir(out, first).with_name(first.run_id + PARTIAL_SUFFIX)
    if what == "file":
        staging.write_text("x")
    elif what == "loop":
        staging.symlink_to(staging.name)
    else:
        (tmp_path / "elsewhere").mkdir()
        (tmp_path / "elsewhere" / "mine.txt").write_text("mine")
        staging.symlink_to(tmp_path / "elsewhere")
    seen = no_work_while(run_dir(out, first), monkeypatch)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("default")
        result = run_experiment(spec, out, workers=0, progress=False)  # was NotADirectoryError, on every rerun
    lines = damaged_lines(record)
    assert len(lines) == 1 and lines[0].startswith(f"{staging}: {staging.name} is ")
    assert "kept as" in lines[0] and "nothing was deleted" in lines[0]
    assert result.executed == [first.run_id] and seen == [True] and is_finished(out, first)
    kept = list((out / "runs").glob(f"{staging.name}{DAMAGED_SUFFIX}*"))
    assert len(kept) == 1
    if what == "link to a folder":
        assert (tmp_path / "elsewhere" / "mine.txt").read_text() == "mine"  # its target untouched


def test_a_lock_that_is_a_folder_fails_the_run_at_once_naming_it(tmp_path):
    spec = experiment("table3", **TINY)
    out = tmp_path / "out"
    first = spec.runs()[0]
    lock = out / "runs" / f"{first.run_id}.lock"
    lock.mkdir(parents=True)
    lines: list[str] = []
    start = time.monotonic()
    with pytest.raises(ExperimentError) as caught:  # was a wait without end, its line printed again and again
        run_experiment(spec, out, workers=0, progress=False, on_wait=lines.append)
    assert time.monotonic() - start < 60 and lines == []
    assert caught.value.failures == {
        first.run_id: f"{lock}: is a folder, not a lock file, so it is not a lock a runner keeps (they are whole "
        "JSON); delete it if no sb3-mprs command is running on this folder, and rerun"
    }
    assert lock.is_dir() and is_finished(out, spec.runs()[1])  # left as it is; the other run ran


def test_the_waiting_line_is_printed_once_however_often_a_held_run_is_tried(tmp_path, monkeypatch):
    """A run that looks free to the waiting loop but is claimed again when a worker gets to it was tried again
    with a new waiting line each time (thousands of lines); the line is said once."""
    import sb3_mprs.experiments.runner.grid as grid

    spec = experiment("table3", **TINY)
    out = tmp_path / "out"
    first = spec.runs()[0]
    lock = out / "runs" / f"{first.run_id}.lock"
    lock.parent.mkdir(parents=True)
    owner = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time(), "token": "another"}
    lock.write_text(json.dumps(owner))  # a live runner's claim (this process, another claim)
    looks: list[str] = []

    def holder(path, *args, **kwargs):  # free to look at, held when claimed: the race, five times
        looks.append(str(path))
        if len(looks) >= 5:
            lock.unlink(missing_ok=True)  # the other runner gave it up
        return None

    monkeypatch.setattr(grid, "holder", holder)
    lines: list[str] = []
    result = run_experiment(spec, out, workers=0, progress=False, on_wait=lines.append)
    assert len(looks) == 5 and first.run_id in result.executed and is_finished(out, first)
    assert len(lines) == 1 and lines[0].startswith("waiting for 1 run(s) that other runners hold: ")


@pytest.mark.parametrize(("edit", "problem"), [({}, "is not a trajectory file"), ("actions", "actions must be")])
def test_a_trajectory_that_parses_but_is_none_is_a_note_not_a_failed_report(finished, tmp_path, edit, problem):
    from sb3_mprs.experiments.report import write_report

    spec, out, first, _ = finished
    folder = run_dir(out, first)
    path = folder / TRAJECTORY
    if edit == "actions":
        recorded = json.loads(path.read_text())
        recorded["actions"][0] = [9] * len(recorded["actions"][0])
        path.write_text(json.dumps(recorded))
    else:
        path.write_text(json.dumps(edit))
    marker = folder / MARKER
    marker.write_text(json.dumps({**json.loads(marker.read_text()), **checksums(folder)}))  # "fixed" by hand
    assert damage(folder) is None
    text = write_report(spec, out, tmp_path / "rep").read_text()  # was ValueError through the catch-all
    notes = [line for line in text.splitlines() if line.startswith("- trajectories: Scanline: ")]
    assert len(notes) == 1 and "not drawn (" in notes[0] and f"{path}: {problem}" in notes[0]
    assert "| Scanline | " in text


@pytest.mark.parametrize("seconds", [float("nan"), float("inf"), "fast", -1.0, True, None])
def test_a_run_time_that_is_no_number_is_damage_of_done_json_never_nan_in_a_report(finished, tmp_path, seconds):
    from sb3_mprs.experiments.report import write_report

    spec, out, first, other = finished
    marker = run_dir(out, first) / MARKER
    marker.write_text(json.dumps({**json.loads(marker.read_text()), "seconds": seconds}))
    problem = f"{MARKER} records seconds={seconds!r}, not a run time (a finite number of seconds >= 0)"
    assert damage(marker.parent) == problem
    with pytest.warns(DamagedRunWarning, match=r"records seconds="):
        text = write_report(spec, out, tmp_path / "rep", trajectories=False).read_text()
    compute = [line for line in text.splitlines() if line.startswith("- compute: ")]
    assert compute and compute[0].startswith("- compute: 1 finished runs took ") and "nan" not in compute[0]


@pytest.mark.parametrize("earlier", [float("nan"), "fast", -1.0, True])
def test_an_earlier_attempts_time_that_is_no_number_is_damage_of_done_json(finished, earlier):
    _, out, first, _ = finished
    marker = run_dir(out, first) / MARKER
    recorded = json.loads(marker.read_text())
    marker.write_text(json.dumps({**recorded, "earlier_seconds": None}))  # unknown: a resume before the record
    assert damage(marker.parent) is None
    marker.write_text(json.dumps({**recorded, "earlier_seconds": earlier}))
    assert damage(marker.parent) == (
        f"{MARKER} records earlier_seconds={earlier!r}, not a run time (a finite number of seconds >= 0 or null)"
    )
