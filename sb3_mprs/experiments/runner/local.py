"""The local backend: the runs in a process pool (``spawn`` context), or one after the other in this process."""

from __future__ import annotations

import multiprocessing
import os
import signal
import warnings
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path

from sb3_mprs.experiments.runner.folders import show_damaged_runs_in_one_line
from sb3_mprs.experiments.runner.memory import next_run, wait_line
from sb3_mprs.experiments.runner.run import worker
from sb3_mprs.experiments.spec import RunSpec


def init_worker() -> None:
    """Set up a pool process: torch on one thread (as every run), its DeprecationWarnings off, a damaged run it
    comes upon (:class:`~sb3_mprs.experiments.runner.folders.DamagedRunWarning`) in one line, as the CLI shows it,
    and SIGINT as Python's ``KeyboardInterrupt`` even where the runner was started with SIGINT ignored (a
    background job of a script, ``cmd &``): the runner stops its workers with SIGINT (:func:`_interrupt`), which an
    inherited ``SIG_IGN`` would leave training to the end of their runs."""
    signal.signal(signal.SIGINT, signal.default_int_handler)
    import torch

    torch.set_num_threads(1)
    # the parent shows the progress; keep the workers' warnings short
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    show_damaged_runs_in_one_line()


def run_local(
    runs: Sequence[RunSpec],
    out_dir: Path,
    workers: int,
    tensorboard: bool,
    on_done: Callable[[str, float, str], None],
    failures: dict[str, str],
    checkpoint_every: int | None = None,
    need: Mapping[str, int] | None = None,
    memory_limit: int | None = None,
    on_wait: Callable[[str], None] | None = None,
) -> None:
    """Run ``runs`` in a pool of ``workers`` processes (``0``: in this process, one after the other).

    Each finished run goes to ``on_done`` (``(run_id, seconds, status)``), each exception to ``failures`` by run id;
    the other runs go on. A run starts only while the replay buffers of the runs in training stay within
    ``memory_limit`` bytes (``need``: each BenchMARL run's buffer, by run id;
    :mod:`~sb3_mprs.experiments.runner.memory`): one that does not fit
    waits, said once to ``on_wait``, and the queued runs that fit go first.
    """
    if workers == 0:  # in this process, one after the other
        for run in runs:
            try:
                on_done(*worker(run.to_dict(), str(out_dir), tensorboard, checkpoint_every))
            except Exception as err:  # noqa: BLE001 - reported with the run id, the others go on
                failures[run.run_id] = f"{type(err).__name__}: {err}"
        return
    need = dict(need or {})
    queue = list(runs)
    said: set[str] = set()
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(runs)), mp_context=context, initializer=init_worker) as pool:
        futures: dict[Future, RunSpec] = {}
        try:
            while queue or futures:
                while queue and len(futures) < workers:
                    running = [r.run_id for r in futures.values()]
                    index = next_run(queue, running, need, memory_limit)
                    if index is None:
                        blocked = next(r for r in queue if r.run_id in need)  # only a BenchMARL run can be refused
                        if on_wait is not None and memory_limit is not None and blocked.run_id not in said:
                            said.add(blocked.run_id)
                            on_wait(wait_line(blocked, running, need, memory_limit))
                        break
                    run = queue.pop(index)
                    futures[pool.submit(worker, run.to_dict(), str(out_dir), tensorboard, checkpoint_every)] = run
                done, _ = wait(futures, return_when=FIRST_COMPLETED)
                for future in done:
                    run = futures.pop(future)
                    try:
                        on_done(*future.result())
                    except Exception as err:  # noqa: BLE001
                        failures[run.run_id] = f"{type(err).__name__}: {err}"
        except BaseException:  # e.g. Ctrl-C: drop the queued runs, stop the running ones, then leave
            processes = list((getattr(pool, "_processes", None) or {}).values())  # shutdown() forgets them
            pool.shutdown(wait=False, cancel_futures=True)
            _interrupt(processes)
            raise


def _interrupt(processes: Sequence[multiprocessing.process.BaseProcess]) -> None:
    """Send SIGINT to the pool's processes, as a Ctrl-C of the whole process group would.

    A signal to this process alone (``kill -INT <pid>``, or SIGTERM, which the command turns into the same
    interrupt) would otherwise leave each worker training its run to the end, the pool's exit waiting for it,
    or, once this process is gone, orphaned with the run's lock.  A worker interrupted mid-run keeps its
    ``.partial`` folder and checkpoints, from which the next ``reproduce`` resumes.  The pool keeps its processes
    in ``_processes`` (CPython's ``concurrent.futures``, the same since Python 3.2; there is no public accessor).
    """
    for process in processes:
        if process.is_alive() and process.pid is not None:
            try:
                os.kill(process.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
