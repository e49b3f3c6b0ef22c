r"""The UAV state graph of one map, and the *kinematic distance* the heuristics steer with.

Two of the policies steer with the kinematic distance ``D(x, y, h -> g)``: the fewest steps a UAV at
cell ``(x, y)`` with heading ``h`` needs to reach cell ``g`` under the real action set and the boundary
rule of :mod:`sb3_mprs.envs.kinematics` (turns of at most 90 deg a step, never off the map).  It is
computed exactly by backward dynamic programming over the ``G*G*8`` UAV states
(:func:`distance_to_states` over the graph of :func:`transition_table`); picking the action whose next
state has the smallest ``D`` (:func:`best_actions`) makes ``D`` fall by exactly one every step.
"""

from __future__ import annotations

import numpy as np

from sb3_mprs.envs.kinematics import ACTION_TURNS, DIRECTIONS, N_ACTIONS, N_HEADINGS, TURN_TABLE
from sb3_mprs.envs.state import DecodedLocal

__all__ = ["best_actions", "distance_to_states", "state_index", "transition_table"]

_UNREACHABLE = np.iinfo(np.int32).max // 4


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


def best_actions(dist_next: np.ndarray, as_requested: np.ndarray) -> np.ndarray:
    """Row-wise action with the smallest distance; ties go to an action flown as requested, then to the lower index.

    :param dist_next: ``(B, 5)`` distance of each action's next state
    :param as_requested: bool ``(B, 5)``
    :return: int ``(B,)``
    """
    key = dist_next.astype(np.int64) * 2 + (~as_requested)
    return key.argmin(axis=1)


def state_index(obs: DecodedLocal, grid_size: int) -> np.ndarray:
    """The state ``(x * G + y) * 8 + h`` of each decoded UAV (see :func:`transition_table`), int ``(B,)``."""
    return (obs.position[:, 0] * grid_size + obs.position[:, 1]) * N_HEADINGS + obs.heading
