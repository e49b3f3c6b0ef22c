"""A compiled kernel (numba) for the three potential fields, read straight from global state vectors.

:func:`field_sums` does what :meth:`StateLayout.decode <sb3_mprs.envs.state.StateLayout.decode>` followed
by :func:`~sb3_mprs.shaping.potentials.compute_potentials` does up to the sigmoid, copy by copy, without
building the decoded arrays.  Every quantity it compares or sums is computed with the same floating-point
operations in the same order (positions as ``rint(float32 * (G - 1))``, beliefs widened to float64, the
coverage map summed over targets in target order, first maximum on ties, the UAVs' terms summed in order),
so the potentials built from its output (the sigmoid stays numpy's) are bit-identical to the numpy path's;
``tests/test_potentials.py`` holds the two equal.  Imported only when numba is installed and
``SB3_MPRS_NUMBA`` is not ``"0"``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

NO_CELL = -1
"""The squared distance returned for a field with no cell."""


@njit(cache=True)
def field_sums(
    states: np.ndarray, n_uavs: int, n_targets: int, grid: int, support_threshold: float, coef: float
) -> tuple[np.ndarray, np.ndarray, float, float]:  # pragma: no cover - compiled
    """The sigmoid's argument ``sum_i coef / (d_i + 1)`` of each field ``(B, 3)``, and where a field has no cell.

    With ``coef = -steepness * c0 / N`` the sums are what :func:`~sb3_mprs.shaping.potentials.compute_potentials`
    passes to its sigmoid; ``d_i`` is the square root of the exact integer squared distance, the UAVs are summed
    in order, as numpy's reduction over that axis does.

    :param states: float32 ``(B, width)``, whose first columns are the global state of
        :class:`~sb3_mprs.envs.state.StateLayout` (positions, headings, time, found flags, beliefs)
    :param n_uavs: ``N``
    :param n_targets: ``n_t``
    :param grid: ``G``
    :param support_threshold: the ``edge`` field's support threshold
    :param coef: ``-steepness * c0 / N``
    :return: the sums (float64 ``(B, 3)``, ``-0.0`` for a field with no cell), the bool mask ``(B, 3)`` of fields
        with no cell, and the smallest and largest belief read (for the caller's range check)
    """
    n_copies = states.shape[0]
    n_cells = grid * grid
    belief_start = 10 * n_uavs + 1 + n_targets
    scale = np.float32(grid - 1)
    sums = np.empty((n_copies, 3), dtype=np.float64)
    no_cell = np.empty((n_copies, 3), dtype=np.bool_)
    squared = np.empty(3, dtype=np.int64)
    xs = np.empty(n_uavs, dtype=np.int64)
    ys = np.empty(n_uavs, dtype=np.int64)
    boundary = np.empty(n_cells, dtype=np.bool_)
    bx = np.empty(n_cells, dtype=np.int64)
    by = np.empty(n_cells, dtype=np.int64)
    support = np.empty(n_cells, dtype=np.bool_)
    cover = np.empty(n_cells, dtype=np.float64)
    peaks = np.empty(n_targets, dtype=np.int64)
    lo = np.inf
    hi = -np.inf
    for b in range(n_copies):
        for i in range(n_uavs):
            xs[i] = np.int64(np.rint(states[b, 2 * i] * scale))
            ys[i] = np.int64(np.rint(states[b, 2 * i + 1] * scale))
            if not (0 <= xs[i] < grid and 0 <= ys[i] < grid):
                raise ValueError("a UAV position in the states is off the grid")
        boundary[:] = False
        n_alive = 0
        for j in range(n_targets):
            base = belief_start + j * n_cells
            best = -np.inf
            best_cell = 0
            for c in range(n_cells):
                v = np.float64(states[b, base + c])
                if v < lo or v != v:  # a NaN makes lo NaN for good (every later comparison is False)
                    lo = v
                if v > best:  # strict: the first maximum, as np.argmax
                    best = v
                    best_cell = c
                support[c] = v >= support_threshold
                if j == 0:
                    cover[c] = v
                else:
                    cover[c] += v
            if best > hi:
                hi = best
            if best > 0.0:
                peaks[n_alive] = best_cell
                n_alive += 1
            for x in range(grid):
                for y in range(grid):
                    c = x * grid + y
                    if not support[c] or boundary[c]:
                        continue
                    if x == 0 or y == 0 or x == grid - 1 or y == grid - 1:
                        boundary[c] = True
                    elif not (support[c - grid] and support[c + grid] and support[c - 1] and support[c + 1]):
                        boundary[c] = True
        cov_best = -np.inf
        cov_cell = 0
        for c in range(n_cells):
            if cover[c] > cov_best:
                cov_best = cover[c]
                cov_cell = c
        n_boundary = 0
        for x in range(grid):
            for y in range(grid):
                if boundary[x * grid + y]:
                    bx[n_boundary] = x
                    by[n_boundary] = y
                    n_boundary += 1
        for i in range(n_uavs):
            edge = NO_CELL
            for k in range(n_boundary):
                dx, dy = xs[i] - bx[k], ys[i] - by[k]
                d = dx * dx + dy * dy
                if edge == NO_CELL or d < edge:
                    edge = d
            pmax = NO_CELL
            for k in range(n_alive):
                dx, dy = xs[i] - peaks[k] // grid, ys[i] - peaks[k] % grid
                d = dx * dx + dy * dy
                if pmax == NO_CELL or d < pmax:
                    pmax = d
            pcov = NO_CELL
            if n_alive > 0:
                dx, dy = xs[i] - cov_cell // grid, ys[i] - cov_cell % grid
                pcov = dx * dx + dy * dy
            squared[0], squared[1], squared[2] = edge, pmax, pcov
            for f in range(3):
                dist = np.inf if squared[f] == NO_CELL else np.sqrt(np.float64(squared[f]))
                term = coef / (dist + 1.0)
                sums[b, f] = term if i == 0 else sums[b, f] + term
                if i == 0:
                    no_cell[b, f] = squared[f] == NO_CELL
    return sums, no_cell, lo, hi
