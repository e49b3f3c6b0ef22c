"""The ready experiments, one registry (:data:`EXPERIMENTS`): each holds its grid (methods, scenarios,
cooperative counts, budget scaling) and names its report builder; :func:`experiment` turns one into an
:class:`.ExperimentSpec` at a ``quick`` budget (default), the ``full`` or the ``paper`` one
(:mod:`~sb3_mprs.experiments.spec.budgets`).
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from sb3_mprs._validation import check_choice, check_int
from sb3_mprs.experiments.spec.budgets import BUDGETS, FULL, QUICK, scaled_budgets
from sb3_mprs.experiments.spec.grid import ExperimentSpec


@dataclass(frozen=True)
class ReadyExperiment:
    """A ready experiment: the grid it runs and the report it gets.

    :param methods: its methods (keys of :data:`~sb3_mprs.experiments.methods.REGISTRY`)
    :param scenarios: its scenarios
    :param description: the line that names it in its report and in the docs
    :param report: its report builder, by name: a key of :data:`~sb3_mprs.experiments.report.builders.BUILDERS`
        (:func:`~sb3_mprs.experiments.report.builders.builder_for` looks it up).  A name and not the function
        because the builders draw with Matplotlib and read the runs, which a spec loads without
    :param cooperative: the cooperative-UAV counts of a cooperation ablation
    :param scale_budgets: an experiment that compares task scales: the budget given is
        :data:`.REFERENCE_SCENARIO`'s and each other scenario gets it scaled by its number of UAVs
        (:func:`.scaled_budgets`)
    """

    methods: tuple[str, ...]
    scenarios: tuple[str, ...]
    description: str
    report: str
    cooperative: tuple[int, ...] = field(default=())
    scale_budgets: bool = False


EXPERIMENTS: dict[str, ReadyExperiment] = {
    "table3": ReadyExperiment(
        ("mprs", "none", "masac", "qmix", "scanline", "greedy", "oracle"),
        ("4v6",),
        "Table 3 / Figs. 13-14: MPRS-MAPPO vs MAPPO, MASAC, QMIX, Scanline, the greedy belief planner and "
        "the oracle ceiling on 4v6",
        report="table3",
    ),
    "table5": ReadyExperiment(
        ("mprs", "no_warmup", "fixed", "edge", "pmax", "pcov", "none", "greedy", "oracle"),
        ("4v6",),
        "Table 5 / Fig. 15: the ablations of Table 4 on 4v6, beside the greedy planner and the oracle ceiling",
        report="table5",
    ),
    "table6": ReadyExperiment(
        ("mprs",),
        ("4v6",),
        "Table 6: cooperative (trained MPRS-MAPPO) vs random UAVs on 4v6",
        report="table6",
        cooperative=(4, 3, 2, 1),
    ),
    "fig10": ReadyExperiment(
        ("mprs",),
        ("4v6",),
        "Figs. 9-10: MPRS-MAPPO training curves and fusion weights on 4v6",
        report="fig10",
    ),
    "fig12": ReadyExperiment(
        ("mprs",),
        ("2v3", "4v6", "6v9"),
        "Fig. 12: MPRS-MAPPO at three task scales, budgets scaled by the number of UAVs (2v3 half of 4v6's, "
        "6v9 1.5 times: the same environment steps)",
        report="fig12",
        scale_budgets=True,
    ),
}
"""The ready experiments, by name: the one list of them.  :func:`experiment` turns one into an
:class:`.ExperimentSpec`, the report picks its builder (``report``), and the command line's
choices (``sb3-mprs reproduce TARGET``, ``bench --experiments``) are its keys."""


def experiment(
    name: str,
    quick: bool = True,
    budget: int | None = None,
    seeds: int | Sequence[int] | None = None,
    eval_every: int | None = None,
    eval_episodes: int | None = None,
    methods: Sequence[str] | None = None,
    scale: str | None = None,
    scenario_budgets: Mapping[str, int] | None = None,
    **fields: Any,
) -> ExperimentSpec:
    """A ready experiment of :data:`EXPERIMENTS` at the quick (default), full or paper-scale budget, with overrides.

    >>> spec = experiment("table5", budget=200_000, seeds=3)      # 9 methods (Table 4, greedy, oracle) x 3 seeds
    >>> len(spec.runs())
    27

    ``fig12`` compares task scales: its ``budget`` (and ``eval_every``) is 4v6's (:data:`.REFERENCE_SCENARIO`,
    also when 4v6 is not among the scenarios), and every other scenario gets
    ``budget * n_uavs(scenario) // n_uavs("4v6")`` agent-steps (:func:`.scaled_budgets`: 2v3 half of it, 6v9 1.5
    times, the same number of environment steps), evaluated as many times:

    >>> spec = experiment("fig12", scale="paper")
    >>> [spec.budget_of(s) for s in spec.scenarios]
    [(2500000, 50000), (5000000, 100000), (7500000, 150000)]

    :param name: a key of :data:`EXPERIMENTS`
    :param quick: :data:`.QUICK` (True) or :data:`.FULL` (False) defaults
    :param budget: agent-steps per run (default: the budget's); for ``fig12``, per 4v6 run
    :param seeds: a count ``n`` (seeds ``0..n-1``) or the seeds themselves
    :param eval_every: agent-steps between evaluations (default: ``budget // eval_points``); for ``fig12``, of the
        4v6 runs
    :param eval_episodes: episodes per evaluation
    :param methods: a subset of the experiment's methods (or any methods) instead of its own
    :param scale: a budget of :data:`.BUDGETS` by name (``"quick"``, ``"full"``, ``"paper"``), which takes the
        place of ``quick``; the paper-scale one also sets ``final_eval_episodes`` (unless given)
    :param scenario_budgets: :attr:`.ExperimentSpec.scenario_budgets`, per scenario a budget instead of
        ``budget``; ``None`` (default): ``fig12``'s scaling by task size, none for the other experiments; given
        (``{}`` included: one budget for every scenario), it replaces the scaling, and a scenario it leaves
        out gets ``budget``
    :param fields: any other :class:`.ExperimentSpec` field (``n_envs``, ``scenarios``, ``cooperative``,
        ``env_overrides``, ...), replacing the experiment's own
    :return: the :class:`.ExperimentSpec`
    """
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; choose one of {sorted(EXPERIMENTS)}")
    template = EXPERIMENTS[name]
    if scale is None:
        defaults = QUICK if quick else FULL
    else:
        defaults = BUDGETS[check_choice("experiment scale", scale, tuple(BUDGETS))]
    budget = int(check_int("experiment budget", defaults.budget if budget is None else budget, 1) or 1)
    if seeds is None:
        seeds = defaults.seeds
    seed_list: Sequence[int]
    if isinstance(seeds, numbers.Integral) and not isinstance(seeds, bool):
        seed_list = tuple(range(int(check_int("experiment seeds", seeds, 1) or 1)))
    else:
        seed_list = tuple(seeds)  # type: ignore[arg-type]  # an int was handled above
    if eval_every is None:
        eval_every = max(1, budget // defaults.eval_points)
    values: dict[str, Any] = {
        "name": name,
        "methods": tuple(template.methods if methods is None else methods),
        "scenarios": template.scenarios,
        "seeds": tuple(seed_list),
        "budget": budget,
        "eval_every": eval_every,
        "eval_episodes": defaults.eval_episodes if eval_episodes is None else eval_episodes,
        "cooperative": template.cooperative,
        "description": template.description,
    }
    if defaults.final_eval_episodes is not None:
        values["final_eval_episodes"] = defaults.final_eval_episodes
    values.update(fields)
    if scenario_budgets is not None:
        return ExperimentSpec(**values, scenario_budgets=scenario_budgets)
    spec = ExperimentSpec(**values)  # validated before the scaling reads its scenarios and env_overrides
    if not template.scale_budgets:
        return spec
    return spec.replace(scenario_budgets=scaled_budgets(spec.budget, spec.scenarios, spec.env_overrides))
