"""Experiments: declarative specs, a resumable runner (local process pool or Ray), learning curves, reports.

::

    from sb3_mprs.experiments import experiment, run_experiment, write_report

    spec = experiment("table5", seeds=3)                 # quick budget: 7 ablations, greedy, oracle x 3 seeds
    result = run_experiment(spec, "outputs/experiments", workers=2)
    write_report(spec, "outputs/experiments")            # docs/results/table5.md + figures

The same from the shell: ``sb3-mprs reproduce table5 --seeds 0 1 2 --workers 2``.
"""

from sb3_mprs.experiments.callbacks import PeriodicEvalCallback, ProgressBarCallback
from sb3_mprs.experiments.metrics import ROW_FIELDS, ROW_TYPES, rolling_std, with_rolling_std
from sb3_mprs.experiments.report import PAPER, write_report
from sb3_mprs.experiments.runner import (
    ExperimentError,
    ExperimentResult,
    collect,
    execute,
    is_finished,
    load_rows,
    read_experiment,
    run_dir,
    run_experiment,
    run_one,
)
from sb3_mprs.experiments.spec import (
    EVAL_SEED,
    EXPERIMENTS,
    FULL,
    METHODS,
    QUICK,
    STD_WINDOW,
    ExperimentSpec,
    RunSpec,
    experiment,
    method_kind,
)

__all__ = [
    "EVAL_SEED",
    "EXPERIMENTS",
    "FULL",
    "METHODS",
    "PAPER",
    "QUICK",
    "ROW_FIELDS",
    "ROW_TYPES",
    "STD_WINDOW",
    "ExperimentError",
    "ExperimentResult",
    "ExperimentSpec",
    "PeriodicEvalCallback",
    "ProgressBarCallback",
    "RunSpec",
    "collect",
    "execute",
    "experiment",
    "is_finished",
    "load_rows",
    "method_kind",
    "read_experiment",
    "rolling_std",
    "run_dir",
    "run_experiment",
    "run_one",
    "with_rolling_std",
    "write_report",
]
