"""One run: its work (:func:`execute`) and the crash-safe folder protocol around it (:func:`claim_and_run`).

:func:`claim_and_run` claims the run (its lock), works in ``runs/<run_id>.partial/`` (kept when it holds a
checkpoint of the run, which then resumes), writes the results and then the marker there atomically and renames
the folder to ``runs/<run_id>`` in one step (see :mod:`~sb3_mprs.experiments.runner`).  :func:`worker` is what a
process of the pool or a Ray task calls.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
import warnings
from pathlib import Path
from typing import Any

from sb3_mprs.experiments import checkpoint, methods, progress_log, trajectory
from sb3_mprs.experiments.lock import Claimed, RunLock, UnreadableLock
from sb3_mprs.experiments.metrics import CURVE_METRICS, with_rolling_std
from sb3_mprs.experiments.runner.folders import (
    FINAL,
    MARKER,
    PARTIAL_SUFFIX,
    RESULT_FIELDS,
    RESULT_TYPES,
    RESULTS,
    SPEC,
    DamagedRunWarning,
    check_recorded_spec,
    checksums,
    damage,
    has_marker,
    is_finished,
    lock_path,
    odd_entry,
    read_results,
    run_dir,
    set_aside,
    set_odd_entry_aside,
    spec_differences,
    training_model,
)
from sb3_mprs.experiments.spec import RunSpec
from sb3_mprs.experiments.storage import atomic_write_json, write_rows

POLL_S = 2.0
"""Seconds between two looks at the runs that other runners hold (``run_experiment(wait=True)``, and a cooperation
run waiting for its training run)."""

EXECUTED = "executed"
"""Status of a run handed to a worker that ran it."""
FINISHED = "finished"
"""Status of a run handed to a worker that found it finished (by another runner)."""
LOCK_FAULT = "lock fault: "
"""Prefix of the status of a run whose lock file cannot be read or parsed
(:class:`~sb3_mprs.experiments.lock.UnreadableLock`; the rest is its message): the run fails at once, it is not
waited for."""


def _write_trajectory(spec: RunSpec, policy: Any, directory: Path) -> None:
    """Record the run's first evaluation episode (``trajectory.json``) for the report's Fig. 14 panel."""
    trajectory.write(directory / trajectory.TRAJECTORY, trajectory.record(policy, spec.search_config(), spec.eval_seed))


def _check_finite(spec: RunSpec, rows: list[dict[str, Any]]) -> None:
    """``RuntimeError`` naming the run, the evaluation and the column if a row holds an infinite number, or a NaN
    where a metric's mean must be (a NaN elsewhere, such as a spread over one value, is written as an empty cell):
    such a run is failed, never recorded as finished (its file would be read back as damaged, and redone)."""
    for row in rows:
        for name, kind in RESULT_TYPES.items():
            value = row.get(name)
            if kind is not float or not isinstance(value, (int, float)) or math.isfinite(value):
                continue
            if math.isinf(value) or name in CURVE_METRICS:
                final = " (the final evaluation)" if row.get(FINAL) else ""
                raise RuntimeError(
                    f"run {spec.run_id}: its evaluation at {row.get('timesteps')} agent-steps{final} gave {name} = "
                    f"{value}, not a finite number; the run is not recorded as finished"
                )


def _cooperation(spec: RunSpec, out_dir: Path) -> list[dict[str, Any]]:
    """Table 6: the trained model of the run's training spec flies ``cooperative`` UAVs, the rest act randomly."""
    from sb3_mprs.baselines import MixedTeamPolicy

    if spec.cooperative is None:
        raise ValueError(f"run {spec.run_id} is not a cooperation run (cooperative is None)")
    source = spec.training_spec()
    if not is_finished(out_dir, source):
        _run_or_wait(source, out_dir)
    model = source.method_info.kind.load(source, run_dir(out_dir, source))
    team = MixedTeamPolicy(model, spec.cooperative, spec.search_config(), seed=spec.eval_seed)
    return methods.evaluate_once(spec, team, int(model.num_timesteps), spec.final_episodes)


def execute(
    spec: RunSpec,
    directory: str | os.PathLike,
    out_dir: str | os.PathLike | None = None,
    tensorboard: bool = False,
    progress: bool = False,
    checkpoint_every: int | None = None,
    keep_checkpoints: bool = False,
) -> list[dict[str, Any]]:
    """Do a run's work in ``directory`` (no marker): train and/or evaluate, save model and rows.

    What ``sb3-mprs train`` calls; :func:`run_one` adds the crash-safe folder protocol on top.  A
    learned run checkpoints in ``directory`` as it trains and resumes from a checkpoint it finds there
    (:mod:`~sb3_mprs.experiments.checkpoint`): the same call, repeated after a kill, goes on where
    the killed one stopped.

    :param spec: the run
    :param directory: where ``spec.json``, ``results.csv``, ``trajectory.json``, the logs and the model go (created)
    :param out_dir: experiment folder holding the trained source runs of a cooperation run
        (default: the parent of ``directory``'s parent)
    :param tensorboard: also write TensorBoard events (needs ``tensorboard``)
    :param progress: show a tqdm bar over the agent-steps
    :param checkpoint_every: agent-steps between a learned run's checkpoints (``None``: a twentieth of the
        budget rounded up to a multiple of ``eval_every``; ``0``: none)
    :param keep_checkpoints: leave the checkpoints (and the record of the resumes) in ``directory``
        when the run has finished (default: delete them)
    :return: the rows written to ``results.csv`` (with ``return_std``): the evaluation points in order of
        ``timesteps`` then, for a trained run whose spec sets ``final_eval_episodes``, the final evaluation
        (on that many episodes, at the last point's ``timesteps``, with the last point's ``return_std``,
        :data:`.FINAL` true)
    """
    import torch

    torch.set_num_threads(1)
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    atomic_write_json(directory / SPEC, spec.record())
    final: list[dict[str, Any]] = []
    if spec.cooperative is None:
        rows, policy = spec.method_info.kind.run(
            spec, directory, tensorboard, progress, checkpoint_every=checkpoint_every
        )
        if spec.method_info.kind.trained:
            final = methods.final_evaluation(spec, policy, rows)  # [] without final_eval_episodes
        _write_trajectory(spec, policy, directory)
    else:
        rows = _cooperation(spec, Path(out_dir) if out_dir is not None else directory.parent.parent)
    rows = [{**row, FINAL: None} for row in with_rolling_std(rows, spec.std_window)]
    # the final evaluation is no point of the return curve: it carries the curve's spread at its end
    rows += [{**row, "return_std": rows[-1]["return_std"], FINAL: True} for row in final]
    _check_finite(spec, rows)
    write_rows(directory / RESULTS, rows, RESULT_FIELDS)
    if not keep_checkpoints:
        checkpoint.clear(directory)
    return rows


def _resumable(staging: Path, spec: RunSpec) -> bool:
    """Whether a ``.partial`` folder left by an earlier attempt holds a checkpoint of this very run."""
    if not spec.method_info.kind.has_checkpoint(staging):
        return False
    try:
        recorded = json.loads((staging / SPEC).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(recorded, dict) and not spec_differences(recorded, spec)


def claim_and_run(
    spec: RunSpec,
    out_dir: str | os.PathLike,
    tensorboard: bool = False,
    progress: bool = False,
    checkpoint_every: int | None = None,
) -> str:
    """Claim the run (its lock), then do it under the crash-safe folder protocol, unless it has finished.

    The work happens in ``runs/<run_id>.partial/``: a folder a previous attempt left is kept when it
    holds a checkpoint of the run (the run resumes from it), else deleted first.  The training log is
    compressed (``progress.csv.gz``), the checkpoints are deleted, the results and then the marker are
    written there atomically and the folder is renamed
    to ``runs/<run_id>`` in one step, then the lock is removed (see the module docs).  A ``runs/<run_id>``
    whose files do not match its ``done.json`` (:func:`~sb3_mprs.experiments.runner.folders.damage`) is not
    finished: it is renamed to ``runs/<run_id>.damaged-<time>`` (kept) and the run is redone; so is, before any
    work, a file or a broken or looping link at the run's name or its ``.partial``'s
    (:func:`~sb3_mprs.experiments.runner.folders.odd_entry`).

    :param spec: the run
    :param out_dir: the experiment output folder
    :param tensorboard: also write TensorBoard events
    :param progress: show a tqdm bar over the agent-steps
    :param checkpoint_every: agent-steps between a learned run's checkpoints (see :func:`execute`)
    :return: :data:`EXECUTED` (this call ran it) or :data:`FINISHED` (it had finished already)
    :raises ~sb3_mprs.experiments.lock.Claimed: another live runner holds the run
    """
    out_dir = Path(out_dir)
    final = run_dir(out_dir, spec)
    if has_marker(final) and damage(final) is None:
        check_recorded_spec(final, spec)
        return FINISHED
    with RunLock(lock_path(out_dir, spec)) as lock:  # Claimed if a live runner holds it
        if has_marker(final):
            if damage(final) is None:  # finished by another runner between the look and the claim
                return FINISHED
            # damaged: reported in its one line here, where it is set aside (the plan looks silently: it cannot know
            # yet of a cooperation run whose training run it redoes, and a pool's worker would say it twice), kept
            # aside, and redone
            is_finished(out_dir, spec)
            set_aside(final)
        elif odd_entry(final) is not None:  # a file or a broken link: the final rename would fail after the work
            is_finished(out_dir, spec)  # reported in the one line of a damaged run
            set_aside(final)
        staging = final.with_name(final.name + PARTIAL_SUFFIX)
        set_odd_entry_aside(staging)  # a file or a link where the run works: kept aside, before any work
        # left by a runner that died (its lock was stale) or by an older version: resumed or redone
        if staging.exists() and not _resumable(staging, spec):
            shutil.rmtree(staging)
        staging.mkdir(parents=True, exist_ok=True)
        start = time.perf_counter()
        execute(
            spec,
            staging,
            out_dir=out_dir,
            tensorboard=tensorboard,
            progress=progress,
            checkpoint_every=checkpoint_every,
            keep_checkpoints=True,
        )
        # before the checkpoints go: killed here, the next attempt resumes, and its log replaces this one
        progress_log.compress(staging)
        resumed_from = checkpoint.resumed_from(staging)
        earlier = checkpoint.earlier_seconds(staging)
        checkpoint.clear(staging)
        this_attempt = time.perf_counter() - start
        atomic_write_json(
            staging / MARKER,
            {
                "run_id": spec.run_id,
                # the whole run's: this attempt plus the earlier ones up to the checkpoint it resumed from (where
                # that checkpoint predates the record, earlier_seconds is null and this counts this attempt only)
                "seconds": round(this_attempt + (earlier or 0.0), 3),
                "earlier_seconds": None if earlier is None else round(earlier, 3),
                **checksums(staging),  # n_rows and the sha256 of results.csv, spec.json, trajectory.json
                **training_model(out_dir, spec),  # a cooperation run: the model it evaluated
                "resumed_from": resumed_from,
                "versions": checkpoint.versions(),
            },
        )
        if not lock.owned():
            raise RuntimeError(
                f"run {spec.run_id}: another runner took over its lock as stale while it ran (no "
                f"heartbeat for {lock.stale_after:.0f} s?); this attempt's results are dropped"
            )
        if final.exists():  # a folder without a readable marker (not made by this protocol): kept aside, never deleted
            kept = set_aside(final)
            warnings.warn(
                f"run folder {final} had no readable {MARKER} (not a finished run): kept as {kept.name}, and the run "
                f"redone into {final.name}",
                DamagedRunWarning,
                stacklevel=2,
            )
        os.rename(staging, final)
    return EXECUTED


def run_one(
    spec: RunSpec,
    out_dir: str | os.PathLike,
    tensorboard: bool = False,
    progress: bool = False,
    checkpoint_every: int | None = None,
) -> list[dict[str, Any]]:
    """Run one spec under ``out_dir`` (or read its rows if it already finished) and return its rows.

    See :func:`claim_and_run` for the protocol (a lock, then the ``.partial`` folder renamed in one step).

    :param spec: the run
    :param out_dir: the experiment output folder
    :param tensorboard: also write TensorBoard events
    :param progress: show a tqdm bar over the agent-steps
    :param checkpoint_every: agent-steps between a learned run's checkpoints (see :func:`execute`)
    :return: the run's rows (:data:`.RESULT_FIELDS`)
    :raises ~sb3_mprs.experiments.lock.Claimed: another live runner holds the run
    """
    claim_and_run(spec, out_dir, tensorboard=tensorboard, progress=progress, checkpoint_every=checkpoint_every)
    return read_results(run_dir(out_dir, spec) / RESULTS, run_id=spec.run_id)


def _run_or_wait(spec: RunSpec, out_dir: Path, poll: float = POLL_S) -> None:
    """Run ``spec`` or, while another live runner holds it, wait until it has finished (or can be claimed)."""
    while True:
        try:
            claim_and_run(spec, out_dir)
            return
        except Claimed:
            time.sleep(poll)


def worker(
    spec_dict: dict[str, Any], out_dir: str, tensorboard: bool, checkpoint_every: int | None = None
) -> tuple[str, float, str]:
    """Entry point of a pool / Ray worker: claim and run one spec.

    :return: ``(run_id, seconds, status)``, the status :data:`EXECUTED`, :data:`FINISHED`, ``"claimed by <owner>"``
        when another live runner holds the run, or :data:`LOCK_FAULT` and the message when its lock file cannot be
        read or parsed
    """
    spec = RunSpec.from_dict(spec_dict)
    start = time.perf_counter()
    try:
        status = claim_and_run(spec, out_dir, tensorboard=tensorboard, checkpoint_every=checkpoint_every)
    except Claimed as claimed:
        if claimed.owner is None or claimed.owner.pid < 0:  # created an instant ago, its content not yet written
            status = f"claimed by a runner whose lock {claimed.path} is being written"
        else:
            status = f"claimed by {claimed.owner.describe()}"
    except UnreadableLock as err:  # not a live runner's lock (they are whole): said at once, not waited for
        status = LOCK_FAULT + str(err)
    return spec.run_id, time.perf_counter() - start, status
