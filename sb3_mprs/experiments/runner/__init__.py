"""Run experiments: :func:`~sb3_mprs.experiments.runner.run.run_one` (one
:class:`~sb3_mprs.experiments.spec.run.RunSpec`) and :func:`~sb3_mprs.experiments.runner.grid.run_experiment`.

Layout under ``out_dir``::

    runs/<run_id>/spec.json       the RunSpec and what its defaults resolved to (RunSpec.record; from_dict reads it)
    runs/<run_id>/results.csv     one row per evaluation point (RESULT_FIELDS), then the final evaluation on
                                  final_eval_episodes episodes when the spec sets it (same timesteps, final=true)
    runs/<run_id>/progress.csv.gz SB3's CSV log, compressed when the run finished (progress_log.py; plain
                                  progress.csv while it trains), and TensorBoard events with tensorboard=True
    runs/<run_id>/model.zip       the trained model (learned methods; benchmarl/ for BenchMARL's), not in git
    runs/<run_id>/trajectory.json one evaluation episode's actions and metrics (trajectory.py), for Fig. 14
    runs/<run_id>/done.json       the marker: written last; run time, versions, the row count of results.csv and
                                  the sha256 of results.csv, spec.json and trajectory.json (folders.checksums)
    runs/<run_id>.damaged-<time>/ a finished run whose files no longer matched its done.json, kept aside when redone
    <experiment>/results.csv      the rows of every run of the experiment
    <experiment>/experiment.json  the ExperimentSpec, its run ids, what was skipped and why

Crash safety and resuming
-------------------------
A run works in ``runs/<run_id>.partial/``: results.csv is written atomically there, the training log
is compressed (:func:`~sb3_mprs.experiments.progress_log.compress`), then ``done.json`` (atomically,
last), then the whole folder is renamed to ``runs/<run_id>`` (one atomic
``rename``).  So ``runs/<run_id>/done.json`` exists exactly when the run finished, and a run killed
at any point leaves only a ``.partial`` folder.  :func:`.run_experiment` skips every finished run.

A run is finished when its ``done.json`` exists *and* the files it records match
(:func:`~sb3_mprs.experiments.runner.folders.damage`; a ``done.json`` written before a checksum was recorded
is checked on those it has).  A folder whose ``results.csv`` lost rows (a partial copy) or whose
``spec.json`` was edited is damaged: it is reported in one line
(:class:`~sb3_mprs.experiments.runner.folders.DamagedRunWarning`, naming the folder, the file and what is
wrong), left out of every collection of rows and report, and redone by the next run of the experiment, which
first renames it to ``runs/<run_id>.damaged-<time>`` (nothing is deleted).  So is a row that cannot be (a rate
outside [0, 1], a negative count: :data:`~sb3_mprs.experiments.runner.folders.BOUNDS`) or is of another method or
scenario than the run's ``spec.json``, a ``done.json`` whose ``seconds`` is no run time, and a file or a broken
or looping link at the run's name (:func:`~sb3_mprs.experiments.runner.folders.odd_entry`); one at its
``.partial``'s is set aside before the run starts.

A learned or BenchMARL run also writes checkpoints into its ``.partial`` folder as it trains
(:mod:`~sb3_mprs.experiments.checkpoint`, :mod:`~sb3_mprs.baselines.benchmarl_bridge.resume`, every
``checkpoint_every`` agent-steps).  The next attempt at a killed run keeps a ``.partial`` folder that holds a
checkpoint (:meth:`~sb3_mprs.experiments.methods.Kind.has_checkpoint`, and the run's own ``spec.json``) and
resumes from the newest checkpoint, giving the rows the uninterrupted run would have given; it deletes any
other ``.partial`` folder and redoes the run from zero (heuristic runs, BenchMARL runs on the PettingZoo env
path, or a run killed before its first checkpoint).  The checkpoints are deleted before ``done.json`` is
written; ``done.json``'s ``resumed_from`` lists the agent-steps each attempt
resumed from (``[]``: the run went through in one go), and its ``seconds`` is the whole run's time: the last
attempt's plus, in ``earlier_seconds``, the earlier attempts' up to the checkpoint it resumed from (``null`` where
that checkpoint was written before this was recorded: ``seconds`` then counts the last attempt only).

Several runners on one ``out_dir``
----------------------------------
A run is claimed before its folder is touched: :func:`.claim_and_run` creates ``runs/<run_id>.lock``
(:mod:`~sb3_mprs.experiments.lock`: pid, host, start time, a heartbeat) and removes it after the
rename.  A runner that finds a run claimed by a live owner leaves it alone
(:class:`~sb3_mprs.experiments.lock.Claimed`).  A lock whose owner died (its pid is gone on this
host, or its heartbeat is older than :data:`~sb3_mprs.experiments.lock.STALE_AFTER_S`) is stale:
the next runner takes the run over (and resumes it from its checkpoint, if it has one).  A lock file that cannot be
read or does not parse as a lock is no runner's (they write theirs whole): the run fails at once with a line
naming the file and what to do (:class:`~sb3_mprs.experiments.lock.UnreadableLock`), rather than being waited for.
:func:`.run_experiment` runs every run it can claim, then (``wait=True``, the default) polls the
runs other runners hold until they finish (or their owner dies, and it takes them over), so its rows are complete; with
``wait=False`` it returns at once and lists them in :attr:`.ExperimentResult.pending`.  So two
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
With ``backend="ray"`` each run is a Ray task with ``max_retries`` (:data:`.RAY_MAX_RETRIES`): a worker
that dies mid-run (killed, out of memory, its node lost: a system failure) is retried by Ray; the
retry finds the dead worker's lock stale (its pid is gone on this host, or its heartbeat stops) and
resumes the run from its checkpoint.  An exception raised by a run is not retried (it would fail
again): it is reported with the run id.

One module per job, their public names importable from here:

- :mod:`~sb3_mprs.experiments.runner.folders`: the layout, a run's paths, the rows of a finished run;
- :mod:`~sb3_mprs.experiments.runner.run`: one run, its work (:func:`~sb3_mprs.experiments.runner.run.execute`)
  and the crash-safe folder protocol (:func:`~sb3_mprs.experiments.runner.run.claim_and_run`);
- :mod:`~sb3_mprs.experiments.runner.memory`: the replay buffers of the BenchMARL runs the local backend trains at
  once, kept within the machine's memory;
- :mod:`~sb3_mprs.experiments.runner.local` and :mod:`~sb3_mprs.experiments.runner.ray_backend`: the backends;
- :mod:`~sb3_mprs.experiments.runner.resume`: what an experiment still has to do, the rows it has, its files;
- :mod:`~sb3_mprs.experiments.runner.grid`: :func:`~sb3_mprs.experiments.runner.grid.run_experiment`.
"""

from __future__ import annotations

from sb3_mprs.experiments.runner.folders import (
    DAMAGED_SUFFIX,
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
    finished_rows,
    is_finished,
    load_rows,
    lock_path,
    odd_entry,
    read_results,
    run_dir,
    set_aside,
    spec_differences,
)
from sb3_mprs.experiments.runner.grid import BACKENDS, ExperimentError, ExperimentResult, run_experiment
from sb3_mprs.experiments.runner.ray_backend import RAY_HINT, RAY_MAX_RETRIES
from sb3_mprs.experiments.runner.resume import collect, has_runs, read_experiment
from sb3_mprs.experiments.runner.run import EXECUTED, FINISHED, claim_and_run, execute, run_one

__all__ = [
    "BACKENDS",
    "DAMAGED_SUFFIX",
    "EXECUTED",
    "FINAL",
    "FINISHED",
    "MARKER",
    "PARTIAL_SUFFIX",
    "RAY_HINT",
    "RAY_MAX_RETRIES",
    "RESULTS",
    "RESULT_FIELDS",
    "RESULT_TYPES",
    "SPEC",
    "DamagedRunWarning",
    "ExperimentError",
    "ExperimentResult",
    "check_recorded_spec",
    "checksums",
    "claim_and_run",
    "collect",
    "damage",
    "execute",
    "finished_rows",
    "has_runs",
    "is_finished",
    "load_rows",
    "lock_path",
    "odd_entry",
    "read_experiment",
    "read_results",
    "run_dir",
    "run_experiment",
    "run_one",
    "set_aside",
    "spec_differences",
]
