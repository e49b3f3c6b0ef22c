"""SB3's tools on a slot VecEnv: team evaluate_policy and TeamEvalCallback, and the warnings where SB3's cannot."""

from __future__ import annotations

import functools
import warnings

import numpy as np
import pytest
import stable_baselines3.common.callbacks as sb3_callbacks
from stable_baselines3 import PPO
from stable_baselines3.common.evaluation import evaluate_policy as sb3_evaluate_policy
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from sb3_mprs import MPRSPPO, TeamEvalCallback, evaluate_policy, make_vec_env

pytest.importorskip("mpe2")

from mpe2 import simple_spread_v4  # noqa: E402

SPREAD = functools.partial(simple_spread_v4.parallel_env, max_cycles=25)


@pytest.fixture(scope="module")
def spread_model() -> MPRSPPO:
    return MPRSPPO("MultiInputPolicy", make_vec_env(SPREAD, n_envs=2, seed=0), shaping="none", seed=0)


def test_team_returns_are_the_sums_of_the_agents_returns(spread_model) -> None:
    """Same seeds, deterministic: SB3's per-slot returns (one episode per slot) summed per copy = our team returns."""
    with pytest.warns(UserWarning, match=r"count every slot of this VecEnv as an episode of its own"):
        per_slot, _ = sb3_evaluate_policy(
            spread_model, make_vec_env(SPREAD, n_envs=2, seed=7), n_eval_episodes=6, return_episode_rewards=True
        )
    team, lengths = evaluate_policy(
        spread_model, make_vec_env(SPREAD, n_envs=2, seed=7), 2, return_episode_rewards=True
    )
    assert lengths == [25, 25]
    np.testing.assert_allclose(sorted(team), sorted(np.asarray(per_slot).reshape(2, 3).sum(axis=1)), rtol=1e-5)
    mean, std = evaluate_policy(spread_model, make_vec_env(SPREAD, n_envs=2, seed=7), 2)
    assert mean == pytest.approx(np.mean(team)) and std == pytest.approx(np.std(team))


def test_team_episodes_are_counted_once_and_spread_over_the_copies() -> None:
    model = MPRSPPO("MlpPolicy", make_vec_env("2v3", n_envs=1, seed=0, max_steps=20), shaping="none", seed=0)
    calls: list[int] = []
    returns, lengths = evaluate_policy(
        model,
        VecNormalize(make_vec_env("2v3", n_envs=3, seed=5, max_steps=20), training=False),
        n_eval_episodes=5,
        return_episode_rewards=True,
        callback=lambda local, _: calls.append(local["i"]),
    )
    assert len(returns) == len(lengths) == 5 and all(1 <= n <= 20 for n in lengths)
    assert set(calls) == {0, 2, 4}  # the copies' first slots, once per copy and step
    with pytest.raises(AssertionError, match="Mean reward below threshold"):
        evaluate_policy(model, make_vec_env("2v3", n_envs=1, seed=5, max_steps=20), 1, reward_threshold=1e9)


def test_other_envs_get_sb3s_own_function() -> None:
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_mprs.team_evaluation import slot_vec_env

    model = PPO("MlpPolicy", "CartPole-v1", n_steps=64, seed=0)
    env = VecMonitor(DummyVecEnv([lambda: gym.make("CartPole-v1")]))
    assert slot_vec_env(env) is None
    env.seed(0)
    ours = evaluate_policy(model, env, 2, return_episode_rewards=True)
    env.seed(0)
    assert ours == sb3_evaluate_policy(model, env, 2, return_episode_rewards=True)


def test_team_eval_callback_logs_team_returns(tmp_path) -> None:
    assert sb3_callbacks.evaluate_policy is sb3_evaluate_policy  # SB3's EvalCallback looks the name up there
    model = MPRSPPO("MultiInputPolicy", make_vec_env(SPREAD, n_envs=2, seed=0), shaping="none", n_steps=25, seed=0)
    callback = TeamEvalCallback(
        make_vec_env(SPREAD, n_envs=2, seed=9), n_eval_episodes=4, eval_freq=25, log_path=str(tmp_path), warn=False
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # no per-slot warning: SB3's function is never called
        model.learn(150, callback=callback)
    assert sb3_callbacks.evaluate_policy is sb3_evaluate_policy  # restored
    results = np.load(tmp_path / "evaluations.npz")["results"]
    assert results.shape == (1, 4)  # one evaluation of 4 team episodes
    expected = evaluate_policy(model, make_vec_env(SPREAD, n_envs=2, seed=9), 4)[0]
    assert callback.last_mean_reward == pytest.approx(float(results.mean()))
    assert results.mean() < -20 and expected < -20  # team returns (3 agents' sums), not one agent's


def test_vec_monitor_on_a_slot_vec_env_warns_once() -> None:
    venv = make_vec_env("2v3", n_envs=1, seed=0)
    with pytest.warns(UserWarning, match=r"every team episode counted 2 times"):
        VecMonitor(venv)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        venv.env_is_wrapped(type(None))


def test_plain_ppo_training_an_mprsppo_zip_warns(tmp_path) -> None:
    venv = make_vec_env("2v3", n_envs=1, seed=0, max_steps=20)
    model = MPRSPPO("MlpPolicy", venv, n_steps=20, batch_size=40, n_epochs=1, seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.learn(40)
        model.save(tmp_path / "m.zip")
        MPRSPPO.load(tmp_path / "m.zip", env=venv).learn(40)
    assert not [w for w in caught if "other than sb3_mprs.MPRSPPO" in str(w.message)]
    plain = PPO.load(tmp_path / "m.zip", env=venv)
    with pytest.warns(UserWarning, match=r"trained by an algorithm other than sb3_mprs.MPRSPPO.*MPRSPPO.load"):
        plain.learn(40)


def test_progress_bar_works_out_of_the_box() -> None:
    """SB3's progress bar needs tqdm and rich, both dependencies of the package."""
    model = MPRSPPO("MlpPolicy", make_vec_env("2v3", n_envs=1, seed=0, max_steps=20), n_steps=20, batch_size=40)
    model.learn(40, progress_bar=True)
    assert model.num_timesteps == 40
