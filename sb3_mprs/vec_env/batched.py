"""``UAVSearchVecEnv``: the SB3 ``VecEnv`` view of the batched search engine, one slot per (copy, UAV).

The default backend of :func:`~sb3_mprs.make_vec_env` (``backend="batched"``).
:class:`~sb3_mprs.envs.engine.SearchEngine` steps ``n_envs`` copies of the world at once; this class
lays them out as SB3 expects, with the conventions of :class:`~sb3_mprs.vec_env.SlotVecEnv` that
:class:`~sb3_mprs.vec_env.PettingZooVecEnv` (the SuperSuit path) shares, so that the two
backends are interchangeable, step for step, for the same seeds:

- slot ``copy * n_agents + i`` is UAV ``i`` of copy ``copy``; observations are a dict of arrays
  ``{"local": (num_envs, L), "state": (num_envs, S)}``, rewards ``float32``, dones ``bool``; ``S`` is the
  global state's length, plus the slot's agent-specific part when ``config.critic_state`` asks for one;
- a copy whose episode ends is reset at once (auto-reset); each of its slots gets
  ``info["terminal_observation"]`` (its final ``{"local", "state"}``) and ``info["TimeLimit.truncated"]``
  (``True`` only for a time limit, never for a termination), and its first slot gets the team's
  ``info["episode"] = {"r": global_return, "l": length, "t": elapsed}`` and ``info["search"]``;
- :meth:`seed` seeds copy ``i`` with ``seed + i`` at the next :meth:`reset`; the first reset without
  a seed draws a fresh base seed; auto-resets continue each copy's own generator;
- ``get_attr`` / ``set_attr`` / ``env_method`` act on the copies, each a
  :class:`~sb3_mprs.envs.UAVSearchEnv` view of one copy of the engine (:attr:`env_copies`);
  ``get_images`` renders one frame per copy.

>>> venv = UAVSearchVecEnv("2v3", n_envs=4, seed=0)          # 4 copies x 2 UAVs = 8 slots
>>> obs = venv.reset()
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from sb3_mprs._validation import check_choice
from sb3_mprs.envs.config import SearchConfig, make_config
from sb3_mprs.envs.engine import SearchEngine
from sb3_mprs.envs.kinematics import N_ACTIONS
from sb3_mprs.envs.observations import spaces
from sb3_mprs.envs.uav_search import UAVSearchEnv
from sb3_mprs.vec_env.base import SlotVecEnv, _check_count, _check_seed

__all__ = ["UAVSearchVecEnv"]


class UAVSearchVecEnv(SlotVecEnv):
    """SB3 ``VecEnv`` over one :class:`~sb3_mprs.envs.engine.SearchEngine` (see the module docstring).

    :param config: a scenario name or a :class:`~sb3_mprs.envs.SearchConfig`
    :param n_envs: number of world copies; the VecEnv has ``n_envs * n_uavs`` slots
    :param seed: if given, the first :meth:`reset` seeds copy ``i`` with ``seed + i`` (as :meth:`seed`)
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (the copies' render mode)
    """

    def __init__(
        self,
        config: SearchConfig | str = "4v6",
        n_envs: int = 8,
        seed: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.config: SearchConfig = make_config(config)
        """The world of every copy."""
        n_envs = _check_count("n_envs", n_envs)
        if render_mode is not None:
            check_choice("render_mode", render_mode, UAVSearchEnv.metadata["render_modes"])
        _check_seed(seed, n_envs)
        self.engine = SearchEngine(self.config, n_envs, track_trajectories=render_mode is not None)
        """The batched world."""
        self.env_copies = [UAVSearchEnv.view_of(self.engine, c, render_mode) for c in range(n_envs)]
        """One :class:`~sb3_mprs.envs.UAVSearchEnv` view per copy (what ``get_attr``/``env_method`` reach)."""
        obs_space, _, action_space = spaces(self.config)
        agents = [f"uav_{i}" for i in range(self.config.n_uavs)]
        super().__init__(n_envs, agents, obs_space, action_space, render_mode=render_mode)
        self._actions: np.ndarray | None = None
        if seed is not None:
            self.seed(seed)

    # ------------------------------------------------------------------ reset
    def reset(self) -> VecEnvObs:
        """Reset every copy (with the seeds of :meth:`seed`, if pending) and return the observations."""
        seed = self._reset_seed()
        if seed is not None:
            self.engine.seed(range(self.n_copies), [seed + c for c in range(self.n_copies)])
        self.engine.reset()
        self._finish_reset([{} for _ in range(self.num_envs)])
        return self._observations()

    # ------------------------------------------------------------------ stepping
    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if not self._was_reset:
            raise RuntimeError("step() called before reset(); call reset() first")
        actions = self._actions
        if actions is None or actions.size != self.num_envs or not np.issubdtype(actions.dtype, np.integer):
            raise ValueError(
                f"step() needs one integer action in [0, {N_ACTIONS - 1}] per slot ({self.num_envs}), got {actions!r}"
            )
        actions = actions.reshape(self.n_copies, self.n_agents)
        if actions.min() < 0 or actions.max() >= N_ACTIONS:
            raise ValueError(f"actions must be in [0, {N_ACTIONS - 1}], got {actions.ravel().tolist()}")
        engine = self.engine
        result = engine.step(actions.astype(np.int64, copy=False))
        obs = self._observations()
        rewards = result.rewards.astype(np.float32).reshape(-1)
        done_copies = result.terminated | result.truncated
        dones = np.repeat(done_copies, self.n_agents)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done_copies.any():
            done = np.flatnonzero(done_copies)
            rows = self.copy_slots(done)  # the done copies' slots
            self._finish_episodes(done, rows, result.truncated, obs, infos)
            engine.reset(done)
            obs["local"][rows], obs["state"][rows] = engine.slot_observations(done)
        return obs, rewards, dones, infos

    def _finish_episodes(
        self,
        done: np.ndarray,
        rows: np.ndarray,
        truncated: np.ndarray,
        obs: dict[str, np.ndarray],
        infos: list[dict[str, Any]],
    ) -> None:
        n = self.n_agents
        final_local, final_state = obs["local"][rows], obs["state"][rows]  # copies: obs is overwritten next
        elapsed = round(time.time() - self._t_start, 6)
        for k, c in enumerate(done.tolist()):
            time_limit = bool(truncated[c])
            for i in range(n):
                info = infos[c * n + i]
                info["terminal_observation"] = {"local": final_local[k * n + i], "state": final_state[k * n + i]}
                info["TimeLimit.truncated"] = time_limit
            search = self.engine.episode_metrics(c)
            leader = infos[c * n]
            leader["search"] = search
            leader["episode"] = {"r": search["global_return"], "l": search["episode_length"], "t": elapsed}

    def _observations(self) -> dict[str, np.ndarray]:
        local, state = self.engine.slot_observations()
        return {"local": local, "state": state}

    # ------------------------------------------------------------------ the env copies
    def _env_copies_for(self, method: str, name: str) -> Sequence[UAVSearchEnv]:
        return self.env_copies

    def _wrapped_env(self) -> UAVSearchEnv:
        return self.env_copies[0]  # a bare view: env_is_wrapped is False but for UAVSearchEnv itself

    def _close_envs(self) -> None:
        for env in self.env_copies:
            env.close()
