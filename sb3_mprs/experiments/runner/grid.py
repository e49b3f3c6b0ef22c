"""Run an experiment (:func:`run_experiment`): every run of an :class:`~sb3_mprs.experiments.spec.grid.ExperimentSpec`
that has not finished, on the local process pool or Ray, then the rows of all of them.

The runs another runner on the same ``out_dir`` holds are left to it and, with ``wait``, waited for; see
:mod:`~sb3_mprs.experiments.runner` for the protocol.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from sb3_mprs._validation import check_bool, check_choice, check_int
from sb3_mprs.experiments.lock import holder
from sb3_mprs.experiments.runner.folders import finished_rows, has_marker, is_finished, lock_path, run_dir
from sb3_mprs.experiments.runner.local import run_local
from sb3_mprs.experiments.runner.memory import memory_limit, replay_bytes
from sb3_mprs.experiments.runner.ray_backend import import_ray, run_ray
from sb3_mprs.experiments.runner.resume import check_experiment_files, plan, write_experiment
from sb3_mprs.experiments.runner.run import EXECUTED, FINISHED, LOCK_FAULT, POLL_S
from sb3_mprs.experiments.spec import ExperimentSpec, RunSpec

BACKENDS = ("local", "ray")
"""Backends of :func:`run_experiment`."""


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


def _progress_bar(total: int, desc: str, enabled: bool) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="run", disable=not enabled, dynamic_ncols=True)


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
    keep_damaged: bool = False,
) -> ExperimentResult:
    """Run every run of ``spec`` that has not finished, then collect the rows of all of them.

    Runs already finished under ``out_dir`` are skipped (resuming); runs of a BenchMARL method are
    skipped with a note when BenchMARL is not installed; a cooperation run's training run is run first
    (and shared with any experiment that needs it).  Failed runs do not stop the others: an
    :class:`ExperimentError` listing them is raised at the end (the finished runs stay).  Runs that
    another runner on ``out_dir`` holds are left to it (see the module docs): with ``wait`` this call
    polls them every :data:`.POLL_S` seconds until they finish, and takes over any whose owner died.

    :param spec: the experiment
    :param out_dir: output folder (see the module docs for its layout)
    :param backend: ``"local"`` (a process pool, ``spawn`` context) or ``"ray"`` (``ray.init(address)``;
        a remote cluster needs ``out_dir`` on a filesystem every node shares)
    :param workers: parallel runs (default: the CPU count); ``0`` with ``"local"``: in this process,
        one after the other. The local backend starts a BenchMARL run only while the replay buffers of the runs
        in training fit together in memory (:mod:`~sb3_mprs.experiments.runner.memory`); the Ray backend does not
        check
    :param address: Ray cluster address (``None``: start a local cluster of ``workers`` CPUs, or use the
        one already initialised in this process)
    :param progress: show a tqdm bar over the runs
    :param tensorboard: also write TensorBoard events for each SB3 run
    :param wait: after its own runs, wait for the runs other live runners hold (``False``: return
        and list them in :attr:`ExperimentResult.pending`, their rows missing)
    :param on_wait: called with a line of text when this call starts waiting for other runners, or a BenchMARL run
        waits for memory
    :param checkpoint_every: agent-steps between a learned run's checkpoints, from which a killed run
        resumes (``None``: a twentieth of its budget rounded up to a multiple of its ``eval_every``;
        ``0``: none)
    :param keep_damaged: leave a damaged finished run as it is, skipped and out of the rows (``False``: redo it,
        its folder set aside as ``runs/<run_id>.damaged-<time>``)
    :return: an :class:`ExperimentResult`
    """
    check_choice("backend", backend, BACKENDS)
    workers = int(check_int("workers", (os.cpu_count() or 1) if workers is None else workers, 0) or 0)
    check_bool("wait", wait)
    check_bool("keep_damaged", keep_damaged)
    check_int("checkpoint_every", checkpoint_every, 0, allow_none=True)
    if backend == "ray":
        import_ray()  # fail before any work
        if workers == 0:
            raise ValueError("workers=0 (in-process) is for the local backend; give the Ray backend workers >= 1")
    if address is not None and backend != "ray":
        raise ValueError(f"address is for the Ray backend, got address={address!r} with backend={backend!r}")
    out_dir = Path(out_dir).resolve()  # workers (Ray's especially) may not share this process's cwd
    out_dir.mkdir(parents=True, exist_ok=True)
    check_experiment_files(spec, out_dir)  # (written last: a folder in their place would fail after every run)
    phases, skipped = plan(spec, out_dir, keep_damaged)
    total = sum(len(p) for p in phases)
    # the replay buffers of the BenchMARL runs trained at once must fit together (the local backend's pool)
    need = replay_bytes([r for p in phases for r in p]) if backend == "local" and workers > 1 else {}
    limit = memory_limit() if need else None
    executed: list[str] = []
    by_others: list[str] = []
    held: dict[str, str] = {}  # run id -> who holds it (another live runner)
    failures: dict[str, str] = {}
    announced: set[str] = set()  # runs the waiting line named: said once, however often they are tried again
    with _progress_bar(total, spec.name, progress) as bar:

        def on_done(run_id: str, seconds: float, status: str) -> None:
            if status.startswith(LOCK_FAULT):  # a lock no runner keeps: a failure now, not a wait of 10 minutes
                failures[run_id] = status.removeprefix(LOCK_FAULT)
                return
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
                        run_local(
                            todo,
                            out_dir,
                            workers,
                            tensorboard,
                            on_done,
                            failures,
                            checkpoint_every,
                            need=need,
                            memory_limit=limit,
                            on_wait=on_wait,
                        )
                    else:
                        run_ray(todo, out_dir, workers, address, tensorboard, on_done, failures, checkpoint_every)
                    waiting += [r for r in todo if r.run_id in held]
                if not wait or not waiting:
                    break
                todo, waiting = _wait_for_others(waiting, out_dir, held, on_wait, on_done, announced)
    pending: dict[str, str] = {}
    rows: list[dict[str, Any]] = []
    for run in spec.runs():
        if run.run_id in skipped:
            continue
        source = run.training_spec().run_id
        if run.run_id in held or source in held:
            pending[run.run_id] = held.get(run.run_id) or f"its training run {source} is {held[source]}"
            continue
        run_rows = None if run.run_id in failures else finished_rows(out_dir, run)
        if run_rows is None:
            damaged = has_marker(run_dir(out_dir, run))  # reported in one line by finished_rows
            failures.setdefault(run.run_id, "its folder is damaged" if damaged else "its training run failed")
            continue
        rows.extend(run_rows)
    write_experiment(spec, out_dir, rows, skipped, failures, list(pending))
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
    announced: set[str],
) -> tuple[list[RunSpec], list[RunSpec]]:
    """Poll the runs other runners hold until one becomes claimable or all have finished.

    The waiting line goes to ``on_wait`` when a run not in ``announced`` (the runs a line named already; updated)
    is waited for: a run that looks claimable but is claimed again by the time a worker gets to it is tried again
    without a new line.

    :return: the runs to hand to the workers again (no live holder, not finished) and those still held
    """
    if on_wait is not None and not {r.run_id for r in waiting} <= announced:
        announced.update(r.run_id for r in waiting)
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
