"""Run experiments: :func:`run_one` (one :class:`~sb3_mprs.experiments.spec.run.RunSpec`) and :func:`run_experiment`.

Layout under ``out_dir``::

    runs/<run_id>/spec.json       the RunSpec and what its defaults resolved to (RunSpec.record; from_dict reads it)
    runs/<run_id>/results.csv     one row per evaluation point (RESULT_FIELDS), then the final evaluation on
                                  final_eval_episodes episodes when the spec sets it (same timesteps, final=true)
    runs/<run_id>/progress.csv.gz SB3's CSV log, compressed when the run finished (progress_log.py; plain
                                  progress.csv while it trains), and TensorBoard events with tensorboard=True
    runs/<run_id>/model.zip       the trained model (learned methods; benchmarl/ for BenchMARL's), not in git
    runs/<run_id>/trajectory.json one evaluation episode's actions and metrics (trajectory.py), for Fig. 14
    runs/<run_id>/done.json       the marker: written last; run time, versions, sha256 of results.csv
    <experiment>/results.csv      the rows of every run of the experiment
    <experiment>/experiment.json  the ExperimentSpec, its run ids, what was skipped and why

Crash safety and resuming
-------------------------
A run works in ``runs/<run_id>.partial/``: results.csv is written atomically there, the training log
is compressed (:func:`~sb3_mprs.experiments.progress_log.compress`), then ``done.json`` (atomically,
last), then the whole folder is renamed to ``runs/<run_id>`` (one atomic
``rename``).  So ``runs/<run_id>/done.json`` exists exactly when the run finished, and a run killed
at any point leaves only a ``.partial`` folder.  :func:`run_experiment` skips every finished run.

A learned run also writes checkpoints into its ``.partial`` folder as it trains
(:mod:`~sb3_mprs.experiments.checkpoint`, every ``checkpoint_every`` agent-steps).  The next attempt
at a killed run keeps a ``.partial`` folder that holds a checkpoint (and the run's own
``spec.json``) and resumes from the newest checkpoint, giving the rows the uninterrupted run would
have given; it deletes any other ``.partial`` folder and redoes the run from zero (BenchMARL and
heuristic runs, or a learned run killed before its first checkpoint).  The checkpoints are deleted
before ``done.json`` is written; ``done.json``'s ``resumed_from`` lists the agent-steps each attempt
resumed from (``[]``: the run went through in one go).

Several runners on one ``out_dir``
----------------------------------
A run is claimed before its folder is touched: :func:`claim_and_run` creates ``runs/<run_id>.lock``
(:mod:`~sb3_mprs.experiments.lock`: pid, host, start time, a heartbeat) and removes it after the
rename.  A runner that finds a run claimed by a live owner leaves it alone
(:class:`~sb3_mprs.experiments.lock.Claimed`).  A lock whose owner died (its pid is gone on this
host, or its heartbeat is older than :data:`~sb3_mprs.experiments.lock.STALE_AFTER_S`) is stale:
the next runner takes the run over (and resumes it from its checkpoint, if it has one).
:func:`run_experiment` runs every run it can claim, then (``wait=True``, the default) polls the
runs other runners hold until they finish (or their owner dies, and it takes them over), so its rows are complete; with
``wait=False`` it returns at once and lists them in :attr:`ExperimentResult.pending`.  So two
runners started together split the work, each run is trained once, and both end with the same rows
as one runner would.

Determinism
-----------
A run is a pure function of its spec: the seeds come from the spec, torch runs on one thread
(``torch.set_num_threads(1)``), evaluation episodes are seeded from ``eval_seed``, and no row holds a
wall time (those are in ``done.json``).  The same spec gives identical rows in any process, with
either backend, whether or not it was killed and resumed on the way.

Ray
---
With ``backend="ray"`` each run is a Ray task with ``max_retries`` (:data:`RAY_MAX_RETRIES`): a worker
that dies mid-run (killed, out of memory, its node lost: a system failure) is retried by Ray; the
retry finds the dead worker's lock stale (its pid is gone on this host, or its heartbeat stops) and
resumes the run from its checkpoint.  An exception raised by a run is not retried (it would fail
again): it is reported with the run id.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import multiprocessing
import os
import platform
import shutil
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from sb3_mprs._validation import check_bool, check_choice, check_int
from sb3_mprs.experiments import checkpoint, methods, progress_log, trajectory
from sb3_mprs.experiments.lock import LOCK_SUFFIX, Claimed, RunLock, holder
from sb3_mprs.experiments.metrics import ROW_TYPES, with_rolling_std
from sb3_mprs.experiments.spec import ExperimentSpec, RunSpec
from sb3_mprs.experiments.storage import atomic_write_json, read_rows, write_rows

RAY_HINT = "pip install sb3_mprs[ray]"
"""How to install the Ray backend (printed by its ``ImportError``)."""
BACKENDS = ("local", "ray")
"""Backends of :func:`run_experiment`."""
RAY_MAX_RETRIES = 3
"""Times Ray reruns a run whose worker died (a system failure, not an exception of the run)."""

RESULTS = "results.csv"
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
MODEL = methods.MODEL
SPEC = "spec.json"
PARTIAL_SUFFIX = ".partial"
POLL_S = 2.0
"""Seconds between two looks at the runs that other runners hold (``run_experiment(wait=True)``)."""

EXECUTED = "executed"
FINISHED = "finished"
"""Statuses of a run handed to a worker: it ran the run, or found it finished (by another runner)."""


class ExperimentError(RuntimeError):
    """Some runs of an experiment failed; the finished ones are kept (a rerun resumes).

    :param failures: run id -> the error's text
    """

    def __init__(self, failures: dict[str, str]) -> None:
        self.failures = dict(failures)
        lines = "\n".join(f"  {run_id}: {err}" for run_id, err in self.failures.items())
        super().__init__(f"{len(self.failures)} run(s) failed (finished runs are kept; rerun to resume):\n{lines}")


@dataclasses.dataclass(frozen=True)
class ExperimentResult:
    """What :func:`run_experiment` did.

    :param spec: the experiment
    :param rows: the rows of every run (finished before or now), in the spec's run order
    :param executed: run ids executed by this call (dependencies of cooperation runs included)
    :param skipped: run id -> why it was not run (e.g. BenchMARL not installed)
    :param out_dir: the output folder
    :param by_others: run ids that other runners on ``out_dir`` finished while this call ran
    :param pending: run id -> who still holds it (``wait=False`` only: runs of other live runners,
        whose rows are missing from ``rows``)
    """

    spec: ExperimentSpec
    rows: list[dict[str, Any]]
    executed: list[str]
    skipped: dict[str, str]
    out_dir: Path
    by_others: list[str] = dataclasses.field(default_factory=list)
    pending: dict[str, str] = dataclasses.field(default_factory=dict)


# ------------------------------------------------------------------------------ paths
def run_dir(out_dir: str | os.PathLike, spec: RunSpec) -> Path:
    """Folder of a finished run: ``out_dir/runs/<run_id>``."""
    return Path(out_dir) / "runs" / spec.run_id


def lock_path(out_dir: str | os.PathLike, spec: RunSpec) -> Path:
    """The run's lock file: ``out_dir/runs/<run_id>.lock`` (present while a runner works on it)."""
    return Path(out_dir) / "runs" / (spec.run_id + LOCK_SUFFIX)


def spec_differences(recorded: dict[str, Any], spec: RunSpec) -> list[str]:
    """The fields in which a recorded ``spec.json`` differs from ``spec``, as ``"field: old -> new"``.

    ``spec.json`` holds :meth:`RunSpec.record`: the spec's fields and what they resolved to (the whole world,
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


# ------------------------------------------------------------------------------ one run
def _write_trajectory(spec: RunSpec, policy: Any, directory: Path) -> None:
    """Record the run's first evaluation episode (``trajectory.json``) for the report's Fig. 14 panel."""
    trajectory.write(directory / trajectory.TRAJECTORY, trajectory.record(policy, spec.search_config(), spec.eval_seed))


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
        :data:`FINAL` true)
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
    write_rows(directory / RESULTS, rows, RESULT_FIELDS)
    if not keep_checkpoints:
        checkpoint.clear(directory)
    return rows


def _versions() -> dict[str, str]:
    import numpy
    import stable_baselines3
    import torch

    import sb3_mprs

    return {
        "sb3_mprs": sb3_mprs.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "numpy": numpy.__version__,
        "python": platform.python_version(),
    }


def _resumable(staging: Path, spec: RunSpec) -> bool:
    """Whether a ``.partial`` folder left by an earlier attempt holds a checkpoint of this very run."""
    if checkpoint.latest(staging) is None:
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
    to ``runs/<run_id>`` in one step, then the lock is removed (see the module docs).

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
    if (final / MARKER).is_file():
        check_recorded_spec(final, spec)
        return FINISHED
    with RunLock(lock_path(out_dir, spec)) as lock:  # Claimed if a live runner holds it
        if (final / MARKER).is_file():  # finished by another runner between the look and the claim
            return FINISHED
        staging = final.with_name(final.name + PARTIAL_SUFFIX)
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
        results = (staging / RESULTS).read_bytes()
        # before the checkpoints go: killed here, the next attempt resumes, and its log replaces this one
        progress_log.compress(staging)
        resumed_from = checkpoint.resumed_from(staging)
        checkpoint.clear(staging)
        atomic_write_json(
            staging / MARKER,
            {
                "run_id": spec.run_id,
                "seconds": round(time.perf_counter() - start, 3),
                "n_rows": results.count(b"\n") - 1,
                "results_sha256": hashlib.sha256(results).hexdigest(),
                "resumed_from": resumed_from,
                "versions": _versions(),
            },
        )
        if not lock.owned():
            raise RuntimeError(
                f"run {spec.run_id}: another runner took over its lock as stale while it ran (no "
                f"heartbeat for {lock.stale_after:.0f} s?); this attempt's results are dropped"
            )
        if final.exists():  # a folder without marker (not made by this protocol): replace it
            shutil.rmtree(final)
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
    :return: the run's rows (:data:`RESULT_FIELDS`)
    :raises ~sb3_mprs.experiments.lock.Claimed: another live runner holds the run
    """
    claim_and_run(spec, out_dir, tensorboard=tensorboard, progress=progress, checkpoint_every=checkpoint_every)
    return read_results(run_dir(out_dir, spec) / RESULTS)


def _run_or_wait(spec: RunSpec, out_dir: Path, poll: float = POLL_S) -> None:
    """Run ``spec`` or, while another live runner holds it, wait until it has finished (or can be claimed)."""
    while True:
        try:
            claim_and_run(spec, out_dir)
            return
        except Claimed:
            time.sleep(poll)


def _worker(
    spec_dict: dict[str, Any], out_dir: str, tensorboard: bool, checkpoint_every: int | None = None
) -> tuple[str, float, str]:
    """Entry point of a pool / Ray worker: claim and run one spec.

    :return: ``(run_id, seconds, status)``, the status :data:`EXECUTED`, :data:`FINISHED` or, when
        another live runner holds the run, ``"claimed by <owner>"``
    """
    spec = RunSpec.from_dict(spec_dict)
    start = time.perf_counter()
    try:
        status = claim_and_run(spec, out_dir, tensorboard=tensorboard, checkpoint_every=checkpoint_every)
    except Claimed as claimed:
        who = claimed.owner.describe() if claimed.owner is not None else "another runner"
        status = f"claimed by {who}"
    return spec.run_id, time.perf_counter() - start, status


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)
    # the parent shows the progress; keep the workers' warnings short
    warnings.filterwarnings("ignore", category=DeprecationWarning)


# ------------------------------------------------------------------------------ many runs
def _plan(spec: ExperimentSpec, out_dir: Path) -> tuple[list[list[RunSpec]], dict[str, str]]:
    """Phases of runs still to do (training runs, then cooperation runs), and the runs skipped with why."""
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
        if run.cooperative is not None:
            source = run.training_spec()
            if not is_finished(out_dir, source):
                first.setdefault(source.run_id, source)
            if not is_finished(out_dir, run):
                second.setdefault(run.run_id, run)
        elif not is_finished(out_dir, run):
            first.setdefault(run.run_id, run)
    return [list(first.values()), list(second.values())], skipped


def _progress_bar(total: int, desc: str, enabled: bool) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="run", disable=not enabled, dynamic_ncols=True)


def _run_local(
    runs: Sequence[RunSpec],
    out_dir: Path,
    workers: int,
    tensorboard: bool,
    on_done: Callable[[str, float, str], None],
    failures: dict[str, str],
    checkpoint_every: int | None = None,
) -> None:
    if workers == 0:  # in this process, one after the other
        for run in runs:
            try:
                on_done(*_worker(run.to_dict(), str(out_dir), tensorboard, checkpoint_every))
            except Exception as err:  # noqa: BLE001 - reported with the run id, the others go on
                failures[run.run_id] = f"{type(err).__name__}: {err}"
        return
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(runs)), mp_context=context, initializer=_init_worker) as pool:
        futures: dict[Future, RunSpec] = {
            pool.submit(_worker, run.to_dict(), str(out_dir), tensorboard, checkpoint_every): run for run in runs
        }
        pending = set(futures)
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    try:
                        on_done(*future.result())
                    except Exception as err:  # noqa: BLE001
                        failures[futures[future].run_id] = f"{type(err).__name__}: {err}"
        except BaseException:  # e.g. Ctrl-C: drop the queued runs, do not wait for them
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as err:
        raise ImportError(f"the Ray backend needs the optional extra: {RAY_HINT} ({err})") from err
    return ray


def _run_ray(
    runs: Sequence[RunSpec],
    out_dir: Path,
    workers: int,
    address: str | None,
    tensorboard: bool,
    on_done: Callable[[str, float, str], None],
    failures: dict[str, str],
    checkpoint_every: int | None = None,
) -> None:
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None:
            kwargs["num_cpus"] = max(1, workers)  # a local cluster of `workers` CPUs
        ray.init(address=address, **kwargs)
        started = True
    try:
        # a dead worker is retried (and resumes from the run's checkpoint); an exception of the run is not
        remote = ray.remote(num_cpus=1, max_retries=RAY_MAX_RETRIES, retry_exceptions=False)(_worker)
        refs = {remote.remote(run.to_dict(), str(out_dir), tensorboard, checkpoint_every): run for run in runs}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    on_done(*ray.get(ref))
                except Exception as err:  # noqa: BLE001
                    failures[refs[ref].run_id] = f"{type(err).__name__}: {err}"
    finally:
        if started:
            ray.shutdown()


def run_experiment(
    spec: ExperimentSpec,
    out_dir: str | os.PathLike,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    tensorboard: bool = False,
    wait: bool = True,
    on_wait: Callable[[str], None] | None = None,
    checkpoint_every: int | None = None,
) -> ExperimentResult:
    """Run every run of ``spec`` that has not finished, then collect the rows of all of them.

    Runs already finished under ``out_dir`` are skipped (resuming); runs of a BenchMARL method are
    skipped with a note when BenchMARL is not installed; a cooperation run's training run is run first
    (and shared with any experiment that needs it).  Failed runs do not stop the others: an
    :class:`ExperimentError` listing them is raised at the end (the finished runs stay).  Runs that
    another runner on ``out_dir`` holds are left to it (see the module docs): with ``wait`` this call
    polls them every :data:`POLL_S` seconds until they finish, and takes over any whose owner died.

    :param spec: the experiment
    :param out_dir: output folder (see the module docs for its layout)
    :param backend: ``"local"`` (a process pool, ``spawn`` context) or ``"ray"`` (``ray.init(address)``;
        a remote cluster needs ``out_dir`` on a filesystem every node shares)
    :param workers: parallel runs (default: the CPU count); ``0`` with ``"local"``: in this process,
        one after the other
    :param address: Ray cluster address (``None``: start a local cluster of ``workers`` CPUs, or use the
        one already initialised in this process)
    :param progress: show a tqdm bar over the runs
    :param tensorboard: also write TensorBoard events for each SB3 run
    :param wait: after its own runs, wait for the runs other live runners hold (``False``: return
        and list them in :attr:`ExperimentResult.pending`, their rows missing)
    :param on_wait: called with a line of text when this call starts waiting for other runners
    :param checkpoint_every: agent-steps between a learned run's checkpoints, from which a killed run
        resumes (``None``: a twentieth of its budget rounded up to a multiple of its ``eval_every``;
        ``0``: none)
    :return: an :class:`ExperimentResult`
    """
    check_choice("backend", backend, BACKENDS)
    workers = int(check_int("workers", (os.cpu_count() or 1) if workers is None else workers, 0) or 0)
    check_bool("wait", wait)
    check_int("checkpoint_every", checkpoint_every, 0, allow_none=True)
    if backend == "ray":
        _import_ray()  # fail before any work
        if workers == 0:
            raise ValueError("workers=0 (in-process) is for the local backend; give the Ray backend workers >= 1")
    if address is not None and backend != "ray":
        raise ValueError(f"address is for the Ray backend, got address={address!r} with backend={backend!r}")
    out_dir = Path(out_dir).resolve()  # workers (Ray's especially) may not share this process's cwd
    out_dir.mkdir(parents=True, exist_ok=True)
    phases, skipped = _plan(spec, out_dir)
    total = sum(len(p) for p in phases)
    executed: list[str] = []
    by_others: list[str] = []
    held: dict[str, str] = {}  # run id -> who holds it (another live runner)
    failures: dict[str, str] = {}
    with _progress_bar(total, spec.name, progress) as bar:

        def on_done(run_id: str, seconds: float, status: str) -> None:
            if status not in (EXECUTED, FINISHED):
                held[run_id] = status
                return
            held.pop(run_id, None)
            (executed if status == EXECUTED else by_others).append(run_id)
            bar.set_postfix_str(
                f"{run_id} {seconds:.0f}s" if status == EXECUTED else f"{run_id} (another runner)", refresh=False
            )
            bar.update(1)

        for phase in phases:
            # a cooperation run needs its training run: not failed, and not still held by another runner
            todo = [
                r
                for r in phase
                if r.training_spec().run_id not in failures
                and (r.cooperative is None or r.training_spec().run_id not in held)
            ]
            waiting: list[RunSpec] = []
            while todo or waiting:
                if todo:
                    if backend == "local":
                        _run_local(todo, out_dir, workers, tensorboard, on_done, failures, checkpoint_every)
                    else:
                        _run_ray(todo, out_dir, workers, address, tensorboard, on_done, failures, checkpoint_every)
                    waiting += [r for r in todo if r.run_id in held]
                if not wait or not waiting:
                    break
                todo, waiting = _wait_for_others(waiting, out_dir, held, on_wait, on_done)
    pending: dict[str, str] = {}
    rows: list[dict[str, Any]] = []
    for run in spec.runs():
        if run.run_id in skipped:
            continue
        source = run.training_spec().run_id
        if run.run_id in held or source in held:
            pending[run.run_id] = held.get(run.run_id) or f"its training run {source} is {held[source]}"
            continue
        if run.run_id in failures or not is_finished(out_dir, run):
            failures.setdefault(run.run_id, "its training run failed")
            continue
        rows.extend(load_rows(out_dir, run))
    _write_experiment(spec, out_dir, rows, skipped, failures, list(pending))
    if failures:
        raise ExperimentError(failures)
    return ExperimentResult(
        spec=spec, rows=rows, executed=executed, skipped=skipped, out_dir=out_dir, by_others=by_others, pending=pending
    )


def _wait_for_others(
    waiting: Sequence[RunSpec],
    out_dir: Path,
    held: dict[str, str],
    on_wait: Callable[[str], None] | None,
    on_done: Callable[[str, float, str], None],
) -> tuple[list[RunSpec], list[RunSpec]]:
    """Poll the runs other runners hold until one becomes claimable or all have finished.

    :return: the runs to hand to the workers again (no live holder, not finished) and those still held
    """
    if on_wait is not None:
        on_wait(
            f"waiting for {len(waiting)} run(s) that other runners hold: "
            + "; ".join(f"{r.run_id} ({held[r.run_id]})" for r in waiting)
        )
    waiting = list(waiting)
    while waiting:
        for run in list(waiting):
            if is_finished(out_dir, run):
                waiting.remove(run)
                on_done(run.run_id, 0.0, FINISHED)
        claimable = [r for r in waiting if holder(lock_path(out_dir, r)) is None]  # released, or its owner died
        if claimable:
            for run in claimable:
                held.pop(run.run_id, None)
            return claimable, [r for r in waiting if r not in claimable]
        if waiting:
            time.sleep(POLL_S)
    return [], []


def _write_experiment(
    spec: ExperimentSpec,
    out_dir: Path,
    rows: list[dict[str, Any]],
    skipped: dict[str, str],
    failed: dict[str, str],
    pending: Sequence[str] = (),
) -> None:
    folder = out_dir / spec.name
    write_rows(folder / RESULTS, rows, RESULT_FIELDS)
    atomic_write_json(
        folder / "experiment.json",
        {
            "spec": spec.to_dict(),
            "runs": [run.run_id for run in spec.runs()],
            "skipped": skipped,
            "failed": failed,
            "pending": list(pending),
            "command": " ".join(sys.argv),
        },
    )


def collect(spec: ExperimentSpec, out_dir: str | os.PathLike) -> list[dict[str, Any]]:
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
    _, skipped = _plan(spec, out_dir)
    info = out_dir / spec.name / "experiment.json"
    previous = json.loads(info.read_text()) if info.is_file() else {}
    unfinished = [run.run_id for run in spec.runs() if not is_finished(out_dir, run)]
    failed = {k: v for k, v in previous.get("failed", {}).items() if k in unfinished and k not in skipped}
    pending = [k for k in unfinished if k not in skipped and k not in failed]
    rows = read_experiment(spec, out_dir)
    _write_experiment(spec, out_dir, rows, {k: v for k, v in skipped.items() if k in unfinished}, failed, pending)
    return rows


def read_experiment(spec: ExperimentSpec, out_dir: str | os.PathLike) -> list[dict[str, Any]]:
    """Rows of the finished runs of ``spec`` under ``out_dir`` (unfinished runs are left out)."""
    rows: list[dict[str, Any]] = []
    for run in spec.runs():
        if is_finished(out_dir, run):
            rows.extend(load_rows(out_dir, run))
    return rows
