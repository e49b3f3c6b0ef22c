"""Run locks: a claimed run is left to its owner, a dead owner's run is taken over, two runners share the work."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sb3_mprs.experiments import experiment, is_finished, run_dir, run_experiment
from sb3_mprs.experiments import lock as lock_mod
from sb3_mprs.experiments import runner as runner_mod
from sb3_mprs.experiments.lock import Claimed, Owner, RunLock, holder, read_owner, stale_reason
from sb3_mprs.experiments.metrics import ROW_TYPES
from sb3_mprs.experiments.storage import read_rows

SB3_MPRS = str(Path(sys.executable).with_name("sb3-mprs"))


def _dead_pid() -> int:
    """The pid of a process that has exited and been reaped."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _write_lock(path: Path, pid: int, host: str | None = None, age: float = 0.0) -> Owner:
    owner = Owner(pid=pid, host=host or socket.gethostname(), started=time.time() - age, token="deadbeef")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(owner.__dict__))
    os.utime(path, (time.time() - age, time.time() - age))
    return owner


# ------------------------------------------------------------------------------ the lock file
def test_a_held_lock_refuses_a_second_claim_and_names_its_owner(tmp_path):
    path = tmp_path / "run.lock"
    with RunLock(path, heartbeat=0) as first:
        assert read_owner(path) == first.owner and holder(path) == first.owner
        with pytest.raises(Claimed, match=rf"held by pid {os.getpid()} on {re.escape(socket.gethostname())}"):
            RunLock(path).acquire()
    assert not path.exists() and holder(path) is None
    RunLock(path).acquire().release()  # free again


def test_a_dead_owners_lock_is_taken_over(tmp_path):
    path = tmp_path / "run.lock"
    pid = _dead_pid()
    _write_lock(path, pid)
    reason = stale_reason(read_owner(path), path.stat().st_mtime)
    assert reason == f"its owner (pid {pid} on {socket.gethostname()}) is gone"
    assert holder(path) is None
    lock = RunLock(path, heartbeat=0).acquire()
    assert lock.took_over is not None and f"pid {pid}" in lock.took_over
    assert read_owner(path) == lock.owner
    lock.release()


def test_another_hosts_lock_is_stale_only_without_heartbeat(tmp_path):
    path = tmp_path / "run.lock"
    _write_lock(path, 1, host="elsewhere.example", age=10.0)  # pid 1 lives here, but the host differs
    with pytest.raises(Claimed, match="pid 1 on elsewhere.example"):
        RunLock(path, stale_after=60).acquire()
    lock = RunLock(path, heartbeat=0, stale_after=5).acquire()  # its heartbeat (10 s old) is too old
    assert lock.took_over is not None and "no heartbeat for 10 s" in lock.took_over
    lock.release()


def test_heartbeat_keeps_a_lock_fresh_and_release_spares_a_successor(tmp_path):
    path = tmp_path / "run.lock"
    lock = RunLock(path, heartbeat=0.05, stale_after=0.5).acquire()
    os.utime(path, (time.time() - 100, time.time() - 100))
    time.sleep(0.3)
    assert time.time() - path.stat().st_mtime < 1  # touched again
    assert holder(path, stale_after=0.5) == lock.owner
    # another runner took it over (as if it had judged it stale): this owner no longer owns it ...
    _write_lock(path, os.getpid())
    assert not lock.owned()
    lock.release()  # ... and leaves the successor's lock alone
    assert read_owner(path) is not None and read_owner(path).token == "deadbeef"


def test_lock_arguments_are_checked(tmp_path):
    with pytest.raises(ValueError, match=r"RunLock.stale_after must be a finite number in \(0, inf\), got 0"):
        RunLock(tmp_path / "x.lock", stale_after=0)
    with pytest.raises(TypeError, match="RunLock.heartbeat"):
        RunLock(tmp_path / "x.lock", heartbeat="often")


# ------------------------------------------------------------------------------ the runner
def _heuristics():
    return experiment(
        "table3",
        methods=("scanline", "random"),
        seeds=1,
        eval_episodes=1,
        scenarios=("2v3",),
        env_overrides={"grid_size": 6},
    )


def test_runner_redoes_a_dead_runners_claimed_run(tmp_path):
    spec = _heuristics()
    dead, alive = spec.runs()
    folder = run_dir(tmp_path, dead)
    _write_lock(runner_mod.lock_path(tmp_path, dead), _dead_pid())
    (folder.with_name(folder.name + ".partial")).mkdir(parents=True)  # what it left behind
    (folder.with_name(folder.name + ".partial") / "junk").write_text("half a run")
    result = run_experiment(spec, tmp_path, workers=0, progress=False)
    assert sorted(result.executed) == sorted([dead.run_id, alive.run_id])
    assert is_finished(tmp_path, dead) and not (folder / "junk").exists()
    assert not list((tmp_path / "runs").glob("*.lock")) and not list((tmp_path / "runs").glob("*.partial"))


def test_runner_leaves_a_live_runners_run_or_waits_for_it(monkeypatch, tmp_path):
    monkeypatch.setattr(runner_mod.grid, "POLL_S", 0.05)
    spec = _heuristics()
    held, free = spec.runs()
    other = RunLock(runner_mod.lock_path(tmp_path, held), heartbeat=0).acquire()  # a live "other runner"
    result = run_experiment(spec, tmp_path, workers=0, progress=False, wait=False)
    assert result.executed == [free.run_id] and list(result.pending) == [held.run_id]
    assert f"pid {os.getpid()}" in result.pending[held.run_id]
    assert {r["run_id"] for r in result.rows} == {free.run_id}
    info = json.loads((tmp_path / "table3" / "experiment.json").read_text())
    assert info["pending"] == [held.run_id] and info["failed"] == {}
    # waiting: the other runner finishes the run while this one polls -> its rows, executed by nobody here
    lines: list[str] = []

    def finish() -> None:
        time.sleep(0.3)
        other.release()
        runner_mod.claim_and_run(held, tmp_path)

    other.release()
    other = RunLock(runner_mod.lock_path(tmp_path, held), heartbeat=0).acquire()
    thread = threading.Thread(target=finish)
    thread.start()
    result = run_experiment(spec, tmp_path, workers=0, progress=False, on_wait=lines.append)
    thread.join()
    assert result.executed in ([], [held.run_id])  # the other finished it, or it was released first and redone here
    assert {r["run_id"] for r in result.rows} == {held.run_id, free.run_id} and result.pending == {}
    assert lines and held.run_id in lines[0] and "waiting for 1 run(s)" in lines[0]


# ------------------------------------------------------------------------------ two real runners
TINY_REPRODUCE = [
    "reproduce",
    "table5",
    "--methods",
    "none",
    "scanline",
    "--seeds",
    "0",
    "1",
    "--budget",
    "512",
    "--n-envs",
    "1",
    "--eval-every",
    "512",
    "--eval-episodes",
    "1",
    "--env",
    "grid_size=6",
    "--workers",
    "0",
    "--no-report",
    "--no-progress",
]
N_RUNS = 4


def _start(out: Path) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(
        [SB3_MPRS, *TINY_REPRODUCE, "--out-dir", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _counts(stdout: str) -> tuple[int, int]:
    """``(executed, by another runner)`` from reproduce's summary line."""
    match = re.search(r"(\d+) run\(s\) executed, (?:(\d+) by another runner, )?", stdout)
    assert match, stdout
    return int(match.group(1)), int(match.group(2) or 0)


def _rows(out: Path) -> list[dict]:
    return read_rows(out / "table5" / "results.csv", ROW_TYPES)


@pytest.fixture(scope="module")
def one_runner(tmp_path_factory):
    out = tmp_path_factory.mktemp("one")
    proc = _start(out)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert _counts(stdout) == (N_RUNS, 0)
    return _rows(out)


def test_two_runners_train_every_run_once_with_the_same_rows(one_runner, tmp_path):
    procs = [_start(tmp_path), _start(tmp_path)]
    outputs = [p.communicate(timeout=300) for p in procs]
    for proc, (_, stderr) in zip(procs, outputs, strict=True):
        assert proc.returncode == 0, stderr
        assert "Traceback" not in stderr and ".partial" not in stderr, stderr  # SB3 saw no folder vanish
    counts = [_counts(stdout) for stdout, _ in outputs]
    assert sum(executed for executed, _ in counts) == N_RUNS, outputs  # each run trained once
    assert all(executed + by_others == N_RUNS for executed, by_others in counts), outputs
    markers = list((tmp_path / "runs").glob("*/done.json"))
    assert len(markers) == N_RUNS
    assert not list((tmp_path / "runs").glob("*.lock")) and not list((tmp_path / "runs").glob("*.partial"))
    assert _rows(tmp_path) == one_runner


def test_a_sigkilled_runners_claimed_run_is_finished_by_the_survivor(one_runner, tmp_path):
    victim, survivor = _start(tmp_path), _start(tmp_path)
    runs = tmp_path / "runs"
    deadline = time.time() + 120
    while time.time() < deadline:  # kill the victim while it holds a learned run's lock (mid-training)
        owners = {p.name: read_owner(p) for p in runs.glob("none-*.lock")} if runs.is_dir() else {}
        if any(o is not None and o.pid == victim.pid for o in owners.values()):
            break
        time.sleep(0.05)
    else:
        pytest.fail("the victim never claimed a run")
    victim.send_signal(signal.SIGKILL)
    victim.wait()
    stdout, stderr = survivor.communicate(timeout=300)
    assert survivor.returncode == 0, stderr
    executed, _ = _counts(stdout)
    assert executed >= 1
    assert len(list(runs.glob("*/done.json"))) == N_RUNS
    assert not list(runs.glob("*.lock")) and not list(runs.glob("*.partial"))
    assert _rows(tmp_path) == one_runner


def test_lock_module_constants():
    assert lock_mod.STALE_AFTER_S > 10 * lock_mod.HEARTBEAT_S > 0


# ------------------------------------------------------------------------------ a lock that is no runner's
def test_a_lock_that_cannot_be_read_is_named_at_once_not_waited_for(monkeypatch, tmp_path):
    """chmod 000 as another user (the tests run as root, who reads anything): the read fails."""
    path = tmp_path / "run.lock"
    _write_lock(path, os.getpid())  # a live owner's, were it readable
    real = Path.read_bytes

    def denied(self: Path) -> bytes:
        if self == path:
            raise PermissionError(13, "Permission denied", str(self))
        return real(self)

    monkeypatch.setattr(Path, "read_bytes", denied)
    with pytest.raises(lock_mod.UnreadableLock) as caught:
        RunLock(path, heartbeat=0).acquire()
    assert str(caught.value) == (
        f"{path}: cannot be read (PermissionError: Permission denied), so it is not a lock a runner keeps (they are "
        "whole JSON); delete it if no sb3-mprs command is running on this folder, and rerun"
    )
    assert holder(path) is None  # no evidence of a live runner: the waiting loop stops waiting for it
    assert path.exists()  # left for the user: nothing proves that no runner made it


@pytest.mark.parametrize(
    ("content", "problem"),
    [(b"\x00\xff\xfe", "does not read as a lock (3 bytes, not its JSON)"), (b'{"pid": 1}', "does not read as a lock")],
)
def test_a_lock_that_does_not_parse_is_named_at_once_unless_its_age_makes_it_stale(tmp_path, content, problem):
    path = tmp_path / "run.lock"
    path.write_bytes(content)
    with pytest.raises(lock_mod.UnreadableLock, match=re.escape(f"{path}: {problem}")):
        RunLock(path, heartbeat=0).acquire()
    assert holder(path) is None and path.read_bytes() == content
    old = time.time() - lock_mod.STALE_AFTER_S - 60
    os.utime(path, (old, old))  # no heartbeat for longer than any live runner's: stale, taken over as before
    with RunLock(path, heartbeat=0) as lock:
        assert lock.took_over is not None and "no heartbeat" in lock.took_over


def test_an_empty_lock_of_an_instant_is_being_written_and_later_named(tmp_path):
    path = tmp_path / "run.lock"
    path.write_bytes(b"")  # O_EXCL creates the file before its content (filesystems without hard links)
    with pytest.raises(Claimed, match="an owner whose lock is still being written"):
        RunLock(path, heartbeat=0).acquire()
    assert holder(path) is not None and holder(path).pid == -1
    past = time.time() - lock_mod.WRITING_S - 1
    os.utime(path, (past, past))
    with pytest.raises(lock_mod.UnreadableLock, match=re.escape(f"{path}: is empty, so it is not a lock")):
        RunLock(path, heartbeat=0).acquire()


def test_train_names_an_unreadable_lock_of_its_out_dir_as_a_usage_error(tmp_path, capsys):
    from sb3_mprs.cli import TRAIN_LOCK, main

    (tmp_path / TRAIN_LOCK).write_bytes(b"\x00binary")
    argv = ["train", "--method", "none", "--scenario", "2v3", "--env", "grid_size=6", "--budget", "64"]
    assert main([*argv, "--no-progress", "--out-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert f"{tmp_path / TRAIN_LOCK}: does not read as a lock" in err and "delete it if no sb3-mprs command" in err
    assert not (tmp_path / "spec.json").exists()
