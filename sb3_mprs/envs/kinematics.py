"""Fixed-wing UAV kinematics on the grid (pure numpy).

Headings are multiples of 45 degrees, counted counter-clockwise from +x::

    heading  0   1    2   3    4   5    6   7
    (dx,dy) (1,0)(1,1)(0,1)(-1,1)(-1,0)(-1,-1)(0,-1)(1,-1)

Actions change the heading, then the UAV moves one cell in the new heading (diagonals too)::

    action   0 straight   1 left 45   2 left 90   3 right 45   4 right 90
    turn     0            +1          +2          -1           -2

**Boundary rule.** The UAV never leaves the map.  If the requested move would leave it, the UAV
takes, among the five allowed turns, the one closest to the requested turn whose move stays
inside (ties go to the turn on the requested side, then to the left).  In a corner, heading
diagonally outwards, all five moves leave the map; the UAV then takes the smallest larger turn
that stays inside (+-135 deg, left first, then 180 deg).  The rule depends only on the heading,
the action and which of the map's edges the UAV touches, so it is a lookup table
(:data:`TURN_TABLE`), tested cell by cell.
"""

from __future__ import annotations

import numpy as np

N_HEADINGS = 8
N_ACTIONS = 5
DIRECTIONS = np.array([(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)], dtype=np.int64)
ACTION_TURNS = np.array([0, 1, 2, -1, -2], dtype=np.int64)
ACTION_NAMES = ("straight", "left45", "left90", "right45", "right90")


def _turn_preference(requested: int) -> list[int]:
    """Turns to try, best first, for a requested turn in {-2..2}."""
    allowed = sorted(
        ACTION_TURNS.tolist(),
        # closest first; tie -> same side as the request (sign agrees), then left (positive)
        key=lambda t: (abs(t - requested), 0 if np.sign(t) == np.sign(requested) else 1, -t),
    )
    return allowed + [3, -3, 4]


def _edge_class(coord: np.ndarray, size: int) -> np.ndarray:
    """0: on the low edge, 1: interior, 2: on the high edge."""
    return np.where(coord <= 0, 0, np.where(coord >= size - 1, 2, 1))


def _build_turn_table() -> np.ndarray:
    """``TURN_TABLE[cx, cy, heading, action]`` -> new heading, for edge classes cx, cy in {0,1,2}."""
    table = np.zeros((3, 3, N_HEADINGS, N_ACTIONS), dtype=np.int64)
    for cx in range(3):
        for cy in range(3):
            for heading in range(N_HEADINGS):
                for action in range(N_ACTIONS):
                    for turn in _turn_preference(int(ACTION_TURNS[action])):
                        new_heading = (heading + turn) % N_HEADINGS
                        dx, dy = DIRECTIONS[new_heading]
                        # class 0 forbids a step to -1, class 2 forbids a step to +1
                        if (cx == 0 and dx < 0) or (cx == 2 and dx > 0):
                            continue
                        if (cy == 0 and dy < 0) or (cy == 2 and dy > 0):
                            continue
                        table[cx, cy, heading, action] = new_heading
                        break
                    else:  # pragma: no cover - impossible on a grid of size >= 2
                        raise RuntimeError("no legal move")
    return table


TURN_TABLE = _build_turn_table()


def edge_classes(grid_size: int) -> np.ndarray:
    """``(G, G)`` table of each cell's edge class ``3 * cx + cy`` (index into ``TURN_TABLE.reshape(9, 8, 5)``)."""
    c = _edge_class(np.arange(grid_size), grid_size)
    return 3 * c[:, None] + c[None, :]


def step_uavs(
    positions: np.ndarray, headings: np.ndarray, actions: np.ndarray, grid_size: int
) -> tuple[np.ndarray, np.ndarray]:
    """Apply one action per UAV.

    :param positions: int array ``(n, 2)`` of cells ``(x, y)``
    :param headings: int array ``(n,)`` in ``0..7``
    :param actions: int array ``(n,)`` in ``0..4``
    :param grid_size: cells per side
    :return: new positions ``(n, 2)`` and new headings ``(n,)``; every position stays on the map
    """
    cx = _edge_class(positions[:, 0], grid_size)
    cy = _edge_class(positions[:, 1], grid_size)
    new_headings = TURN_TABLE[cx, cy, headings, actions]
    new_positions = positions + DIRECTIONS[new_headings]
    return new_positions, new_headings
