"""A trained BenchMARL actor behind SB3's ``predict``, so ``evaluate`` scores it like any other policy.

The class imports nothing from BenchMARL, nor from :mod:`~sb3_mprs.baselines.benchmarl_bridge.backend`:
the backend, which builds every ``BenchMARLPolicy`` (training, reloading), hands it the function that
runs the TensorDict module (:func:`~sb3_mprs.baselines.benchmarl_bridge.backend.act`), and
:meth:`BenchMARLPolicy.predict` calls it.  So the extra is there whenever a policy exists, and this
module sits below the backend.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sb3_mprs.baselines.benchmarl_bridge.budget import FrameBudget
from sb3_mprs.envs.config import SearchConfig


class BenchMARLPolicy:
    """A trained BenchMARL actor with SB3's ``predict``: every UAV acts on its own local observation.

    :param module: BenchMARL's policy (a TensorDict module reading ``("agents", "observation")`` and
        writing ``("agents", "action")``)
    :param algorithm: ``"qmix"``, ``"masac"`` or ``"mappo"``
    :param config: the world it was trained on
    :param budget: the training budget
    :param train_seconds: wall time of the training run (without the ``on_eval`` evaluations)
    :param save_dir: BenchMARL's experiment folder (CSV logs, final checkpoint), if one was kept
    :param act: runs ``module`` on local observations, ``act(module, teams, deterministic)`` with ``teams``
        float32 ``(n_teams, n_agents, L)``, returning int64 actions ``(n_teams, n_agents)``
        (:func:`~sb3_mprs.baselines.benchmarl_bridge.backend.act`, which the backend passes)
    """

    acts_on_teams = True
    """Each team's actions depend on its own rows alone: :func:`~sb3_mprs.evaluate` plays many episodes at once
    (:func:`sb3_mprs.rollout.acts_on_teams`)."""

    def __init__(
        self,
        module: Any,
        algorithm: str,
        config: SearchConfig,
        budget: FrameBudget,
        train_seconds: float = math.nan,
        save_dir: Path | None = None,
        *,
        act: Callable[[Any, np.ndarray, bool], np.ndarray],
    ) -> None:
        self.module = module
        self.algorithm = algorithm
        self.config = config
        self.budget = budget
        self.train_seconds = train_seconds
        self.save_dir = save_dir
        self.n_agents = config.n_uavs
        self._act = act

    @property
    def agent_steps(self) -> int:
        """Agent-steps collected in training (see :class:`~sb3_mprs.baselines.benchmarl_bridge.budget.FrameBudget`)."""
        return self.budget.agent_steps

    def predict(
        self,
        obs: Mapping[str, np.ndarray] | np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Actions for a batch of UAVs, in agent order.

        :param obs: ``{"local": (N, L)}`` (the ``"state"`` entry, if any, is ignored) or the ``(N, L)``
            array; ``N`` a multiple of ``n_uavs`` (one or more teams, each in agent order)
        :param state: unused (no recurrent state)
        :param episode_start: unused
        :param deterministic: greedy actions (QMIX: argmax Q; MASAC/MAPPO: the mode); else QMIX acts
            epsilon-greedy with its final epsilon and MASAC/MAPPO sample
        :return: ``(actions (N,) int64, None)``
        :raises ValueError: ``obs`` is not ``(N, L)`` with ``N`` a multiple of ``n_uavs``
        """
        local = obs["local"] if isinstance(obs, Mapping) else obs
        local = np.asarray(local, dtype=np.float32)
        if local.ndim == 1:
            local = local[None]
        if local.ndim != 2 or local.shape[0] % self.n_agents:
            raise ValueError(
                f"obs must be (N, L) local observations with N a multiple of n_uavs={self.n_agents}, got shape "
                f"{local.shape}; pass whole teams, each in agent order"
            )
        teams = local.reshape(-1, self.n_agents, local.shape[-1])
        return self._act(self.module, teams, deterministic).reshape(-1), None

    def __repr__(self) -> str:
        return (
            f"BenchMARLPolicy(algorithm={self.algorithm!r}, n_uavs={self.n_agents}, "
            f"agent_steps={self.agent_steps}, train_seconds={self.train_seconds:.1f})"
        )
