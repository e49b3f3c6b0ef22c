"""Experiments: declarative specs, a resumable runner (local process pool or Ray), learning curves, reports.

::

    from sb3_mprs.experiments import experiment, run_experiment, write_report

    spec = experiment("table5", seeds=3)                 # quick budget: 7 ablations, greedy, oracle x 3 seeds
    result = run_experiment(spec, "outputs/experiments", workers=2)
    write_report(spec, "outputs/experiments")            # docs/results/table5.md + figures

The same from the shell: ``sb3-mprs reproduce table5 --seeds 0 1 2 --workers 2``.

The names below are imported on first access (PEP 562), as those of :mod:`sb3_mprs`: the specs
(:mod:`~sb3_mprs.experiments.spec`) load without torch or Stable-Baselines3, so ``sb3-mprs --help`` and
a spec's checks are quick; the callbacks, the runner and the reports import them when they are used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sb3_mprs._lazy import lazy_names

if TYPE_CHECKING:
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
    "read_experiment",
    "rolling_std",
    "run_dir",
    "run_experiment",
    "run_one",
    "with_rolling_std",
    "write_report",
]

_MODULES = {
    "sb3_mprs.experiments.callbacks": ("PeriodicEvalCallback", "ProgressBarCallback"),
    "sb3_mprs.experiments.metrics": ("ROW_FIELDS", "ROW_TYPES", "rolling_std", "with_rolling_std"),
    "sb3_mprs.experiments.report": ("PAPER", "write_report"),
    "sb3_mprs.experiments.runner": (
        "ExperimentError",
        "ExperimentResult",
        "collect",
        "execute",
        "is_finished",
        "load_rows",
        "read_experiment",
        "run_dir",
        "run_experiment",
        "run_one",
    ),
    "sb3_mprs.experiments.spec": (
        "EVAL_SEED",
        "EXPERIMENTS",
        "FULL",
        "METHODS",
        "QUICK",
        "STD_WINDOW",
        "ExperimentSpec",
        "RunSpec",
        "experiment",
    ),
}
_LAZY = {name: module for module, names in _MODULES.items() for name in names}
"""Public name -> the module that defines it, imported on first access."""


__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__, globals())
