"""The overrides of a spec (:mod:`sb3_mprs.experiments.overrides`): ``KEY=VALUE`` parsing and the one table of
checks of the MPRSPPO arguments, which the specs apply as the command line does."""

from __future__ import annotations

import inspect

import pytest

from sb3_mprs.experiments.overrides import (
    ALGO_CHECKS,
    ALGO_FIELDS,
    check_algo_overrides,
    parse_overrides,
    parse_scenario_budgets,
)
from sb3_mprs.experiments.spec import ExperimentSpec, RunSpec, experiment


def test_key_value_pairs_are_json_or_strings():
    assert parse_overrides(["grid_size=6", "motion=uniform", "net=[64,64]", "x=null"], "--env") == {
        "grid_size": 6,
        "motion": "uniform",
        "net": [64, 64],
        "x": None,
    }
    with pytest.raises(ValueError, match="--env takes KEY=VALUE pairs"):
        parse_overrides(["grid_size"], "--env")
    assert parse_scenario_budgets(["2v3=2_500_000"], "--scenario-budget", ("2v3", "4v6")) == {"2v3": 2_500_000}
    with pytest.raises(ValueError, match="'9v9' is not a scenario of these runs"):
        parse_scenario_budgets(["9v9=10"], "--scenario-budget", ("2v3", "4v6"))


def test_the_table_names_the_algorithm_arguments():
    from stable_baselines3 import PPO

    from sb3_mprs.mprs_ppo import MPRSPPO

    takes = set(inspect.signature(MPRSPPO.__init__).parameters) | set(inspect.signature(PPO.__init__).parameters)
    assert ALGO_FIELDS == frozenset(ALGO_CHECKS) and ALGO_FIELDS <= takes


@pytest.mark.parametrize(
    ("overrides", "error", "pieces"),
    [
        ({"gamma": 2.0}, ValueError, ["RunSpec.algo_overrides['gamma']", "(0, 1]", "got 2.0"]),
        ({"learning_rate": 0}, ValueError, ["RunSpec.algo_overrides['learning_rate']", "(0, inf)", "got 0"]),
        ({"batch_size": 1}, ValueError, ["RunSpec.algo_overrides['batch_size']", "[2, inf)", "got 1"]),
        ({"n_steps": 1.5}, TypeError, ["RunSpec.algo_overrides['n_steps']", "an int", "got 1.5"]),
        ({"value_norm": 1}, TypeError, ["RunSpec.algo_overrides['value_norm'] must be a bool", "got 1"]),
        ({"policy_kwargs": [1]}, TypeError, ["RunSpec.algo_overrides['policy_kwargs'] must be a JSON object"]),
        ({"warm_start": "oracle"}, ValueError, ["RunSpec.algo_overrides['warm_start'] must be one of"]),
    ],
)
def test_run_spec_checks_the_algorithm_values(overrides, error, pieces):
    with pytest.raises(error) as caught:
        RunSpec("none", "4v6", 0, 1000, 0, 1, algo_overrides=overrides)
    for piece in pieces:
        assert piece in str(caught.value), (piece, str(caught.value))


def test_experiment_spec_checks_the_algorithm_values_of_its_learned_runs():
    with pytest.raises(ValueError, match=r"RunSpec.algo_overrides\['gamma'\] must be a finite number in \(0, 1\]"):
        experiment("table5", algo_overrides={"gamma": 1.5})
    assert isinstance(experiment("table5", algo_overrides={"gamma": 0.95}), ExperimentSpec)


def test_command_line_and_spec_share_the_checks():
    given = {"gamma": 0.9, "warm_start": None}
    assert check_algo_overrides(given, "--algo {key}") == given
    with pytest.raises(ValueError, match=r"^--algo gamma must be a finite number in \(0, 1\], got 2$"):
        check_algo_overrides({"gamma": 2}, "--algo {key}")
