"""The named budgets of the ready experiments: quick, full and the paper-scale one of issue 15."""

from __future__ import annotations

import pytest

from sb3_mprs.cli import main
from sb3_mprs.experiments.spec import BUDGETS, FULL, QUICK, experiment


def test_the_paper_scale_budget_sets_every_field_it_names():
    spec = experiment("table3", scale="paper")
    assert (spec.budget, spec.seeds, spec.eval_every) == (5_000_000, tuple(range(10)), 100_000)
    assert (spec.eval_episodes, spec.final_eval_episodes) == (50, 200)
    assert all(run.final_eval_episodes == 200 for run in spec.runs())
    # what the caller gives wins over the budget's defaults
    small = experiment("table3", scale="paper", seeds=3, final_eval_episodes=None, methods=("none",))
    assert small.seeds == (0, 1, 2) and small.final_eval_episodes is None
    assert {r.final_eval_episodes for r in small.runs()} == {None}


def test_quick_and_full_are_unchanged_and_reachable_by_name():
    assert experiment("table5", scale="quick") == experiment("table5")
    assert experiment("table5", scale="full") == experiment("table5", quick=False)
    for budget, spec in ((QUICK, experiment("table5")), (FULL, experiment("table5", quick=False))):
        assert spec.final_eval_episodes is None and spec.budget == budget.budget
    assert set(BUDGETS) == {"quick", "full", "paper"}


def test_an_unknown_scale_is_refused():
    with pytest.raises(ValueError, match="experiment scale"):
        experiment("table3", scale="huge")


def test_cli_paper_and_full_together_are_refused(capsys):
    assert main(["reproduce", "table3", "--paper", "--full", "--report-only"]) != 0
    assert "--full and --paper" in capsys.readouterr().err
