"""Many episodes at once (:func:`sb3_mprs.rollout.run_episodes`): the rows of one episode at a time, for a policy
that acts on teams; and who does."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from sb3_mprs import MPRSPPO, make_vec_env
from sb3_mprs.baselines import GreedyBeliefPolicy, OraclePolicy, RandomPolicy
from sb3_mprs.envs import make_config
from sb3_mprs.evaluation import N_ENVS, evaluate
from sb3_mprs.rollout import acts_on_teams, run_episodes

th.set_num_threads(1)

SMALL = make_config("2v3", grid_size=10, max_steps=25)
"""A world whose episodes end at different steps: some find every target before the horizon."""


def _model(config, **kwargs) -> MPRSPPO:
    env = make_vec_env(config, n_envs=2, seed=0)
    model = MPRSPPO("MlpPolicy", env, seed=0, n_steps=32, batch_size=64, **kwargs)
    return model.learn(256)  # one update: weights that are not the initial ones


@pytest.fixture(scope="module")
def model() -> MPRSPPO:
    return _model(SMALL)


def test_many_episodes_at_once_give_the_rows_of_one_at_a_time(model):
    one = evaluate(model, SMALL, n_episodes=13, seed=5, n_envs=1)
    lengths = [e["episode_length"] for e in one.episodes]
    assert min(lengths) < SMALL.max_steps == max(lengths)  # copies end at different steps, some at the horizon
    for n_envs in (None, 4, 13, N_ENVS):  # groups that do not divide the episodes, one group, the default
        together = evaluate(model, SMALL, n_episodes=13, seed=5, n_envs=n_envs)
        assert together.episodes == one.episodes, n_envs
        assert together.summary == one.summary
    assert [e["seed"] for e in run_episodes(SMALL, model, [9, 2, 9], n_envs=2)] == [9, 2, 9]


def test_the_map_encoder_on_the_paper_observation_gives_the_same_rows_too():
    paper = make_config("2v3", grid_size=10, max_steps=25, local_obs="paper")
    model = _model(paper, features_extractor="map")
    one = evaluate(model, paper, n_episodes=6, seed=0, n_envs=1)
    assert evaluate(model, paper, n_episodes=6, seed=0).episodes == one.episodes


def test_sampled_actions_are_drawn_one_episode_at_a_time_by_default(model):
    th.manual_seed(3)
    default = evaluate(model, SMALL, n_episodes=4, seed=0, deterministic=False)
    th.manual_seed(3)
    assert default.episodes == evaluate(model, SMALL, n_episodes=4, seed=0, deterministic=False, n_envs=1).episodes


class _SaysSo:
    acts_on_teams = True

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros(len(observation["local"]), dtype=np.int64), None


def test_who_acts_on_teams(model):
    assert acts_on_teams(model) and acts_on_teams(model.policy)
    assert acts_on_teams(_SaysSo())
    for other in (GreedyBeliefPolicy(SMALL), RandomPolicy(SMALL, 0), OraclePolicy(SMALL), lambda local: local[:, 0]):
        assert not acts_on_teams(other), other
    says_no = _SaysSo()
    says_no.acts_on_teams = False
    assert not acts_on_teams(says_no)
    assert evaluate(_SaysSo(), SMALL, n_episodes=3, seed=0).episodes == (
        evaluate(_SaysSo(), SMALL, n_episodes=3, seed=0, n_envs=1).episodes
    )


def test_bad_n_envs_is_refused_naming_it(model):
    with pytest.raises(ValueError, match=r"n_envs must be None or an int in \[1, 2147483647\], got 0"):
        evaluate(model, SMALL, n_episodes=2, n_envs=0)
    with pytest.raises(TypeError, match="n_envs"):
        evaluate(model, SMALL, n_episodes=2, n_envs=2.0)
    with pytest.raises(ValueError, match=r"n_envs=2 plays episodes together, which needs a policy that acts on teams"):
        evaluate(GreedyBeliefPolicy(SMALL), SMALL, n_episodes=2, n_envs=2)
    assert len(evaluate(GreedyBeliefPolicy(SMALL), SMALL, n_episodes=2, n_envs=1).episodes) == 2
