"""Random UAVs and mixed teams: :class:`RandomPolicy`, and :class:`MixedTeamPolicy` (the cooperation ablation)."""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_mprs._validation import check_int
from sb3_mprs.baselines.heuristics.base import HeuristicPolicy
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.kinematics import N_ACTIONS
from sb3_mprs.envs.state import DecodedLocal
from sb3_mprs.rollout import PolicyLike, as_policy, attach_env

__all__ = ["MixedTeamPolicy", "RandomPolicy"]


class RandomPolicy(HeuristicPolicy):
    """Uniformly random actions from a seeded :class:`numpy.random.Generator` (``default_rng(seed)``).

    The same seed and the same sequence of ``predict`` calls (and batch sizes) give the same
    actions; the observation is only used for its batch size.

    :param scenario_or_config: scenario name or :class:`SearchConfig`
    :param seed: seed of the generator (``None``: fresh entropy)
    """

    def __init__(self, scenario_or_config: str | SearchConfig, seed: int | None = None) -> None:
        super().__init__(scenario_or_config, seed)
        self.rng = np.random.default_rng(self.seed)

    def reset(self, seed: int | None = None) -> None:
        """Restart the generator from ``seed`` (default: the constructor's seed)."""
        self.rng = np.random.default_rng(self.seed if seed is None else seed)

    def _act(self, obs: DecodedLocal) -> np.ndarray:
        return self.rng.integers(0, N_ACTIONS, size=len(obs.agent_index))


class MixedTeamPolicy(HeuristicPolicy):
    """Cooperation ablation (paper, Table 6): UAVs with index < ``n_cooperative`` use ``policy``, the rest act randomly.

    A row whose UAV index (read from its observation) is below ``n_cooperative`` is passed to
    ``policy.predict`` in the format it came in (the whole observation dict, rows selected, so
    an SB3 model with a ``Dict`` observation space gets its ``"state"`` too); the other rows get
    :class:`RandomPolicy` actions.  ``policy`` is called with ``state=None`` and
    ``deterministic`` forwarded: recurrent policies are not supported.  ``attach_env`` is forwarded
    to ``policy`` too, so a privileged policy (:class:`~sb3_mprs.baselines.OraclePolicy`) can fly
    the cooperative part of a team.

    :param policy: a :class:`~sb3_mprs.rollout.Policy` (a trained model or a heuristic), or a
        callable ``local (N, L) -> actions (N,)`` (through :func:`~sb3_mprs.rollout.as_policy`)
    :param n_cooperative: number of cooperative UAVs, in ``[0, n_uavs]``
    :param scenario_or_config: scenario name or :class:`SearchConfig`
    :param seed: seed of the random UAVs' generator
    """

    def __init__(
        self,
        policy: PolicyLike,
        n_cooperative: int,
        scenario_or_config: str | SearchConfig,
        seed: int | None = None,
    ) -> None:
        super().__init__(scenario_or_config, seed)
        self.policy = as_policy(policy)
        check_int(f"n_cooperative (of a team of {self.n_uavs})", n_cooperative, 0, self.n_uavs)
        self.n_cooperative = int(n_cooperative)
        self.random = RandomPolicy(self.config, seed)

    def attach_env(self, env: Any) -> None:
        """Hand ``env`` on to ``policy`` if it takes one (:func:`sb3_mprs.rollout.attach_env`), e.g. an oracle."""
        attach_env(self.policy, env)

    def predict(
        self,
        observation: dict[str, np.ndarray] | np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray | int, Any]:
        local, single = self._local_batch(observation)
        batch = local[None] if single else local
        coop = self.layout.decode(batch).agent_index < self.n_cooperative
        actions = self.random.predict(batch[~coop])[0] if (~coop).any() else np.zeros(0, dtype=np.int64)
        out = np.zeros(len(batch), dtype=np.int64)
        out[~coop] = actions
        if coop.any():
            sub = _select(observation, coop, single)
            sub_start = None if episode_start is None else np.asarray(episode_start).reshape(-1)[coop]
            coop_actions, _ = self.policy.predict(sub, state=None, episode_start=sub_start, deterministic=deterministic)
            out[coop] = np.asarray(coop_actions).reshape(-1)
        return (int(out[0]) if single else out), state


def _select(observation: dict[str, np.ndarray] | np.ndarray, mask: np.ndarray, single: bool) -> Any:
    """Rows ``mask`` of a batched observation (dict or array), always returned as a batch."""
    if isinstance(observation, dict):
        return {key: (np.asarray(v)[None] if single else np.asarray(v))[mask] for key, v in observation.items()}
    arr = np.asarray(observation)
    return (arr[None] if single else arr)[mask]
