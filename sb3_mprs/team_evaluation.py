"""SB3's ``evaluate_policy`` and ``EvalCallback`` for a VecEnv with one slot per agent: team episodes, team returns.

SB3's tools take every VecEnv slot for an episode of its own.  On a slot VecEnv
(:func:`~sb3_mprs.make_vec_env`: ``n_agents`` slots per env copy) that makes ``evaluate_policy`` and
``EvalCallback`` report each agent's own return and count one team episode ``n_agents`` times, and SB3's
``VecMonitor`` replace the VecEnv's team records with per-agent ones.  The slot VecEnv writes one record
per *team* episode (``info["episode"]`` in the copy's first slot: the team's return, ``global_return`` in
the search world, the sum of the agents' rewards in a foreign env), which SB3's training statistics
(``rollout/ep_rew_mean``) already read.  This module gives the evaluation tools the same meaning:

- :func:`evaluate_policy`: SB3's signature and return values, counting team episodes;
- :class:`TeamEvalCallback`: SB3's ``EvalCallback`` (best model, ``evaluations.npz``, ``eval/*`` logs, stop
  callbacks) on team episodes.

On any other VecEnv both are SB3's own.  SB3's ``VecMonitor`` cannot keep the team meaning: the slot VecEnv
warns when SB3's tools ask it whether it is monitored (:meth:`~sb3_mprs.vec_env.SlotVecEnv.env_is_wrapped`).

>>> from stable_baselines3.common.vec_env import VecNormalize
>>> eval_env = VecNormalize(make_vec_env("4v6", n_envs=2, seed=100), training=False, norm_reward=False)
>>> mean, std = evaluate_policy(model, eval_env, n_eval_episodes=20)     # 20 team episodes
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import stable_baselines3.common.callbacks as sb3_callbacks
from stable_baselines3.common import evaluation as sb3_evaluation
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_mprs._validation import check_int
from sb3_mprs.vec_env.base import SlotVecEnv

__all__ = ["TeamEvalCallback", "evaluate_policy", "slot_vec_env"]


def slot_vec_env(env: gym.Env | VecEnv) -> SlotVecEnv | None:
    """The slot VecEnv under ``env``'s VecEnv wrappers (``VecNormalize``...), or ``None`` if it is not one."""
    inner = getattr(env, "unwrapped", None) if isinstance(env, VecEnv) else None
    return inner if isinstance(inner, SlotVecEnv) else None


def evaluate_policy(
    model: Any,
    env: gym.Env | VecEnv,
    n_eval_episodes: int = 10,
    deterministic: bool = True,
    render: bool = False,
    callback: Callable[[dict[str, Any], dict[str, Any]], None] | None = None,
    reward_threshold: float | None = None,
    return_episode_rewards: bool = False,
    warn: bool = True,
) -> tuple[float, float] | tuple[list[float], list[int]]:
    """SB3's ``evaluate_policy`` with team episodes on a slot VecEnv (SB3's own on any other env).

    The episodes are spread over the env copies as SB3 spreads them over its envs (copy ``c`` runs
    ``(n_eval_episodes + c) // n_copies``); each counts once, with the return of its team record
    (``info["episode"]["r"]`` of the copy's first slot: as the env made it, also under ``VecNormalize``).
    ``callback(locals(), globals())`` is called once per copy and step, with ``i`` the copy's first slot and
    ``reward``, ``done``, ``info`` of that slot, as SB3 calls it once per env.

    :param model: anything with SB3's ``predict(obs, state, episode_start, deterministic)``
    :param env: the evaluation env
    :param n_eval_episodes: team episodes to run
    :param deterministic: deterministic actions
    :param render: render the env at each step
    :param callback: called per copy and step, as above
    :param reward_threshold: raise an ``AssertionError`` if the mean team return is below it
    :param return_episode_rewards: return the per-episode team returns and lengths instead of mean and std
    :param warn: passed to SB3's function on an env that is not a slot VecEnv
    :return: ``(mean, std)`` of the team returns, or ``(returns, lengths)``
    """
    slots = slot_vec_env(env)
    if slots is None:
        return sb3_evaluation.evaluate_policy(
            model, env, n_eval_episodes, deterministic, render, callback, reward_threshold, return_episode_rewards, warn
        )
    assert isinstance(env, VecEnv)  # slot_vec_env found a VecEnv
    n_eval_episodes = int(check_int("n_eval_episodes", n_eval_episodes, 1))  # type: ignore[arg-type]
    n_agents, n_copies = slots.n_agents, slots.n_copies
    leaders = np.arange(n_copies) * n_agents
    targets = np.array([(n_eval_episodes + c) // n_copies for c in range(n_copies)], dtype=np.int64)
    counts = np.zeros(n_copies, dtype=np.int64)
    returns: list[float] = []
    lengths: list[int] = []
    observations = env.reset()
    states = None
    episode_starts = np.ones((env.num_envs,), dtype=bool)
    while (counts < targets).any():
        actions, states = model.predict(
            observations, state=states, episode_start=episode_starts, deterministic=deterministic
        )
        observations, rewards, dones, infos = env.step(actions)
        episode_starts = dones
        for c, i in enumerate(leaders):
            if counts[c] >= targets[c]:
                continue
            reward, done, info = rewards[i], dones[i], infos[i]
            if callback is not None:
                callback(locals(), globals())
            if done:
                record = info.get("episode")
                if record is None:
                    raise RuntimeError(
                        f"env copy {c} finished an episode without a team record (info['episode'] in slot {i}); "
                        f"the slot VecEnv writes one at the end of every episode"
                    )
                returns.append(float(record["r"]))
                lengths.append(int(record["l"]))
                counts[c] += 1
        if render:
            env.render()
    mean, std = float(np.mean(returns)), float(np.std(returns))
    if reward_threshold is not None:
        assert mean > reward_threshold, f"Mean reward below threshold: {mean:.2f} < {reward_threshold:.2f}"
    if return_episode_rewards:
        return returns, lengths
    return mean, std


@contextlib.contextmanager
def _team_evaluation() -> Iterator[None]:
    """SB3's ``EvalCallback`` looks ``evaluate_policy`` up in its module when it evaluates: make it this module's."""
    original = sb3_callbacks.evaluate_policy
    sb3_callbacks.evaluate_policy = evaluate_policy  # type: ignore[assignment]
    try:
        yield
    finally:
        sb3_callbacks.evaluate_policy = original


class TeamEvalCallback(EvalCallback):
    """SB3's ``EvalCallback``, evaluating team episodes on a slot VecEnv (:func:`evaluate_policy`).

    Everything else is SB3's: the arguments, ``VecNormalize`` synchronisation, ``best_model.zip``,
    ``evaluations.npz`` (one entry per team episode), the ``eval/mean_reward`` and ``eval/mean_ep_length``
    logs, ``callback_on_new_best`` and ``callback_after_eval``.  ``n_eval_episodes`` counts team episodes.
    SB3's ``EvalCallback`` calls the module-level ``evaluate_policy`` of ``stable_baselines3.common.callbacks``;
    during this callback's own step that name is :func:`evaluate_policy` (which is SB3's on other envs), and
    is restored afterwards (``tests/test_sb3_tools.py`` checks that SB3 still looks it up there).

    >>> eval_env = make_vec_env("4v6", n_envs=2, seed=1000)
    >>> model.learn(200_000, callback=TeamEvalCallback(eval_env, n_eval_episodes=20, eval_freq=2_000))
    """

    def __init__(self, eval_env: gym.Env | VecEnv, *args: Any, **kwargs: Any) -> None:
        super().__init__(eval_env, *args, **kwargs)
        check_int("TeamEvalCallback.n_eval_episodes", self.n_eval_episodes, 1)
        check_int("TeamEvalCallback.eval_freq", self.eval_freq, 1)  # SB3 takes 0 or -5, and never evaluates

    def _init_callback(self) -> None:
        super()._init_callback()
        have, need = self.model.observation_space, self.eval_env.observation_space
        if have != need:  # else SB3 fails at the first evaluation, mid-training, naming neither
            raise ValueError(
                f"TeamEvalCallback's eval env observes {need}, the model {have}: build the eval env as the training "
                f"env (same scenario, config or env factory)"
            )

    def _on_step(self) -> bool:
        with _team_evaluation():
            return super()._on_step()
