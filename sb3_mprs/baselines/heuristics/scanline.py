"""The paper's Scanline, a fixed coverage sweep: :class:`ScanlinePolicy` (rings, or the legacy :func:`strip_bounds`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from sb3_mprs._validation import check_choice, check_int
from sb3_mprs.baselines.heuristics.base import HeuristicPolicy
from sb3_mprs.baselines.heuristics.rings import (
    cycle_states,
    heading_of,
    join_loops,
    ring_assignment,
    ring_cells,
    ring_insets,
)
from sb3_mprs.baselines.heuristics.state_graph import best_actions, distance_to_states, state_index, transition_table
from sb3_mprs.envs.belief import sensor_footprint
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.kinematics import N_ACTIONS, N_HEADINGS
from sb3_mprs.envs.state import DecodedLocal

__all__ = ["PATTERNS", "ScanlinePolicy", "footprint_reach", "strip_bounds"]

PATTERNS = ("rings", "rows")
"""Choices of ``ScanlinePolicy(pattern=...)``: ``"rings"`` (the default) and ``"rows"`` (the sweep before 0.2)."""


def footprint_reach(config: SearchConfig) -> int:
    """How many cells the sensor footprint reaches to each side of the UAV (Chebyshev radius; 1 for the 3 x 3 block)."""
    offsets, _ = sensor_footprint(config.sensor_lambda, config.p_max, config.p_min)
    return int(np.abs(offsets).max())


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
        (c[0] * g + c[1]) * N_HEADINGS + heading_of((c[0] - p[0], c[1] - p[1]))
        for p, c in zip(cells[:-1], cells[1:], strict=True)
    }
    first, second = cells[0], cells[1]
    out_heading = heading_of((second[0] - first[0], second[1] - first[1]))
    goal = {
        (first[0] * g + first[1]) * N_HEADINGS + h
        for h in range(N_HEADINGS)
        if min((out_heading - h) % N_HEADINGS, (h - out_heading) % N_HEADINGS) <= 2
    }
    last, before = cells[-1], cells[-2]
    start = (last[0] * g + last[1]) * N_HEADINGS + heading_of((last[0] - before[0], last[1] - before[1]))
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
    """The paper's Scanline: a fixed coverage sweep, each UAV on a closed route of its own, forever.

    **Rings** (``pattern="rings"``, the default).  The UAVs fly concentric square loops around the
    map's centre (:mod:`~sb3_mprs.baselines.heuristics.rings`), spaced one footprint width
    ``2q + 1`` apart (``q`` = :func:`footprint_reach`; 3 cells for the 3 x 3 block, 1 for the own cell),
    so the rings' sensor bands tile the map inwards from the outermost ring, which lies ``inset``
    cells in from the edge.  Each ring is a closed route with four 90-degree corners and no
    revisit; UAVs are shared out over the rings in proportion to their lengths and fly them in
    alternating directions (:func:`~sb3_mprs.baselines.heuristics.rings.ring_assignment`; with
    fewer UAVs than rings a UAV flies a group of neighbouring rings joined by short transits).
    Three choices, each measured (the baselines page gives the figures):

    - *lane spacing = footprint width*: one-cell lanes see every cell three times per lap with the
      3 x 3 footprint and make a lap three times as long;
    - *short laps*: a ring is revisited every ``4a / k`` steps (side ``a``, ``k`` UAVs on it), well
      inside the few dozen steps in which a target is found or escapes;
    - *the edge row is left out* (``inset = q + 1``, the default): a target that starts on the edge
      usually steps off the map within a few steps, so the outer ring flies where a find is still
      likely; its band still reaches the second row.

    **Rows** (``pattern="rows"``, the sweep of versions before 0.2, kept for the runs made with it).
    The map's rows ``x`` are split into contiguous strips, one per UAV (:func:`strip_bounds`, by the
    UAV's index), each flown boustrophedon with lanes one cell apart; a U-turn is two consecutive
    90-degree turns, each landing on a new cell.  If the strip's width ``w`` or the map size ``G`` is
    even the route is a comb with a return lane of exactly ``w * G`` steps; if both are odd it is
    closed by the shortest flyable way back to its first cell (about ``G`` extra steps).

    **Following a route.**  A UAV on its route follows it; a UAV anywhere else (at the start) flies
    the kinematically shortest way to the nearest state of its route and joins it there.  The rule is
    a lookup table ``action[agent, x, y, heading]`` built once from the routes (on a route: its turn;
    off it: the action whose next state is nearest the route, ties to straight first), so the
    action depends on the observation alone (the UAV's cell, heading and index), never on the beliefs.

    :param scenario_or_config: scenario name or :class:`SearchConfig`
    :param seed: accepted for a uniform signature; unused
    :param pattern: ``"rings"`` or ``"rows"`` (:data:`PATTERNS`)
    :param inset: rings only: the outermost ring's distance from the edge in cells, ``>= 0``
        (``None``: ``footprint_reach + 1``); a map too small for it gets its innermost ring
    :raises ValueError: a ``pattern`` not in :data:`PATTERNS`, a negative ``inset``, an ``inset`` with ``"rows"``
    :raises TypeError: an ``inset`` that is not an int
    """

    def __init__(
        self,
        scenario_or_config: str | SearchConfig,
        seed: int | None = None,
        pattern: str = "rings",
        inset: int | None = None,
    ) -> None:
        super().__init__(scenario_or_config, seed)
        self.check_options({"pattern": pattern, "inset": inset}, "ScanlinePolicy.{key}")
        self.pattern = pattern
        g = self.grid_size
        self._next_state, self._as_requested = transition_table(g)
        self.routes: list[list[tuple[int, int]]] = []
        """Route of each UAV: the cells of one lap, in order."""
        self._table = np.zeros((self.n_uavs, g * g * N_HEADINGS), dtype=np.int64)
        if pattern == "rows":
            self.strips = strip_bounds(self.n_uavs, g)
            """Rows pattern: ``(n_uavs, 2)`` rows ``(lo, hi)`` of each UAV's strip."""
            keys = [tuple(b) for b in self.strips.tolist()]
            build = {key: self._rows_route(*key) for key in set(keys)}
            routes = [build[key] for key in keys]
        else:
            reach = footprint_reach(self.config)
            self.inset = reach + 1 if inset is None else int(inset)
            """Rings pattern: the outermost ring's requested inset."""
            self.ring_insets = ring_insets(g, 2 * reach + 1, self.inset)
            """Rings pattern: the inset of every ring, outer first."""
            loops = [ring_cells(g, r) for r in self.ring_insets]
            self.assignment = ring_assignment(self.n_uavs, [len(c) for c in loops])
            """Rings pattern: per UAV, its rings (indices into :attr:`ring_insets`) and if counter-clockwise."""
            routes = [self._rings_route(tuple(rings), ccw, loops) for rings, ccw in self.assignment]
        cache: dict[tuple[tuple[int, int], ...], np.ndarray] = {}
        for k, cells in enumerate(routes):
            key = tuple(cells)
            if key not in cache:
                cache[key] = self._follow_table(cells)
            self.routes.append(cells)
            self._table[k] = cache[key]

    @staticmethod
    def check_options(options: Mapping[str, Any], name: str) -> None:
        """Check the values of ``pattern`` and ``inset`` (either may be left out), and that they go together.

        :param options: option -> value
        :param name: how a message names one value, a format string of ``key`` (``"ScanlinePolicy.{key}"``)
        :raises TypeError: ``inset`` not an int nor ``None``
        :raises ValueError: a ``pattern`` not in :data:`PATTERNS`, a negative ``inset``, an ``inset`` for ``"rows"``
        """
        pattern = options.get("pattern", "rings")
        check_choice(name.format(key="pattern"), pattern, PATTERNS)
        inset = options.get("inset")
        check_int(name.format(key="inset"), inset, 0, allow_none=True)
        if inset is not None and pattern != "rings":
            raise ValueError(
                f"{name.format(key='inset')} applies to pattern 'rings' only, got inset={inset!r} with "
                f"pattern={pattern!r}; leave inset out (None) for 'rows'"
            )

    def _rings_route(
        self, rings: tuple[int, ...], ccw: bool, loops: list[list[tuple[int, int]]]
    ) -> list[tuple[int, int]]:
        chosen = [loops[k] if ccw else [loops[k][0], *loops[k][:0:-1]] for k in rings]
        if len(chosen) == 1:
            return chosen[0]
        return join_loops(chosen, self.grid_size, self._next_state, self._as_requested)

    def _rows_route(self, lo: int, hi: int) -> list[tuple[int, int]]:
        g = self.grid_size
        candidates = [_comb(lo, hi, g, transpose=False), _comb(lo, hi, g, transpose=True)]
        candidates += [_snake_with_return(lo, hi, g, t, self._next_state, self._as_requested) for t in (False, True)]
        best: list[tuple[int, int]] | None = None
        for cells in candidates:
            if cells is not None and cycle_states(cells, g) is not None and (best is None or len(cells) < len(best)):
                best = cells
        if best is None:  # pragma: no cover - every strip of a map with G >= 3 has a snake route
            raise RuntimeError(f"no flyable sweep route for strip x in [{lo}, {hi}] on a {g}x{g} map")
        return best

    def _follow_table(self, cells: list[tuple[int, int]]) -> np.ndarray:
        """The action of every UAV state for flying route ``cells``: its turn on it, the way to it elsewhere."""
        g = self.grid_size
        states = cycle_states(cells, g)
        if states is None:  # pragma: no cover - every route built here is flyable
            raise RuntimeError(f"the sweep route {cells} is not flyable on a {g}x{g} map")
        on_route = np.zeros((1, g * g * N_HEADINGS), dtype=bool)
        route_state = np.array([s for s, _ in states])
        on_route[0, route_state] = True
        dist = distance_to_states(self._next_state, on_route)[0]
        table = best_actions(dist[self._next_state], self._as_requested)
        table[route_state] = [a for _, a in states]
        return table

    def _act(self, obs: DecodedLocal) -> np.ndarray:
        return self._table[obs.agent_index, state_index(obs, self.grid_size)]

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n_uavs={self.n_uavs}, grid_size={self.grid_size}, pattern={self.pattern!r})"
