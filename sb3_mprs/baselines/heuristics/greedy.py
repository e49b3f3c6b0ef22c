"""The greedy belief planner: :class:`GreedyBeliefPolicy`, claims without communication and kinematic steering."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from sb3_mprs._validation import check_int, check_real
from sb3_mprs.baselines.heuristics.base import HeuristicPolicy
from sb3_mprs.baselines.heuristics.scanline import ScanlinePolicy
from sb3_mprs.baselines.heuristics.state_graph import best_actions, distance_to_states, state_index, transition_table
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.kinematics import N_HEADINGS
from sb3_mprs.envs.state import DecodedLocal

__all__ = ["GreedyBeliefPolicy"]


class GreedyBeliefPolicy(HeuristicPolicy):
    r"""Each UAV flies towards the best unclaimed cell of the coverage map, replanning every step.

    **Claims.**  Every UAV reads the same information from its own observation: the fused
    coverage map ``C`` (the Bayesian belief after every no-detection so far, shared by all UAVs)
    and all UAVs' cells (its own plus its teammates', in index order).  From it, each UAV
    computes the same assignment, in agent-index order ``k = 0, 1, ...``:

    - UAV ``k`` claims the cell maximising ``score_k(g) = C(g) * exp(-d_k(g) / distance_scale)``
      over the cells not blocked by UAVs ``0..k-1``, where ``d_k(g)`` is the Chebyshev distance
      (king moves) from UAV ``k``'s cell (headings are not shared, so the assignment ignores
      them); ties go to the first cell in row-major order;
    - the claim blocks every cell within Chebyshev distance ``claim_radius`` of it for UAVs
      ``k+1, ...``;
    - if no unblocked cell has coverage above ``belief_floor`` (small maps, crowded teams), UAV
      ``k`` claims its best cell ignoring the blocks.

    Only UAV ``k``'s own claim is used by UAV ``k``; the others are computed to know what is
    blocked.  Without ``share_positions`` a UAV knows no teammate and claims alone.

    **Steering.**  Among the five actions, the UAV takes the one whose next state (boundary rule
    applied) has the smallest kinematic distance to its claimed cell (see
    :mod:`~sb3_mprs.baselines.heuristics.state_graph`; it accounts for the current heading and the
    turn limits), ties to an action flown as requested, then straight first.  The kinematic distance
    then falls by one every step.

    **Fallback.**  If the coverage map is below ``belief_floor`` everywhere (nothing left to find)
    the UAV flies the :class:`~sb3_mprs.baselines.heuristics.scanline.ScanlinePolicy` sweep.

    **Defaults.**  A strong distance discount (``distance_scale = 2``) and blocking only the claimed
    cell itself (``claim_radius = 0``), chosen by measurement (the baselines page gives the figures).

    :param scenario_or_config: scenario name or :class:`SearchConfig`
    :param seed: accepted for a uniform signature; unused
    :param distance_scale: ``L`` of the distance discount ``exp(-d / L)``, in cells, ``> 0``;
        ``math.inf`` disables the discount (pure highest-belief claims)
    :param claim_radius: Chebyshev radius (cells, ``>= 0``) a claim blocks for later UAVs
    :param belief_floor: coverage at or below which a cell counts as empty, ``>= 0``
    """

    def __init__(
        self,
        scenario_or_config: str | SearchConfig,
        seed: int | None = None,
        distance_scale: float = 2.0,
        claim_radius: int = 0,
        belief_floor: float = 1e-6,
    ) -> None:
        super().__init__(scenario_or_config, seed)
        if distance_scale != math.inf:  # math.inf (no discount) is allowed
            check_real("distance_scale (or math.inf)", distance_scale, 0.0, low_open=True)
        check_int("claim_radius", claim_radius, 0)
        check_real("belief_floor", belief_floor, 0.0)
        self.distance_scale = float(distance_scale)
        self.claim_radius = int(claim_radius)
        self.belief_floor = float(belief_floor)
        g = self.grid_size
        self._next_state, self._as_requested = transition_table(g)
        cells = np.stack(np.meshgrid(np.arange(g), np.arange(g), indexing="ij"), axis=-1).reshape(-1, 2)
        self._cells = cells  # (G*G, 2), row-major: index x * G + y
        self._goal_distance: dict[int, np.ndarray] = {}
        self._sweep = ScanlinePolicy(self.config, pattern="rows")  # the fallback of the runs made so far

    # claims ------------------------------------------------------------------------------
    def team_positions(self, obs: DecodedLocal) -> np.ndarray:
        """All UAVs' cells in index order, ``(B, N, 2)``, rebuilt from each row's own cell and teammates.

        Without shared positions only the own UAV is known: ``(B, 1, 2)``.
        """
        if obs.teammates.shape[1] == 0:
            return obs.position[:, None, :]
        b, n = len(obs.position), self.n_uavs
        team = np.empty((b, n, 2), dtype=np.int64)
        slot = np.arange(n)[None, :]
        own = slot == obs.agent_index[:, None]  # (B, N)
        team[own] = obs.position
        # teammates fill the other slots in index order
        team[~own] = obs.teammates.reshape(-1, 2)
        return team

    def target_map(self, obs: DecodedLocal) -> np.ndarray:
        """The map the claims are scored on, ``(B, G, G)``: here the fused coverage map ``C`` of each row.

        :class:`~sb3_mprs.baselines.OraclePolicy` overrides it with the true positions of the targets.
        """
        return obs.coverage

    def assignment(self, obs: DecodedLocal, target_map: np.ndarray | None = None) -> np.ndarray:
        """The claims of the whole team as each row's UAV computes them: flat cells ``x * G + y``, ``(B, N)``.

        Every UAV of one env copy computes the same row (see the class docstring); without shared
        positions the row has one entry, the UAV's own claim.

        :param obs: the decoded observations
        :param target_map: ``(B, G, G)``, the map to score (default: :meth:`target_map` of ``obs``)
        """
        team = self.team_positions(obs)
        b, n, g = team.shape[0], team.shape[1], self.grid_size
        cov = (self.target_map(obs) if target_map is None else target_map).reshape(b, g * g)
        blocked = np.zeros((b, g * g), dtype=bool)
        claims = np.zeros((b, n), dtype=np.int64)
        rows = np.arange(b)
        empty = cov <= self.belief_floor
        for k in range(n):
            d = np.abs(self._cells[None, :, :] - team[:, k, None, :]).max(axis=2)  # (B, G*G) Chebyshev
            score = cov * np.exp(-d / self.distance_scale) if math.isfinite(self.distance_scale) else cov
            free = np.where(blocked | empty, -1.0, score)
            pick = free.argmax(axis=1)
            crowded = free[rows, pick] < 0.0
            if crowded.any():
                pick[crowded] = score[crowded].argmax(axis=1)
            claims[:, k] = pick
            if k + 1 < n:
                near = np.abs(self._cells[None, :, :] - self._cells[pick][:, None, :]).max(axis=2)
                blocked |= near <= self.claim_radius
        return claims

    def claims(self, obs: DecodedLocal, target_map: np.ndarray | None = None) -> np.ndarray:
        """The cell each row's UAV claims (flat ``x * G + y``), ``(B,)``; ``target_map``: see :meth:`assignment`."""
        claims = self.assignment(obs, target_map)
        own = obs.agent_index if claims.shape[1] > 1 else np.zeros_like(obs.agent_index)
        return claims[np.arange(len(own)), own]

    # steering ----------------------------------------------------------------------------
    def goal_distance(self, goals: np.ndarray) -> np.ndarray:
        """Kinematic distance from every UAV state to each goal cell, ``(len(goals), G*G*8)`` (cached per cell)."""
        missing = [int(c) for c in np.unique(goals) if int(c) not in self._goal_distance]
        if missing:
            if len(self._goal_distance) + len(missing) > 4096:
                self._goal_distance.clear()
            targets = np.zeros((len(missing), self._next_state.shape[0]), dtype=bool)
            for i, c in enumerate(missing):
                targets[i, c * N_HEADINGS : (c + 1) * N_HEADINGS] = True
            for c, row in zip(missing, distance_to_states(self._next_state, targets), strict=True):
                self._goal_distance[c] = row.astype(np.int32)
        return np.stack([self._goal_distance[int(c)] for c in goals])

    def _act(self, obs: DecodedLocal) -> np.ndarray:
        state = state_index(obs, self.grid_size)
        nxt = self._next_state[state]  # (B, 5)
        target_map = self.target_map(obs)
        goals = self.claims(obs, target_map)
        dist = self.goal_distance(goals)
        dist_next = np.take_along_axis(dist, nxt, axis=1)
        actions = best_actions(dist_next, self._as_requested[state])
        empty = target_map.reshape(len(state), -1).max(axis=1) <= self.belief_floor
        if empty.any():
            actions[empty] = self._sweep._act(_rows(obs, empty))
        return actions


def _rows(obs: DecodedLocal, mask: np.ndarray) -> DecodedLocal:
    return DecodedLocal(**{f.name: getattr(obs, f.name)[mask] for f in dataclasses.fields(obs)})
