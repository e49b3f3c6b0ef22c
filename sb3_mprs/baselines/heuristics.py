r"""Hand-written search policies with Stable-Baselines3's ``predict`` signature.

Every policy here acts like a trained SB3 model at execution time::

    policy = GreedyBeliefPolicy("4v6")
    actions, _ = policy.predict(obs)          # obs: {"local": (B, L)} or a bare (B, L) / (L,) array

and reads only the UAV's own local observation (``obs["local"]``, decoded with
:class:`~sb3_mprs.envs.state.LocalLayout`): its cell, heading and index, the teammates' cells and
the fused coverage map ``C(g) = sum_j b_j(g)``.  It never reads ``obs["state"]`` or the env.  A
batch may mix UAVs and env copies: every row is decided on its own.  (The one exception to all
this is the privileged ceiling :class:`~sb3_mprs.baselines.oracle.OraclePolicy`, which is handed
the env and reads the true target positions.)

All of them are stateless: the action is a function of the observation alone (the ``state``
argument of :meth:`HeuristicPolicy.predict` is returned unchanged, as SB3 does for a
non-recurrent policy), so an evaluation loop needs nothing but ``predict``.

Kinematic distance
------------------
Two of the policies steer with the *kinematic distance* ``D(x, y, h -> g)``: the fewest steps a
UAV at cell ``(x, y)`` with heading ``h`` needs to reach cell ``g`` under the real action set and
the boundary rule of :mod:`sb3_mprs.envs.kinematics` (turns of at most 90 deg a step, never off
the map).  It is computed exactly by backward dynamic programming over the ``G*G*8`` UAV states
(:func:`distance_to_states`); picking the action whose next state has the smallest ``D`` makes
``D`` fall by exactly one every step.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from sb3_mprs._validation import check_int, check_real
from sb3_mprs.envs.config import SearchConfig, make_config
from sb3_mprs.envs.kinematics import ACTION_TURNS, DIRECTIONS, N_ACTIONS, N_HEADINGS, TURN_TABLE
from sb3_mprs.envs.state import DecodedLocal, LocalLayout
from sb3_mprs.rollout import PolicyLike, as_policy, attach_env

_UNREACHABLE = np.iinfo(np.int32).max // 4


# ---------------------------------------------------------------------------- state graph
def transition_table(grid_size: int) -> tuple[np.ndarray, np.ndarray]:
    """The UAV state graph of one map: where each action leads, and whether it is flown as requested.

    A state is ``s = (x * G + y) * 8 + h`` for cell ``(x, y)`` and heading ``h`` (the heading of the
    last move).

    :param grid_size: cells per side ``G``
    :return: ``next_state`` int ``(G*G*8, 5)`` (the state after each action, boundary rule applied)
        and ``as_requested`` bool ``(G*G*8, 5)`` (the action is flown with the turn it asks for,
        i.e. the boundary rule did not change it)
    """
    g = grid_size
    grid = np.meshgrid(np.arange(g), np.arange(g), np.arange(N_HEADINGS), indexing="ij")
    x, y, h = (a.ravel() for a in grid)
    cx = np.where(x <= 0, 0, np.where(x >= g - 1, 2, 1))
    cy = np.where(y <= 0, 0, np.where(y >= g - 1, 2, 1))
    new_h = TURN_TABLE[cx[:, None], cy[:, None], h[:, None], np.arange(N_ACTIONS)[None]]  # (S, 5)
    nx = x[:, None] + DIRECTIONS[new_h, 0]
    ny = y[:, None] + DIRECTIONS[new_h, 1]
    next_state = (nx * g + ny) * N_HEADINGS + new_h
    as_requested = new_h == (h[:, None] + ACTION_TURNS[None]) % N_HEADINGS
    return next_state, as_requested


def distance_to_states(next_state: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Kinematic distance (steps) from every state to the nearest target state, for several target sets.

    Backward dynamic programming ``D(s) = 1 + min_a D(next(s, a))`` with ``D = 0`` on the targets,
    iterated to its fixed point (as many sweeps as the largest finite distance).

    :param next_state: ``(S, 5)`` from :func:`transition_table`
    :param targets: bool ``(K, S)``, one target set per row
    :return: int ``(K, S)``; states that cannot reach a target get a large sentinel
    """
    dist = np.where(targets, 0, _UNREACHABLE).astype(np.int64)
    while True:
        new = np.minimum(dist, dist[:, next_state].min(axis=2) + 1)
        if np.array_equal(new, dist):
            return dist
        dist = new


def _best_actions(dist_next: np.ndarray, as_requested: np.ndarray) -> np.ndarray:
    """Row-wise action with the smallest distance; ties go to an action flown as requested, then to the lower index.

    :param dist_next: ``(B, 5)`` distance of each action's next state
    :param as_requested: bool ``(B, 5)``
    :return: int ``(B,)``
    """
    key = dist_next.astype(np.int64) * 2 + (~as_requested)
    return key.argmin(axis=1)


# ------------------------------------------------------------------------------ base class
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
        :param deterministic: ignored (the heuristics are deterministic; :class:`RandomPolicy` is
            random by definition)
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


# -------------------------------------------------------------------------------- scanline
def strip_bounds(n_uavs: int, grid_size: int) -> np.ndarray:
    """Rows ``x`` of each UAV's strip: UAV ``k`` sweeps ``lo_k <= x <= hi_k``.

    ``lo_k = floor(k G / N)`` and ``hi_k = floor((k + 1) G / N) - 1``, so the strips tile the map
    and differ in width by at most one; with more UAVs than rows (``N > G``) UAVs share one-row
    strips (``hi_k = lo_k``).

    :return: int ``(n_uavs, 2)`` of ``(lo, hi)``
    """
    k = np.arange(n_uavs)
    lo = k * grid_size // n_uavs
    hi = np.maximum(lo, (k + 1) * grid_size // n_uavs - 1)
    return np.stack([lo, hi], axis=1)


def _heading_of(step: tuple[int, int]) -> int:
    return int(np.flatnonzero((DIRECTIONS == step).all(axis=1))[0])


def _cycle_states(cells: list[tuple[int, int]], grid_size: int) -> list[tuple[int, int]] | None:
    """``(state, action)`` along a closed walk of cells, or ``None`` if it is not flyable as requested.

    State ``i`` is cell ``i`` with the heading of the move into it (from cell ``i - 1``, cyclically);
    its action is the turn to the heading of the move out of it.  Every turn must be one of the
    five actions and every cell on the map; no state may repeat (the walk would be ambiguous).
    """
    n = len(cells)
    headings = []
    for i in range(n):
        step = (cells[i][0] - cells[i - 1][0], cells[i][1] - cells[i - 1][1])
        if max(abs(step[0]), abs(step[1])) != 1:
            return None
        headings.append(_heading_of(step))
    out = []
    for i in range(n):
        turn = (headings[(i + 1) % n] - headings[i]) % N_HEADINGS
        turn = turn - N_HEADINGS if turn > 4 else turn
        if turn not in ACTION_TURNS:
            return None
        x, y = cells[i]
        if not (0 <= x < grid_size and 0 <= y < grid_size):
            return None
        out.append(((x * grid_size + y) * N_HEADINGS + headings[i], int(np.flatnonzero(ACTION_TURNS == turn)[0])))
    if len({s for s, _ in out}) != n:
        return None
    return out


def _comb(lo: int, hi: int, grid_size: int, transpose: bool) -> list[tuple[int, int]] | None:
    """Boustrophedon with a return lane: a closed walk with no revisits (``w * G`` cells).

    Untransposed (lanes along ``y``, one per row ``x`` of the strip, needs an even width ``w``):
    row ``lo`` is flown up over ``y = 1..G-1``, row ``lo+1`` down over ``G-1..1``, and so on; the
    last row ends at ``y = 1``, drops to ``y = 0`` and the walk returns along ``y = 0`` to ``lo``.
    Transposed (lanes along ``x``, one per column ``y``, needs an even ``G``): columns are flown over
    ``x = lo+1..hi`` alternately, and the walk returns along row ``x = lo``.  Every U-turn is two
    90-degree turns, each landing on a new cell, so the sweep wastes no step.
    """
    w = hi - lo + 1
    cells: list[tuple[int, int]] = []
    if not transpose:
        if w % 2:
            return None
        for u in range(w):
            ys = range(1, grid_size) if u % 2 == 0 else range(grid_size - 1, 0, -1)
            cells += [(lo + u, y) for y in ys]
        cells += [(x, 0) for x in range(hi, lo - 1, -1)]
    else:
        if grid_size % 2 or w < 2:
            return None
        for y in range(grid_size):
            xs = range(lo + 1, hi + 1) if y % 2 == 0 else range(hi, lo, -1)
            cells += [(x, y) for x in xs]
        cells += [(lo, y) for y in range(grid_size - 1, -1, -1)]
    return cells


def _snake_with_return(
    lo: int, hi: int, grid_size: int, transpose: bool, next_state: np.ndarray, as_requested: np.ndarray
) -> list[tuple[int, int]] | None:
    """Boustrophedon over every cell of the strip, closed by the shortest flyable way back to its start.

    Used when no revisit-free comb exists (odd width and odd ``G``: on such a strip no closed walk
    of ``w * G`` cells respects the turn limits for ``w = 1`` or ``3``).  The way back is a
    breadth-first search over UAV states flown as requested that avoids the sweep's own states
    (so the walk stays unambiguous); it may leave the strip.
    """
    g = grid_size
    if not transpose:
        cells = [(lo + u, y) for u in range(hi - lo + 1) for y in (range(g) if u % 2 == 0 else range(g - 1, -1, -1))]
    else:
        cells = [(x, y) for y in range(g) for x in (range(lo, hi + 1) if y % 2 == 0 else range(hi, lo - 1, -1))]
    if len(cells) < 2:
        return None
    # states of the sweep (arrival heading), the first one excepted (its heading is set by the way back)
    sweep = {
        (c[0] * g + c[1]) * N_HEADINGS + _heading_of((c[0] - p[0], c[1] - p[1]))
        for p, c in zip(cells[:-1], cells[1:], strict=True)
    }
    first, second = cells[0], cells[1]
    out_heading = _heading_of((second[0] - first[0], second[1] - first[1]))
    goal = {
        (first[0] * g + first[1]) * N_HEADINGS + h
        for h in range(N_HEADINGS)
        if min((out_heading - h) % N_HEADINGS, (h - out_heading) % N_HEADINGS) <= 2
    }
    last, before = cells[-1], cells[-2]
    start = (last[0] * g + last[1]) * N_HEADINGS + _heading_of((last[0] - before[0], last[1] - before[1]))
    parent = {start: -1}
    frontier = [start]
    found = -1
    while frontier and found < 0:
        nxt = []
        for s in frontier:
            for a in range(N_ACTIONS):
                t = int(next_state[s, a])
                if not as_requested[s, a] or t in parent or (t in sweep and t not in goal):
                    continue
                parent[t] = s
                if t in goal:
                    found = t
                    break
                nxt.append(t)
            if found >= 0:
                break
        frontier = nxt
    if found < 0:
        return None
    back = []
    s = parent[found]
    while s != start:
        back.append(((s // N_HEADINGS) // g, (s // N_HEADINGS) % g))
        s = parent[s]
    return cells + back[::-1]


class ScanlinePolicy(HeuristicPolicy):
    """Lawnmower sweep: one strip of rows per UAV, flown boustrophedon with 1-cell lane spacing, forever.

    **Rule.**  The map's rows ``x`` are split into contiguous strips, one per UAV
    (:func:`strip_bounds`, by the UAV's index read from its observation).  Each strip has a fixed
    closed route that visits every cell of the strip:

    - lanes one cell apart (the sensor sees the UAV's own cell), flown alternately up and down;
      a U-turn is two consecutive 90-degree turns (left-left or right-right), and each of the two
      turn steps lands on a new cell, so turning costs no extra step;
    - if the strip's width ``w`` or the map size ``G`` is even, the route is a comb with a return
      lane and has exactly ``w * G`` steps (no cell twice);
    - if both are odd (e.g. a 3-row strip of the 15 x 15 map) no such route exists, and the sweep
      is closed by the shortest flyable way back to its first cell (about ``G`` extra steps).

    A UAV on its route follows it; a UAV anywhere else (at the start, or in another strip) flies
    the kinematically shortest way to the nearest state of its route ("first flies to its
    strip") and joins it there; after one lap every cell of its strip has been seen and the lap
    repeats ("restarts the sweep").

    **Statelessness.**  The rule is a lookup table ``action[agent, x, y, heading]`` built once
    from the route (on it: the route's turn; off it: the action whose next state is nearest the
    route, ties to straight first), so the action depends on the observation alone.

    :param scenario_or_config: scenario name or :class:`SearchConfig`
    :param seed: accepted for a uniform signature; unused
    """

    def __init__(self, scenario_or_config: str | SearchConfig, seed: int | None = None) -> None:
        super().__init__(scenario_or_config, seed)
        g = self.grid_size
        self.strips = strip_bounds(self.n_uavs, g)
        next_state, as_requested = transition_table(g)
        self._next_state, self._as_requested = next_state, as_requested
        self.routes: list[list[tuple[int, int]]] = []
        """Route of each UAV: the cells of one lap, in order."""
        n_states = g * g * N_HEADINGS
        self._table = np.zeros((self.n_uavs, n_states), dtype=np.int64)
        cache: dict[tuple[int, int], tuple[list[tuple[int, int]], np.ndarray]] = {}
        for k, (lo, hi) in enumerate(self.strips.tolist()):
            if (lo, hi) not in cache:
                cache[lo, hi] = self._build(lo, hi)
            route, table = cache[lo, hi]
            self.routes.append(route)
            self._table[k] = table

    def _build(self, lo: int, hi: int) -> tuple[list[tuple[int, int]], np.ndarray]:
        g = self.grid_size
        candidates = [_comb(lo, hi, g, transpose=False), _comb(lo, hi, g, transpose=True)]
        candidates += [_snake_with_return(lo, hi, g, t, self._next_state, self._as_requested) for t in (False, True)]
        best: tuple[list[tuple[int, int]], list[tuple[int, int]]] | None = None
        for cells in candidates:
            if cells is None:
                continue
            states = _cycle_states(cells, g)
            if states is not None and (best is None or len(cells) < len(best[0])):
                best = (cells, states)
        if best is None:  # pragma: no cover - every strip of a map with G >= 3 has a snake route
            raise RuntimeError(f"no flyable sweep route for strip x in [{lo}, {hi}] on a {g}x{g} map")
        cells, states = best
        on_route = np.zeros((1, g * g * N_HEADINGS), dtype=bool)
        route_state = np.array([s for s, _ in states])
        on_route[0, route_state] = True
        dist = distance_to_states(self._next_state, on_route)[0]
        table = _best_actions(dist[self._next_state], self._as_requested)
        table[route_state] = [a for _, a in states]
        return cells, table

    def _act(self, obs: DecodedLocal) -> np.ndarray:
        return self._table[obs.agent_index, _state_index(obs, self.grid_size)]


def _state_index(obs: DecodedLocal, grid_size: int) -> np.ndarray:
    return (obs.position[:, 0] * grid_size + obs.position[:, 1]) * N_HEADINGS + obs.heading


# ---------------------------------------------------------------------------- greedy belief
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
    applied) has the smallest kinematic distance to its claimed cell (see the module docstring;
    it accounts for the current heading and the turn limits), ties to an action flown as
    requested, then straight first.  The kinematic distance then falls by one every step.

    **Fallback.**  If the coverage map is below ``belief_floor`` everywhere (nothing left to find)
    the UAV flies the :class:`ScanlinePolicy` sweep.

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
        self._sweep = ScanlinePolicy(self.config)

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
        state = _state_index(obs, self.grid_size)
        nxt = self._next_state[state]  # (B, 5)
        target_map = self.target_map(obs)
        goals = self.claims(obs, target_map)
        dist = self.goal_distance(goals)
        dist_next = np.take_along_axis(dist, nxt, axis=1)
        actions = _best_actions(dist_next, self._as_requested[state])
        empty = target_map.reshape(len(state), -1).max(axis=1) <= self.belief_floor
        if empty.any():
            actions[empty] = self._sweep._act(_rows(obs, empty))
        return actions


def _rows(obs: DecodedLocal, mask: np.ndarray) -> DecodedLocal:
    return DecodedLocal(**{f.name: getattr(obs, f.name)[mask] for f in dataclasses.fields(obs)})


# --------------------------------------------------------------------------------- random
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


# ---------------------------------------------------------------------------- mixed team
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
