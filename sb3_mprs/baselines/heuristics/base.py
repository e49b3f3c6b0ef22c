"""The base class of the heuristics: the scenario, the observation parsing and SB3's ``predict``."""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_mprs._validation import check_int
from sb3_mprs.envs.config import SearchConfig, make_config
from sb3_mprs.envs.state import DecodedLocal, LocalLayout

__all__ = ["HeuristicPolicy"]


class HeuristicPolicy:
    """Base class: resolves the scenario, parses observations, and exposes SB3's ``predict``.

    Subclasses implement :meth:`_act` on a :class:`~sb3_mprs.envs.state.DecodedLocal` batch.

    :param scenario_or_config: a scenario name (``"4v6"``, ...) or a :class:`SearchConfig`; the
        observation layout (map size, team size) is taken from it
    :param seed: seed of the policy's random generator (``None``: fresh entropy); the
        deterministic heuristics accept it for a uniform signature and do not use it
    """

    def __init__(self, scenario_or_config: str | SearchConfig, seed: int | None = None) -> None:
        check_int("seed", seed, 0, allow_none=True)
        self.config = make_config(scenario_or_config)
        self.seed = None if seed is None else int(seed)
        self.layout = LocalLayout.from_config(self.config)
        self.n_uavs = self.config.n_uavs
        self.grid_size = self.config.grid_size

    def predict(
        self,
        observation: dict[str, np.ndarray] | np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray | int, Any]:
        """Actions for a batch of UAV observations (SB3's signature).

        :param observation: a dict with key ``"local"`` (other keys, e.g. ``"state"``, are ignored)
            or a bare local-observation array; shape ``(B, L)`` or one ``(L,)``
        :param state: returned unchanged (the policy keeps no hidden state)
        :param episode_start: ignored
        :param deterministic: ignored (the heuristics are deterministic;
            :class:`~sb3_mprs.baselines.heuristics.random_teams.RandomPolicy` is random by definition)
        :return: int actions ``(B,)`` (a Python ``int`` for a single observation) and ``state``
        """
        local, single = self._local_batch(observation)
        actions = self._act(self.layout.decode(local)).astype(np.int64)
        return (int(actions[0]) if single else actions), state

    def _local_batch(self, observation: dict[str, np.ndarray] | np.ndarray) -> tuple[np.ndarray, bool]:
        if isinstance(observation, dict):
            if "local" not in observation:
                raise KeyError(f"observation dict needs a 'local' entry, got keys {sorted(observation)}")
            observation = observation["local"]
        local = np.asarray(observation)
        if local.ndim not in (1, 2) or local.shape[-1] != self.layout.size:
            raise ValueError(
                f"local observations must have shape ({self.layout.size},) or (B, {self.layout.size}) for "
                f"{self.n_uavs} UAVs on a {self.grid_size}x{self.grid_size} map, got {local.shape}"
            )
        return local, local.ndim == 1

    def _act(self, obs: DecodedLocal) -> np.ndarray:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n_uavs={self.n_uavs}, grid_size={self.grid_size})"
