"""What the views of the search world read: the spaces, and the observations of ``B`` worlds.

- :func:`spaces`: the observation space (``Dict`` of ``"local"`` and ``"state"``), the state space and
  the action space of one UAV, which every view of the engine uses;
- :class:`SlotEncoder`: the engine's arrays (UAV cells and headings, step counts, the belief tracker's
  maps and finds) encoded as global states, local observations and each slot's ``"local"`` /
  ``"state"`` rows, with the layouts of :mod:`sb3_mprs.envs.state`.

With numba, the slot rows of the ``"rich"`` local layout are encoded by one compiled kernel
(:mod:`sb3_mprs.envs._kernels`) that does the numpy path's floating-point operations in the same order,
so both give the same bits (``tests/test_engine.py``).
"""

from __future__ import annotations

import gymnasium
import numpy as np

from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.kinematics import DIRECTIONS, N_ACTIONS
from sb3_mprs.envs.state import LocalLayout, StateLayout, _local_cache
from sb3_mprs.envs.tracker import BeliefTracker

__all__ = ["SlotEncoder", "spaces"]


def spaces(config: SearchConfig) -> tuple[gymnasium.spaces.Dict, gymnasium.spaces.Box, gymnasium.spaces.Discrete]:
    """The observation space (``Dict`` of ``"local"`` and ``"state"``), the state space and the action space
    of one UAV; every view of the engine uses these.  The ``"state"`` entry is the critic's input (the global
    state, followed by the agent-specific part of ``config.critic_state``); the state space is the global state."""
    high = float(max(1, config.n_targets))
    layout = StateLayout.from_config(config)
    state_space = gymnasium.spaces.Box(0.0, high, shape=(layout.size,), dtype=np.float32)
    critic_space = gymnasium.spaces.Box(0.0, high, shape=(layout.critic_size,), dtype=np.float32)
    local_space = gymnasium.spaces.Box(0.0, high, shape=(LocalLayout.from_config(config).size,), dtype=np.float32)
    critic = critic_space if layout.agent_size else state_space
    obs_space = gymnasium.spaces.Dict({"local": local_space, "state": critic})
    return obs_space, state_space, gymnasium.spaces.Discrete(N_ACTIONS)


class SlotEncoder:
    """The observations of ``B`` worlds, read from the UAVs' arrays and a :class:`BeliefTracker`.

    The UAV arrays are arguments of every call (the engine makes new ones each step); the beliefs and
    finds are read from ``tracker``.  ``copies`` selects worlds (default: every world), in that order.

    :param config: the worlds' configuration (its layouts, ``max_steps``, ``share_positions``)
    :param tracker: the worlds' belief filter
    :param accelerated: encode the ``"rich"`` slot rows with the compiled kernel (numba must be importable)
    """

    def __init__(self, config: SearchConfig, tracker: BeliefTracker, accelerated: bool = False) -> None:
        self.config = config
        self.tracker = tracker
        self.accelerated = bool(accelerated)
        self.local_layout = LocalLayout.from_config(config)
        self.state_layout = StateLayout.from_config(config)

    def states(
        self, uav_positions: np.ndarray, uav_headings: np.ndarray, steps: np.ndarray, copies: np.ndarray | None = None
    ) -> np.ndarray:
        """Global states ``(len(copies), state_size)`` float32.

        :param uav_positions: int ``(B, N, 2)``
        :param uav_headings: int ``(B, N)``
        :param steps: int ``(B,)`` steps taken in the current episodes
        :param copies: which worlds (default: all)
        """
        idx = slice(None) if copies is None else copies
        return self.state_layout.encode_batch(
            uav_positions[idx],
            uav_headings[idx],
            steps[idx] / self.config.max_steps,
            self.tracker.found[idx],
            self.tracker.beliefs[idx],
        )

    def local_observations(
        self, uav_positions: np.ndarray, uav_headings: np.ndarray, steps: np.ndarray, copies: np.ndarray | None = None
    ) -> np.ndarray:
        """Local observations ``(len(copies), N, local_size)`` float32 (arguments as :meth:`states`)."""
        idx = slice(None) if copies is None else copies
        cfg = self.config
        return self.local_layout.encode_batch(
            uav_positions[idx],
            uav_headings[idx],
            steps[idx] / cfg.max_steps,
            1.0 - self.tracker.found[idx].sum(axis=1) / cfg.n_targets,
            self.tracker.beliefs[idx],
        )

    def slot_observations(
        self, uav_positions: np.ndarray, uav_headings: np.ndarray, steps: np.ndarray, copies: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Each slot's ``"local"`` and ``"state"`` rows (arguments as :meth:`states`): row ``k * N + i`` is UAV
        ``i`` of ``copies[k]``; float32 ``(len * N, local_size)`` and ``(len * N, critic_size)`` (the global state,
        followed by the slot's agent-specific part of ``config.critic_state``)."""
        n = self.config.n_uavs
        if not self.accelerated or self.local_layout.kind != "rich":  # the compiled kernel encodes "rich"
            local = self.local_observations(uav_positions, uav_headings, steps, copies)
            states = self.states(uav_positions, uav_headings, steps, copies)
            if self.state_layout.agent_size == 0:
                return local.reshape(-1, local.shape[-1]), np.repeat(states, n, axis=0)
            critic = self.state_layout.critic_states(states, local)
            return local.reshape(-1, local.shape[-1]), critic.reshape(-1, critic.shape[-1])
        from sb3_mprs.envs import _kernels

        tracker = self.tracker
        idx = np.arange(tracker.n_copies) if copies is None else np.asarray(copies, dtype=np.int64).reshape(-1)
        cfg = self.config
        local = np.empty((len(idx) * n, self.local_layout.size), dtype=np.float32)
        state = np.empty((len(idx) * n, self.state_layout.size), dtype=np.float32)
        cache = _local_cache(n, cfg.grid_size)
        _kernels.encode_kernel(
            idx,
            uav_positions,
            uav_headings,
            steps,
            tracker.found,
            tracker._maps,
            cfg.grid_size,
            tracker._side,
            cfg.max_steps,
            cfg.share_positions,
            cache.cell_class,
            cache.turn_table,
            DIRECTIONS,
            cache.gravity,
            cache.others,
            local,
            state,
        )
        if self.state_layout.agent_size:
            state = self.state_layout.critic_states(state[::n], local.reshape(len(idx), n, -1)).reshape(len(state), -1)
        return local, state
