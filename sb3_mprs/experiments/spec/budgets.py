"""Budgets: the named defaults of the ready experiments (:data:`QUICK`, :data:`FULL`, :data:`PAPER`), and the
scaling of a budget by task size (:func:`scaled_budgets`, ``fig12``).

``fig12`` compares task scales, so its budget is :data:`REFERENCE_SCENARIO`'s and 2v3 and 6v9 get it scaled by
their number of UAVs (:attr:`.ExperimentSpec.scenario_budgets`): the same number of environment steps at every
scale.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from sb3_mprs._validation import check_int
from sb3_mprs.envs.config import make_config
from sb3_mprs.experiments.overrides import Overrides


@dataclass(frozen=True)
class Budget:
    """Default budget of a ready experiment.

    :param budget: agent-steps per training run
    :param seeds: number of seeds (``0 .. seeds - 1``)
    :param eval_points: evaluations over training (``eval_every = budget // eval_points``)
    :param eval_episodes: episodes per evaluation
    :param final_eval_episodes: episodes of the final evaluation (``None``: the last periodic one is final)
    """

    budget: int
    seeds: int
    eval_points: int
    eval_episodes: int
    final_eval_episodes: int | None = None

    def __post_init__(self) -> None:
        check_int("Budget.budget", self.budget, 1)
        check_int("Budget.seeds", self.seeds, 1)
        check_int("Budget.eval_points", self.eval_points, 1)
        check_int("Budget.eval_episodes", self.eval_episodes, 1)
        if self.final_eval_episodes is not None:
            check_int("Budget.final_eval_episodes", self.final_eval_episodes, self.eval_episodes + 1)


QUICK = Budget(budget=1_000_000, seeds=5, eval_points=25, eval_episodes=20)
"""Quick budget: 1M agent-steps per training run, 5 seeds, an evaluation every 40k agent-steps on 20 episodes.

Why this budget, and what it costs on a 2-core machine, is in ``docs/experiments.md`` ("The quick
budget"); the measured run times are the ``compute:`` lines of the reports in ``docs/results/``."""
FULL = Budget(budget=3_000_000, seeds=10, eval_points=50, eval_episodes=50)
"""Full budget: 3M agent-steps, 10 seeds as in the paper (which does not state its training length)."""
PAPER = Budget(budget=5_000_000, seeds=10, eval_points=50, eval_episodes=50, final_eval_episodes=200)
"""The paper-scale budget: 5M agent-steps, 10 seeds, an evaluation every 100k agent-steps (2% of the
budget) on 50 episodes and the final one on 200."""
BUDGETS: dict[str, Budget] = {"quick": QUICK, "full": FULL, "paper": PAPER}
"""The budgets by name (``experiment(..., scale=name)``, ``sb3-mprs reproduce --full`` / ``--paper``)."""


REFERENCE_SCENARIO = "4v6"
"""The scenario whose budget a task-scale experiment (``fig12``) is given; the others get it scaled by their
number of UAVs (:func:`scaled_budgets`)."""


def scaled_budgets(
    budget: int,
    scenarios: Iterable[str],
    env_overrides: Mapping[str, Any] = Overrides(),
    reference: str = REFERENCE_SCENARIO,
) -> dict[str, int]:
    """Budgets scaled by task size: ``budget`` is ``reference``'s, and each other scenario gets
    ``max(1, budget * n_uavs(scenario) // n_uavs(reference))`` agent-steps, the same number of environment
    steps (an agent-step is one step of one UAV).

    >>> scaled_budgets(5_000_000, ("2v3", "4v6", "6v9"))
    {'2v3': 2500000, '6v9': 7500000}

    :param budget: the reference scenario's budget in agent-steps
    :param scenarios: scenario names (``reference`` among them or not)
    :param env_overrides: :class:`~sb3_mprs.envs.SearchConfig` fields of every run (an ``n_uavs`` there counts)
    :param reference: the scenario ``budget`` is for
    :return: the budget of each scenario whose budget differs from ``budget`` (an
        :attr:`.ExperimentSpec.scenario_budgets`)
    """
    check_int("scaled_budgets budget", budget, 1)
    sizes = {s: make_config(s, **dict(env_overrides)).n_uavs for s in (reference, *scenarios)}
    scaled = {s: max(1, budget * sizes[s] // sizes[reference]) for s in scenarios}
    return {s: b for s, b in scaled.items() if b != budget}
