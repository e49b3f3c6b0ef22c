r"""The oracle ceiling: the greedy planner fed the true target positions instead of the beliefs.

:class:`OraclePolicy` is privileged: it sees where the targets are, which no searcher does, so its
score is a reference ("how far from the best possible") and not a competitor.  It is handed the
env by the episode loop (:func:`sb3_mprs.rollout.run_episode` calls its ``attach_env`` after each
reset; see :class:`sb3_mprs.rollout.EnvAwarePolicy`), so ``evaluate(OraclePolicy("4v6"), "4v6")``,
``sb3-mprs evaluate oracle`` and the experiment runner fly it like any heuristic.  Where no env is
attached (a VecEnv training loop, :class:`~sb3_mprs.deploy.SearchMission`, ``predict`` alone) its
``predict`` raises a ``RuntimeError`` saying it needs the env.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_mprs.baselines.heuristics.greedy import GreedyBeliefPolicy
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.state import DecodedLocal

__all__ = ["OraclePolicy"]

_ENV_FIELDS = ("grid_size", "n_uavs", "share_positions")
"""The :class:`SearchConfig` fields that fix the observation layout: the env's must equal the policy's."""


class OraclePolicy(GreedyBeliefPolicy):
    r"""The :class:`~sb3_mprs.baselines.GreedyBeliefPolicy` team with the beliefs replaced by the truth.

    **What it sees.**  The true cells of the targets still active (neither found nor escaped), read
    from the attached env (``env.target_positions``, ``env.target_active``), and, like the greedy
    team, each UAV's own cell and heading and its teammates' cells from its local observation.  It
    never reads a belief: neither the coverage map nor the lookahead of the observation, nor the
    env's ``beliefs``.

    **What it does.**  Exactly what the greedy planner does, on the *truth map*
    ``T(g) = number of active targets in cell g`` (the coverage map the team would hold if every
    target's belief were a point mass on its true cell) instead of the coverage map ``C``:

    - claims in agent-index order: UAV ``k`` claims the cell maximising
      ``T(g) * exp(-d_k(g) / distance_scale)`` (Chebyshev ``d_k``) among the cells not blocked by
      the claims of UAVs ``0..k-1`` (``claim_radius``); with one target a cell that is the nearest
      active target no lower-index UAV claimed.  With more UAVs than active targets the later UAVs
      find every target cell blocked and claim their best target ignoring the blocks (greedy's
      crowded rule), so no UAV idles;
    - steering: the action whose next state has the smallest kinematic distance to the claimed
      cell (turns of at most 90 deg, the boundary rule), replanned every step as the targets move;
    - with no active target left (the episode is then over) it flies the Scanline sweep.

    **Why a ceiling and not the optimum.**  A UAV over a target still has to detect it: the sensor
    misses with probability ``1 - p_max`` and a find is confirmed only when the team's posterior
    reaches ``eta_exist`` (the env's rule, on the env's beliefs), and a target may escape over the
    edge before any UAV arrives.  The oracle plans myopically (nearest target, no interception of
    a target's future cells), so it is not an optimal policy; it is the search problem with the
    search taken away, which no searcher that only observes can match on average.

    **The env.**  :meth:`attach_env` is called by :func:`sb3_mprs.rollout.run_episode` after every
    reset; the policy reads that env at each ``predict`` and checks that the observation's UAV cells
    are the env's (an observation of another env is refused).  A batch holds rows of that one env
    (any subset of its UAVs, e.g. the cooperative part of a
    :class:`~sb3_mprs.baselines.MixedTeamPolicy`).

    :param scenario_or_config: scenario name or :class:`SearchConfig` (the observation layout)
    :param seed: accepted for a uniform signature; unused (the oracle is deterministic)
    :param distance_scale: as :class:`~sb3_mprs.baselines.GreedyBeliefPolicy` (``> 0`` or ``math.inf``)
    :param claim_radius: as :class:`~sb3_mprs.baselines.GreedyBeliefPolicy` (``>= 0``)
    """

    def __init__(
        self,
        scenario_or_config: str | SearchConfig,
        seed: int | None = None,
        distance_scale: float = 2.0,
        claim_radius: int = 0,
    ) -> None:
        # the truth map holds target counts: a cell is empty below one target
        super().__init__(scenario_or_config, seed, distance_scale, claim_radius, belief_floor=0.5)
        self.env: Any = None
        """The env attached last (``None`` until :meth:`attach_env`)."""

    def attach_env(self, env: Any) -> None:
        """Fly in ``env`` (a :class:`~sb3_mprs.envs.UAVSearchEnv` or a wrapper of it) from now on.

        :raises TypeError: ``env`` has no ``target_positions`` / ``target_active`` / ``uav_positions`` /
            ``config`` (not a search env)
        :raises ValueError: ``env``'s map size, team size or ``share_positions`` differ from the policy's
        """
        base = getattr(env, "unwrapped", env)
        missing = [a for a in ("target_positions", "target_active", "uav_positions", "config") if not hasattr(base, a)]
        if missing:
            raise TypeError(
                f"env must be a UAVSearchEnv (with target_positions, target_active, uav_positions and "
                f"config), got {env!r} ({type(env).__name__}) without {missing}"
            )
        for name in _ENV_FIELDS:
            ours, theirs = getattr(self.config, name), getattr(base.config, name)
            if ours != theirs:
                raise ValueError(
                    f"env.config.{name} must be {ours!r}, the value of the policy's config, got "
                    f"{theirs!r}; build the OraclePolicy from the env's config"
                )
        self.env = base

    def truth_map(self) -> np.ndarray:
        """``T(g)``: the number of active targets in each cell of the attached env, float ``(G, G)``.

        :raises RuntimeError: no env attached
        """
        env = self._attached()
        g = self.grid_size
        cells = np.asarray(env.target_positions)[np.asarray(env.target_active, dtype=bool)]
        out = np.zeros((g, g), dtype=np.float64)
        np.add.at(out, (cells[:, 0], cells[:, 1]), 1.0)
        return out

    def target_map(self, obs: DecodedLocal) -> np.ndarray:
        """The truth map :meth:`truth_map` for every row, ``(B, G, G)`` (the coverage of ``obs`` is not read).

        :raises RuntimeError: no env attached, or rows whose UAV cells are not the attached env's
        """
        env = self._attached()
        uav_cells = np.asarray(env.uav_positions)[obs.agent_index]
        if not np.array_equal(uav_cells, obs.position):
            raise RuntimeError(
                f"the observed UAV cells {obs.position.tolist()} (UAVs {obs.agent_index.tolist()}) are not those of "
                f"the attached env ({uav_cells.tolist()}): OraclePolicy acts on the env attached last, which "
                "run_episode attaches after each reset; a batch of several envs is not supported"
            )
        return np.broadcast_to(self.truth_map(), (len(obs.position), self.grid_size, self.grid_size))

    def _attached(self) -> Any:
        if self.env is None:
            raise RuntimeError(
                "OraclePolicy needs the env: it reads the true target positions, which no observation holds. "
                "Fly it with sb3_mprs.evaluate, sb3_mprs.rollout.run_episode or record_episode (they call "
                "policy.attach_env(env) after each reset), or call policy.attach_env(env) yourself; it cannot "
                "act from predict(observation) alone, e.g. in a VecEnv training loop or a SearchMission"
            )
        return self.env

    def __repr__(self) -> str:
        return f"OraclePolicy(n_uavs={self.n_uavs}, grid_size={self.grid_size}, attached={self.env is not None})"
