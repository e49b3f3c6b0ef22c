r"""Concentric-ring sweep routes (pure numpy): :func:`ring_insets`, :func:`ring_cells`, :func:`ring_assignment`.

The default :class:`~sb3_mprs.baselines.heuristics.scanline.ScanlinePolicy` flies closed square loops
("rings") around the map's centre, one footprint apart, so that their sensor bands tile the map
inwards from the outermost ring.  On a ``G x G`` map the ring at *inset* ``r`` is the square loop
through the cells at Chebyshev distance ``r`` from the edge, ``r <= x, y <= G - 1 - r``; its side is
``a = G - 1 - 2r`` cells and it has ``4a`` cells (``a >= 1``).  With a footprint that reaches ``q``
cells to each side (``q = 1`` for the 3 x 3 block) a ring's band covers insets ``r - q .. r + q``, so
rings spaced ``2q + 1`` apart leave no inset between their bands uncovered:

.. math::  r_k = r_0 + k\,(2q + 1), \qquad k = 0, 1, \dots \quad \text{while } G - 1 - 2 r_k \ge 1.

Every function here is geometry only: the routes do not depend on the beliefs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sb3_mprs.envs.kinematics import ACTION_TURNS, DIRECTIONS, N_ACTIONS, N_HEADINGS

__all__ = ["cycle_states", "heading_of", "join_loops", "ring_assignment", "ring_cells", "ring_insets"]

Cell = tuple[int, int]


def heading_of(step: tuple[int, int]) -> int:
    """The heading (``0..7``) of a king move ``(dx, dy)``."""
    return int(np.flatnonzero((DIRECTIONS == step).all(axis=1))[0])


def cycle_states(cells: Sequence[Cell], grid_size: int) -> list[tuple[int, int]] | None:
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
        headings.append(heading_of(step))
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


def ring_insets(grid_size: int, spacing: int, first: int) -> list[int]:
    """Insets ``first, first + spacing, ...`` of the rings that fit a ``grid_size`` map (side ``G - 1 - 2r >= 1``).

    If not even the first ring fits (a small map), the innermost ring that does, ``(G - 2) // 2``.

    :param grid_size: cells per side ``G >= 2``
    :param spacing: insets between neighbouring rings, ``>= 1`` (the footprint's width ``2q + 1``)
    :param first: inset of the outermost ring, ``>= 0``
    """
    insets = list(range(first, grid_size, spacing))
    fit = [r for r in insets if grid_size - 1 - 2 * r >= 1]
    return fit or [(grid_size - 2) // 2]


def ring_cells(grid_size: int, inset: int, counter_clockwise: bool = True) -> list[Cell]:
    """The cells of the ring at ``inset``, in flying order, starting at its corner ``(inset, inset)``.

    Counter-clockwise (``x`` increasing first) or clockwise; ``4 * (G - 1 - 2 * inset)`` cells, each
    corner a 90-degree turn.
    """
    a, b = inset, grid_size - 1 - inset
    if b - a < 1:
        raise ValueError(f"a ring at inset {inset} does not fit a {grid_size}x{grid_size} map (side {b - a} < 1)")
    cells = [(x, a) for x in range(a, b)] + [(b, y) for y in range(a, b)]
    cells += [(x, b) for x in range(b, a, -1)] + [(a, y) for y in range(b, a, -1)]
    return cells if counter_clockwise else [cells[0], *cells[:0:-1]]


def ring_assignment(n_uavs: int, lengths: Sequence[int]) -> list[tuple[list[int], bool]]:
    """Which rings each UAV flies, and in which direction: ``[(ring indices, counter_clockwise), ...]``.

    - At least as many UAVs as rings: every ring gets one UAV or more, in proportion to its length
      (the quota ``N * L_k / sum(L)``, at least 1, rounded by largest remainder), so that every
      ring is revisited about equally often.  UAVs are handed out in index order, outer rings first;
      UAVs that share a ring alternate in direction (counter-clockwise first), so that they cross
      instead of flying in a bunch.
    - Fewer UAVs than rings: the rings are split into ``N`` contiguous groups (outer to inner) of the
      most even total length (the longest group as short as possible); each UAV flies its group,
      counter-clockwise.

    :param n_uavs: team size ``N >= 1``
    :param lengths: cells of each ring, outer first
    """
    n_rings = len(lengths)
    if n_uavs >= n_rings:
        quota = n_uavs * np.asarray(lengths, dtype=float) / float(sum(lengths))
        counts = np.maximum(1, np.floor(quota)).astype(int)
        while counts.sum() < n_uavs:
            counts[int(np.argmax(quota - counts))] += 1
        while counts.sum() > n_uavs:
            spare = np.where(counts > 1, quota - counts, np.inf)
            counts[int(np.argmin(spare))] -= 1
        return [([k], j % 2 == 0) for k, c in enumerate(counts.tolist()) for j in range(c)]
    return [(group, True) for group in _contiguous_groups(list(lengths), n_uavs)]


def _contiguous_groups(lengths: list[int], n_groups: int) -> list[list[int]]:
    """Split ``0..len-1`` into ``n_groups`` contiguous non-empty runs minimising the largest sum (exact DP)."""
    n = len(lengths)
    prefix = np.concatenate([[0], np.cumsum(lengths)])
    best = {(0, 0): (0.0, -1)}  # (items, groups) -> (largest sum, previous cut)
    for g in range(1, n_groups + 1):
        for i in range(g, n - (n_groups - g) + 1):
            options = [
                (max(best[j, g - 1][0], float(prefix[i] - prefix[j])), j) for j in range(g - 1, i) if (j, g - 1) in best
            ]
            best[i, g] = min(options)
    cuts, i = [], n
    for g in range(n_groups, 0, -1):
        j = best[i, g][1]
        cuts.append(list(range(j, i)))
        i = j
    return cuts[::-1]


def join_loops(
    loops: Sequence[Sequence[Cell]], grid_size: int, next_state: np.ndarray, as_requested: np.ndarray
) -> list[Cell]:
    """One closed route that flies each loop once in turn, joined by the shortest flyable transits.

    Loop ``i + 1`` is entered at whichever of its own states (cell and along-loop heading) the UAV
    reaches first from the end of loop ``i`` (the loop is rotated to start there); the last loop
    flies back to the first one's start.  Transits use only actions flown as requested and avoid
    every state of the loops, so the route never repeats a state (:func:`cycle_states` accepts it).

    :param loops: closed cell walks (each one flyable on its own)
    :param next_state: ``(S, 5)`` of :func:`~sb3_mprs.baselines.heuristics.state_graph.transition_table`
    :param as_requested: ``(S, 5)`` of the same
    :raises RuntimeError: no transit exists (does not happen on maps of side 3 or more)
    """
    g = grid_size

    def states(loop: Sequence[Cell]) -> list[int]:
        return [
            (c[0] * g + c[1]) * N_HEADINGS + heading_of((c[0] - p[0], c[1] - p[1]))
            for p, c in zip([loop[-1], *loop[:-1]], loop, strict=True)
        ]

    loop_states = [states(loop) for loop in loops]
    reserved = {s for ls in loop_states for s in ls}
    route: list[Cell] = list(loops[0])
    for i in range(1, len(loops) + 1):
        last = route[-1]
        here = (last[0] * g + last[1]) * N_HEADINGS + heading_of((last[0] - route[-2][0], last[1] - route[-2][1]))
        goals = set(loop_states[i]) if i < len(loops) else {loop_states[0][0]}
        transit, reached = _transit(here, goals, reserved, next_state, as_requested, g)
        for prev, cell in zip([last, *transit[:-1]], transit, strict=True):  # later transits may not reuse them
            reserved.add((cell[0] * g + cell[1]) * N_HEADINGS + heading_of((cell[0] - prev[0], cell[1] - prev[1])))
        route += transit
        if i < len(loops):
            k = loop_states[i].index(reached)
            route += list(loops[i][k:]) + list(loops[i][:k])
    return route


def _transit(
    start: int, goals: set[int], reserved: set[int], next_state: np.ndarray, as_requested: np.ndarray, g: int
) -> tuple[list[Cell], int]:
    """Cells flown strictly between ``start`` and the first goal state reached (breadth-first), and that goal."""
    parent = {start: -1}
    frontier = [start]
    while frontier:
        following = []
        for s in frontier:
            for a in range(N_ACTIONS):
                t = int(next_state[s, a])
                if not as_requested[s, a] or t in parent or (t in reserved and t not in goals):
                    continue
                parent[t] = s
                if t in goals:
                    cells: list[Cell] = []
                    u = s
                    while u != start:
                        cells.append(((u // N_HEADINGS) // g, (u // N_HEADINGS) % g))
                        u = parent[u]
                    return cells[::-1], t
                following.append(t)
        frontier = following
    raise RuntimeError(f"no flyable transit between the rings of a {g}x{g} map")  # pragma: no cover
