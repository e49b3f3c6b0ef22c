"""The belief filter of ``B`` worlds on its own: :class:`BeliefTracker`.

One map per target and world, predicted with the simulator's kernel and updated with the exact Bayes
rule, with the confirmed finds; the filter of :class:`~sb3_mprs.envs.engine.SearchEngine`, and of a caller
that brings its own sensor readings (:class:`~sb3_mprs.deploy.SearchMission`).  Its arithmetic is that of
:mod:`sb3_mprs.envs.belief` (the same products, the same sums in the same order), which the tests pin.

The maps and kernels are kept padded and flat (see :class:`BeliefTracker`); the engine's compiled step
(:mod:`sb3_mprs.envs._kernels`) reads that layout (``_maps``, ``_coefficients``, ``_side``, ``_shifts``)
and hands back the new maps.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import numpy as np

from sb3_mprs._validation import check_int
from sb3_mprs.envs import belief
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.kinematics import DIRECTIONS

__all__ = ["BeliefTracker"]


class BeliefTracker:
    """The belief filter of ``B`` worlds: one map per target, predicted and updated in place.

    The maps are stored padded by one cell on every side and flattened, ``(B, n_targets, (G+2)^2)``,
    so that each of the prediction's nine moves is one shift of one contiguous array (mass that
    leaves the map lands in the padding ring, whose kernel entries are zero, and is never read
    again).  :attr:`beliefs` is the ``(B, n_targets, G, G)`` view of the map cells; :meth:`cell_index`
    maps cells to the flat index that :meth:`observe` takes.  The arithmetic is that of
    :func:`belief.predict_sparse` and :func:`belief.observe`, bit for bit.

    :param config: the world (grid, kernel, sensor probabilities, ``eta_exist``)
    :param n_copies: number of worlds ``B``
    """

    def __init__(self, config: SearchConfig, n_copies: int = 1) -> None:
        self.config = config
        self.n_copies = b = cast(int, check_int("n_copies", n_copies, 1))
        g, nt = config.grid_size, config.n_targets
        self._side = side = g + 2
        self._maps = np.zeros((b, nt, side * side))
        self._coefficients = np.zeros((belief.N_MOVES, b, nt, side * side))
        self._flow: np.ndarray | None = None  # scratch of predict(), the kernel's size, made on first use
        self._shifts = [(m, dx * side + dy) for m, (dx, dy) in _moves_by_source()]
        self.found = np.zeros((b, nt), dtype=bool)
        """``(B, n_targets)`` confirmed finds (their maps are zero and stay zero)."""
        self.starts = np.zeros((b, nt, 2), dtype=np.int64)
        """``(B, n_targets, 2)`` known start cells."""

    @property
    def beliefs(self) -> np.ndarray:
        """``(B, n_targets, G, G)`` posterior over each target's cell, indexed ``[c, j, x, y]`` (a view)."""
        side = self._side
        return self._maps.reshape(self.n_copies, -1, side, side)[:, :, 1:-1, 1:-1]

    def cell_index(self, cells: np.ndarray) -> np.ndarray:
        """Flat index (in the padded maps) of cells ``(..., 2)`` on the map."""
        return (cells[..., 0] + 1) * self._side + cells[..., 1] + 1

    def reset(self, starts: np.ndarray, copies: np.ndarray | Sequence[int] | None = None) -> None:
        """All belief on each target's start cell, kernels for those starts, nothing found.

        :param starts: int ``(len(copies), n_targets, 2)``
        :param copies: which worlds (default: all)
        """
        idx = np.arange(self.n_copies) if copies is None else np.asarray(copies, dtype=np.int64).reshape(-1)
        cfg = self.config
        g, nt, side = cfg.grid_size, cfg.n_targets, self._side
        starts = np.asarray(starts, dtype=np.int64).reshape(len(idx), nt, 2)
        weights = belief.motion_weights(starts.reshape(-1, 2), g, cfg.outward_bias).reshape(len(idx), nt, -1, g, g)
        coefficients = self._coefficients.reshape(belief.N_MOVES, self.n_copies, nt, side, side)
        coefficients[:, idx, :, 1:-1, 1:-1] = np.moveaxis(belief.transition_coefficients(weights, cfg.move_prob), 2, 0)
        self.starts[idx] = starts
        self._maps[idx] = 0.0
        self._maps[idx[:, None], np.arange(nt)[None, :], self.cell_index(starts)] = 1.0
        self.found[idx] = False

    def predict(self) -> np.ndarray:
        """One prediction step of every map (mass leaving the map is lost).

        :return: the predicted padded maps ``(B, n_targets, (G+2)^2)`` (also the tracker's new maps)
        """
        if self._flow is None:
            self._flow = np.empty_like(self._coefficients)
        np.multiply(self._coefficients, self._maps[None], out=self._flow)  # mass leaving each cell by each move
        out = np.zeros(self._maps.shape)
        flat = out.reshape(-1)
        flow = self._flow.reshape(belief.N_MOVES, -1)
        n = flat.size
        for m, shift in self._shifts:  # in increasing order of the source cell, as the CSC mat-vec adds
            if shift >= 0:
                flat[shift:] += flow[m, : n - shift]
            else:
                flat[: n + shift] += flow[m, -shift:]
        self._maps = out
        return out

    def observe(self, cells: np.ndarray, valid: np.ndarray, z: np.ndarray, p_detect: np.ndarray) -> np.ndarray:
        """The exact Bayes update for one step's readings (see :func:`belief.observe_batched`).

        :param cells: int ``(B, R)`` flat index (:meth:`cell_index`) of each reading's cell
        :param valid: bool ``(B, R)``: which readings were taken
        :param z: bool ``(B, n_targets, R)``: each target's reading in each cell
        :param p_detect: ``(R,)`` or ``(B, R)`` detection probability of each reading
        :return: the posterior at each reading's cell ``(B, n_targets, R)``
        """
        self._maps, post_at = belief.observe_batched(
            self._maps, cells, valid, z, p_detect, self.config.p_fa, ~self.found
        )
        return post_at

    def confirmable(self, z: np.ndarray, post_at: np.ndarray) -> np.ndarray:
        """``(B, n_targets, R)``: readings with ``z = 1`` (``False`` where not taken) whose posterior reaches
        ``eta_exist``, for targets not found before."""
        return z & (post_at >= self.config.eta_exist) & ~self.found[:, :, None]

    def mark_found(self, copies: np.ndarray, targets: np.ndarray) -> None:
        """Confirm finds: the targets drop out and their maps are zeroed."""
        self.found[copies, targets] = True
        self._maps[copies, targets] = 0.0

    @property
    def coverage(self) -> np.ndarray:
        """``(B, G, G)``: ``C(g) = sum_j b_j(g)``."""
        return self.beliefs.sum(axis=1)

    def nbytes_per_copy(self, with_scratch: bool = False) -> int:
        """Bytes the filter holds per world (maps, kernels, and the kernel-sized scratch once :meth:`predict` ran).

        :param with_scratch: count the scratch even before :meth:`predict` made it (what the filter will hold)
        """
        arrays = [self._maps, self._coefficients, self.found, self.starts]
        if self._flow is not None:
            arrays.append(self._flow)
        elif with_scratch:
            arrays.append(self._coefficients)  # the scratch is the kernel's size
        return sum(a.nbytes for a in arrays) // self.n_copies


def _moves_by_source() -> list[tuple[int, tuple[int, int]]]:
    """The 9 moves ``(index, (dx, dy))`` (index 0 stays, ``1 + d`` direction ``d``), ordered so that the
    source ``dst - move`` of a destination increases in flat index (``x`` major)."""
    moves = [(0, (0, 0))] + [(1 + d, (dx, dy)) for d, (dx, dy) in enumerate(DIRECTIONS.tolist())]
    return sorted(moves, key=lambda item: (-item[1][0], -item[1][1]))
