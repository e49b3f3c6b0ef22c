"""Resuming a learned run inside itself: checkpoints, a run killed (SIGKILL) and resumed, Ray retrying a dead worker.

The claim pinned here: a run killed at any point after a checkpoint and resumed gives the very
``results.csv`` (compared byte for byte) of the same spec run in one go, on CPU with one torch thread.
"""

from __future__ import annotations

import dataclasses
import json
import pickle
import random
import shutil
import signal
import subprocess
import sys
import time

import pytest
import torch

from sb3_mprs.experiments import checkpoint, experiment, methods, progress_log, run_dir, run_experiment, run_one
from sb3_mprs.experiments import runner as runner_mod
from sb3_mprs.experiments.checkpoint import CheckpointCallback, default_every, listing, resolve_every
from sb3_mprs.experiments.storage import read_rows

torch.set_num_threads(1)

EVERY = 512
"""Agent-steps between checkpoints (and evaluations) of the test run: two rollouts of 256."""

EXPERIMENT = experiment(
    "table3",
    methods=("mprs",),
    seeds=1,
    budget=3072,
    eval_every=EVERY,
    eval_episodes=2,
    n_envs=2,
    scenarios=("2v3",),
    env_overrides={"grid_size": 6},
    algo_overrides={"n_steps": 64, "batch_size": 128},
    shaping_overrides={"warmup_rollouts": 2},
)
"""One MPRS run (2 UAVs, 6 x 6 map): 12 rollouts of 256 agent-steps, shaped from the third, so the
fusion weights, the shaping potentials and the optimiser all carry state across a checkpoint."""
(SPEC,) = EXPERIMENT.runs()
POINTS = list(range(0, SPEC.budget + 1, EVERY))
"""Its evaluation points; checkpoints at each one but the first and the last."""


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """The run in one go, through the runner's folder protocol (checkpoints written, then deleted)."""
    out = tmp_path_factory.mktemp("uninterrupted")
    rows = run_one(SPEC, out, checkpoint_every=EVERY)
    final = run_dir(out, SPEC)
    return out, rows, (final / "results.csv").read_bytes()


@pytest.fixture(scope="module")
def with_checkpoints(tmp_path_factory):
    """The run in one go in a bare folder (``execute``): its last :data:`~checkpoint.KEEP` checkpoints stay."""
    folder = tmp_path_factory.mktemp("with_checkpoints")
    rows = runner_mod.execute(SPEC, folder, checkpoint_every=EVERY, keep_checkpoints=True)
    return folder, rows


def test_default_interval_is_a_fraction_of_the_budget_on_evaluation_points():
    spec = dataclasses.replace(SPEC, budget=5_000_000, eval_every=50_000)
    assert default_every(spec) == 250_000  # a twentieth, a multiple of eval_every
    assert default_every(dataclasses.replace(SPEC, budget=5_000_000, eval_every=300_000)) == 300_000
    assert default_every(dataclasses.replace(SPEC, budget=1000, eval_every=0)) == 50
    assert resolve_every(SPEC, 0) == 0 and resolve_every(SPEC, None) == default_every(SPEC)
    with pytest.raises(ValueError, match=r"checkpoint_every must be an int in \[0, inf\), got -1"):
        resolve_every(SPEC, -1)
    with pytest.raises(ValueError, match="checkpoint_every"):
        run_experiment(EXPERIMENT, "unused", checkpoint_every=-5, progress=False)


def test_finished_run_keeps_no_checkpoint_and_records_no_resume(uninterrupted):
    out, rows, _ = uninterrupted
    final = run_dir(out, SPEC)
    assert [r["timesteps"] for r in rows] == POINTS
    assert not (final / checkpoint.FOLDER).exists() and not list(final.rglob("*.pkl"))
    assert not (final / progress_log.PLAIN).exists() and (final / progress_log.COMPRESSED).is_file()
    done = json.loads((final / "done.json").read_text())
    assert done["resumed_from"] == [] and done["earlier_seconds"] == 0.0 and done["seconds"] > 0


def test_checkpoints_are_pruned_to_the_newest(with_checkpoints):
    folder, _ = with_checkpoints
    # checkpoints at every evaluation point from 512 to 2560; the last KEEP stay, no temporary file
    assert [c.timesteps for c in listing(folder)] == POINTS[1:-1][-checkpoint.KEEP :]
    assert sorted(p.name for p in (folder / checkpoint.FOLDER).iterdir()) == [
        f"ckpt-{t:012d}.pkl" for t in POINTS[1:-1][-checkpoint.KEEP :]
    ]


def test_no_checkpoints_with_zero_interval(tmp_path):
    small = dataclasses.replace(SPEC, method="none", budget=512, shaping_overrides={})  # 2 rollouts, no shaping
    runner_mod.execute(small, tmp_path, checkpoint_every=0, keep_checkpoints=True)
    assert listing(tmp_path) == [] and not (tmp_path / checkpoint.FOLDER).exists()
    runner_mod.execute(small, tmp_path, checkpoint_every=256)  # deleted at the end by default
    assert not (tmp_path / checkpoint.FOLDER).exists()


def test_resume_in_process_reproduces_the_uninterrupted_run(with_checkpoints, uninterrupted, tmp_path):
    folder, rows = with_checkpoints
    _, _, csv_bytes = uninterrupted
    assert rows == uninterrupted[1]  # the two uninterrupted runs agree (checkpointing changes nothing)
    start = listing(folder)[0]  # resume from the older of the two kept checkpoints
    (tmp_path / checkpoint.FOLDER).mkdir()
    shutil.copy(start.path, tmp_path / checkpoint.FOLDER / start.path.name)
    before = time.perf_counter()
    resumed = runner_mod.execute(SPEC, tmp_path, checkpoint_every=EVERY, keep_checkpoints=True)
    took = time.perf_counter() - before
    assert checkpoint.resumed_from(tmp_path) == [start.timesteps]
    # the earlier attempt's training time up to the checkpoint is carried over; the resumed one's newest
    # checkpoint holds that plus its own (less than the whole resumed attempt)
    with open(start.path, "rb") as fh:
        at_start = pickle.load(fh)["seconds"]
    assert checkpoint.earlier_seconds(tmp_path) == at_start > 0
    with open(listing(tmp_path)[-1].path, "rb") as fh:
        at_newest = pickle.load(fh)["seconds"]
    assert at_start < at_newest < at_start + took
    assert resumed == rows  # every evaluation row, exactly (those before the checkpoint restored)
    assert (tmp_path / "results.csv").read_bytes() == csv_bytes
    assert (tmp_path / "trajectory.json").read_bytes() == (folder / "trajectory.json").read_bytes()
    # the final networks and optimiser state are the same tensors
    first, second = methods.load_model(folder / "model.zip"), methods.load_model(tmp_path / "model.zip")
    for (name, a), b in zip(first.policy.state_dict().items(), second.policy.state_dict().values(), strict=True):
        assert torch.equal(a, b), name
    assert repr(first.policy.optimizer.state_dict()) == repr(second.policy.optimizer.state_dict())
    assert first.fusion_state.updates == second.fusion_state.updates > 0
    # progress.csv keeps the rows before the checkpoint; the training statistics match row for row
    full = read_rows(folder / "progress.csv", {})
    again = read_rows(tmp_path / "progress.csv", {})
    assert [r["time/total_timesteps"] for r in again] == [r["time/total_timesteps"] for r in full]
    for key in [k for k in full[0] if k.startswith("train/") or k == "rollout/ep_rew_mean"]:
        assert [r[key] for r in again] == [r[key] for r in full], key


def test_resumed_run_with_a_final_evaluation_gives_the_same_results(uninterrupted, tmp_path):
    """The final evaluation (after training, not checkpointed) is redone by the resumed run: the same bytes."""
    spec = SPEC.replace(final_eval_episodes=4)
    whole = tmp_path / "whole"
    rows = runner_mod.execute(spec, whole, checkpoint_every=EVERY, keep_checkpoints=True)
    assert [(r["timesteps"], r["n_episodes"]) for r in rows] == [(t, 2) for t in POINTS] + [(SPEC.budget, 4)]
    # training and the periodic evaluations are those of the run without a final evaluation
    assert [{**r, "run_id": None} for r in rows[:-1]] == [{**r, "run_id": None} for r in uninterrupted[1]]
    start = listing(whole)[0]
    resumed_dir = tmp_path / "resumed"
    (resumed_dir / checkpoint.FOLDER).mkdir(parents=True)
    shutil.copy(start.path, resumed_dir / checkpoint.FOLDER / start.path.name)
    resumed = runner_mod.execute(spec, resumed_dir, checkpoint_every=EVERY, keep_checkpoints=True)
    assert checkpoint.resumed_from(resumed_dir) == [start.timesteps]
    assert resumed == rows
    assert (resumed_dir / "results.csv").read_bytes() == (whole / "results.csv").read_bytes()
    assert (resumed_dir / "trajectory.json").read_bytes() == (whole / "trajectory.json").read_bytes()


def test_a_run_resumed_from_a_checkpoint_without_its_time_says_it_counts_its_last_attempt(with_checkpoints, tmp_path):
    """A checkpoint written before the run time was recorded: the run resumes, its earlier time is unknown."""
    from sb3_mprs.experiments.report.header import compute_line

    folder, rows = with_checkpoints
    start = listing(folder)[0]
    with open(start.path, "rb") as fh:
        state = pickle.load(fh)
    del state["seconds"]
    staging = run_dir(tmp_path, SPEC).with_name(SPEC.run_id + runner_mod.PARTIAL_SUFFIX)
    (staging / checkpoint.FOLDER).mkdir(parents=True)
    with open(staging / checkpoint.FOLDER / start.path.name, "wb") as fh:
        pickle.dump(state, fh)
    shutil.copy(folder / "spec.json", staging / "spec.json")
    assert run_one(SPEC, tmp_path, checkpoint_every=EVERY) == rows
    done = json.loads((run_dir(tmp_path, SPEC) / "done.json").read_text())
    assert done["resumed_from"] == [start.timesteps] and done["earlier_seconds"] is None and done["seconds"] > 0
    line = compute_line(tmp_path, {SPEC.run_id: SPEC}, set())
    assert line.startswith("- compute: 1 finished runs took")
    assert line.endswith(
        "1 of them resumed from a checkpoint written before the earlier attempts' time was recorded, "
        "and count their last attempt only (an undercount)"
    )


def test_checkpoint_of_another_spec_is_not_resumed(with_checkpoints, tmp_path):
    folder, _ = with_checkpoints
    other = dataclasses.replace(SPEC, seed=1)
    (tmp_path / checkpoint.FOLDER).mkdir()
    newest = listing(folder)[-1]
    shutil.copy(newest.path, tmp_path / checkpoint.FOLDER / newest.path.name)
    with pytest.warns(UserWarning, match="records another spec"):
        assert checkpoint.find(tmp_path, other) is None
    (tmp_path / checkpoint.FOLDER / "ckpt-000000009999.pkl").write_bytes(b"not a pickle")
    with pytest.warns(UserWarning, match="cannot be read"):
        found = checkpoint.find(tmp_path, SPEC)  # the unreadable newest is skipped, the older one resumes
    assert found is not None and found.timesteps == newest.timesteps


_TRAIN = """
import json, sys
import torch
torch.set_num_threads(1)
from sb3_mprs.experiments import run_one
from sb3_mprs.experiments.spec import RunSpec
run_one(RunSpec.from_dict(json.loads(sys.argv[1])), sys.argv[2], checkpoint_every=int(sys.argv[3]))
"""


def test_run_killed_after_a_checkpoint_resumes_to_the_same_results(uninterrupted, tmp_path):
    _, _, csv_bytes = uninterrupted
    staging = run_dir(tmp_path, SPEC).with_name(SPEC.run_id + runner_mod.PARTIAL_SUFFIX)
    launched = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-c", _TRAIN, json.dumps(SPEC.to_dict()), str(tmp_path), str(EVERY)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not listing(staging) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert listing(staging), "the run wrote no checkpoint"
        delay = random.uniform(0.0, 0.5)  # a random point after the first checkpoint, before the end
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        killed_after = time.perf_counter() - launched
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL, f"the run ended before the kill ({delay:.2f} s after): {err}"
    left = listing(staging)
    assert left and not run_dir(tmp_path, SPEC).exists()
    rows = run_one(SPEC, tmp_path, checkpoint_every=EVERY)  # claims the dead run's lock and resumes it
    final = run_dir(tmp_path, SPEC)
    assert (final / "results.csv").read_bytes() == csv_bytes, f"killed {delay:.2f} s after the first checkpoint"
    assert rows == uninterrupted[1]
    done = json.loads((final / "done.json").read_text())
    (resumed,) = done["resumed_from"]
    assert resumed == left[-1].timesteps and resumed in POINTS[1:-1]
    # the run's time: the killed attempt's up to its checkpoint (not its lost work after), plus the resumed one's
    assert 0 < done["earlier_seconds"] < killed_after and done["seconds"] > done["earlier_seconds"]
    assert not staging.exists() and not (final / checkpoint.FOLDER).exists()
    # the compressed log holds both attempts' rows: the training statistics of the run in one go, row for row
    full = progress_log.read_progress(run_dir(uninterrupted[0], SPEC))
    again = progress_log.read_progress(final)
    assert [r["time/total_timesteps"] for r in again] == [r["time/total_timesteps"] for r in full]
    for key in [k for k in full[0] if k.startswith("train/") or k == "rollout/ep_rew_mean"]:
        assert [r[key] for r in again] == [r[key] for r in full], key


def test_ray_retries_a_killed_worker_which_resumes(uninterrupted, tmp_path, monkeypatch):
    pytest.importorskip("ray", reason="the Ray backend is the optional extra sb3_mprs[ray] (pip install ray)")
    _, _, csv_bytes = uninterrupted
    killed = tmp_path / "killed"
    # the worker's first attempt SIGKILLs itself after its first checkpoint; Ray's workers inherit the variable
    monkeypatch.setenv(checkpoint.KILL_AFTER_ENV, str(killed))
    out = tmp_path / "out"
    result = run_experiment(EXPERIMENT, out, backend="ray", workers=1, progress=False, checkpoint_every=EVERY)
    assert killed.exists(), "the first attempt was not killed"
    assert result.executed == [SPEC.run_id]
    final = run_dir(out, SPEC)
    assert (final / "results.csv").read_bytes() == csv_bytes
    assert result.rows == uninterrupted[1]
    marker = json.loads((final / "done.json").read_text())
    assert marker["resumed_from"] == [EVERY]  # the retry started from the first checkpoint, not from zero
    assert marker["earlier_seconds"] > 0 and marker["seconds"] > marker["earlier_seconds"]
    assert not list((out / "runs").glob("*.lock")) and not list((out / "runs").glob("*.partial"))


def test_checkpoint_callback_validates_its_arguments(tmp_path):
    from sb3_mprs.experiments.callbacks import PeriodicEvalCallback

    evaluator = PeriodicEvalCallback(SPEC.search_config(), EVERY, 1, 0, SPEC.identity())
    with pytest.raises(ValueError, match=r"checkpoint_every must be an int in \[0, inf\), got -2"):
        CheckpointCallback(tmp_path, SPEC, -2, evaluator)
    with pytest.raises(ValueError, match=r"keep must be an int in \[1, inf\), got 0"):
        CheckpointCallback(tmp_path, SPEC, EVERY, evaluator, keep=0)
