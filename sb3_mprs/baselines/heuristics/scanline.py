"""The lawnmower sweep (the paper's Scanline): :class:`ScanlinePolicy` and its strips, :func:`strip_bounds`."""

from __future__ import annotations

import numpy as np

from sb3_mprs.baselines.heuristics.base import HeuristicPolicy
from sb3_mprs.baselines.heuristics.state_graph import best_actions, distance_to_states, state_index, transition_table
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.kinematics import ACTION_TURNS, DIRECTIONS, N_ACTIONS, N_HEADINGS
from sb3_mprs.envs.state import DecodedLocal

__all__ = ["ScanlinePolicy", "strip_bounds"]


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
        table = best_actions(dist[self._next_state], self._as_requested)
        table[route_state] = [a for _, a in states]
        return cells, table

    def _act(self, obs: DecodedLocal) -> np.ndarray:
        return self._table[obs.agent_index, state_index(obs, self.grid_size)]
