"""Declarative experiments: :class:`~sb3_mprs.experiments.spec.run.RunSpec` (one run) and
:class:`~sb3_mprs.experiments.spec.grid.ExperimentSpec` (a grid of runs).

A run is a pure function of its spec ("train = f(config, seed)"): :func:`~sb3_mprs.experiments.runner.run.run_one`
reads nothing but the :class:`~sb3_mprs.experiments.spec.run.RunSpec` and writes its rows, logs and model under
``out_dir/runs/<run_id>/``.  The run id is derived from the spec's content, so two experiments that
need the same run (Table 3's and Table 5's MPRS-MAPPO seeds, Fig. 10's weights) share it and it is
computed once.

A *method* is an entry of :data:`~sb3_mprs.experiments.methods.REGISTRY`, of one of three kinds:

- learned: a shaping preset of :class:`~sb3_mprs.MPRSPPO` (the paper's Table 4 plus IPPO:
  ``mprs``, ``no_warmup``, ``fixed``, ``edge``, ``pmax``, ``pcov``, ``none`` = MAPPO, ``ippo``),
  trained for ``budget`` agent-steps and evaluated every ``eval_every`` agent-steps;
- BenchMARL: ``qmix`` or ``masac`` (optional extra), trained for ``budget`` agent-steps and evaluated
  every ``eval_every`` agent-steps (at the end of the first BenchMARL iteration past each multiple);
- heuristic: ``scanline``, ``greedy`` (belief planner), ``random`` or ``oracle`` (sees the true targets: a
  ceiling, not a searcher), evaluated only.

A run with ``cooperative=k`` is the paper's cooperation ablation (Table 6): the trained model of the
same spec without ``cooperative`` (:meth:`~sb3_mprs.experiments.spec.run.RunSpec.training_spec`) flies ``k``
UAVs, the rest act randomly (:class:`~sb3_mprs.baselines.MixedTeamPolicy`).

Ready experiments (:data:`~sb3_mprs.experiments.spec.catalogue.EXPERIMENTS`, built by
:func:`~sb3_mprs.experiments.spec.catalogue.experiment`): ``table3``, ``table5``, ``table6``, ``fig10`` and
``fig12``, each at a ``quick`` budget (default), the ``full`` or the ``paper`` one.  ``fig12`` compares task
scales, so its budget is 4v6's and 2v3 and 6v9 get it scaled by their number of UAVs
(:attr:`~sb3_mprs.experiments.spec.grid.ExperimentSpec.scenario_budgets`): the same number of environment steps at
every scale.

One module per job, their public names importable from here:

- :mod:`~sb3_mprs.experiments.spec.run`: :class:`~sb3_mprs.experiments.spec.run.RunSpec`, its id and what it
  resolves to, and the fields both specs share;
- :mod:`~sb3_mprs.experiments.spec.grid`: :class:`~sb3_mprs.experiments.spec.grid.ExperimentSpec`, the grid;
- :mod:`~sb3_mprs.experiments.spec.budgets`: the named budgets and the scaling by task size;
- :mod:`~sb3_mprs.experiments.spec.differences`: how a recorded spec differs from a run's, on one line;
- :mod:`~sb3_mprs.experiments.spec.catalogue`: the ready experiments and
  :func:`~sb3_mprs.experiments.spec.catalogue.experiment`.

No torch or Stable-Baselines3 import: building and checking a spec loads neither.
"""

from __future__ import annotations

from sb3_mprs.experiments.overrides import FEATURES_EXTRACTOR_NAMES, Overrides
from sb3_mprs.experiments.spec.budgets import BUDGETS, FULL, PAPER, QUICK, REFERENCE_SCENARIO, Budget, scaled_budgets
from sb3_mprs.experiments.spec.catalogue import EXPERIMENTS, ReadyExperiment, experiment
from sb3_mprs.experiments.spec.grid import ExperimentSpec
from sb3_mprs.experiments.spec.run import (
    BENCHMARL_METHODS,
    EVAL_SEED,
    HEURISTIC_METHODS,
    LATER_FIELDS,
    LEGACY_ALGO_VALUES,
    METHODS,
    RESOLVED,
    STD_WINDOW,
    TRAINABLE_METHODS,
    RunSpec,
    check_final_eval_episodes,
)

__all__ = [
    "BENCHMARL_METHODS",
    "BUDGETS",
    "EVAL_SEED",
    "EXPERIMENTS",
    "FEATURES_EXTRACTOR_NAMES",
    "FULL",
    "HEURISTIC_METHODS",
    "LATER_FIELDS",
    "LEGACY_ALGO_VALUES",
    "METHODS",
    "PAPER",
    "QUICK",
    "REFERENCE_SCENARIO",
    "RESOLVED",
    "STD_WINDOW",
    "TRAINABLE_METHODS",
    "Budget",
    "ExperimentSpec",
    "Overrides",
    "ReadyExperiment",
    "RunSpec",
    "check_final_eval_episodes",
    "experiment",
    "scaled_budgets",
]
