r"""Target motion kernels and the exact Bayesian belief filter (pure numpy, no loop over cells).

One belief map per target: ``b[j, x, y]`` is the probability that target ``j`` is in cell
``(x, y)``; ``1 - b[j].sum()`` is the probability that it has escaped the map.

**Motion.** Each step a target moves with probability ``p_move`` to one of its 8 neighbours,
chosen by the kernel; a neighbour off the map means escape.  The kernel is stored as per-cell
direction weights ``w[j, d, x, y]`` (summing to 1 over ``d``), a mixture of two kernels with the
*outward bias* ``b`` in ``[0, 1]`` (:attr:`~sb3_mprs.envs.SearchConfig.outward_bias`):

.. math:: w_b(d \mid g) = (1 - b)\, \frac{1}{8} + b\, \frac{A_d(g)}{\sum_{d'} A_{d'}(g)},
   \qquad A_d(g) = [\, \lVert g + d - s \rVert \ge \lVert g - s \rVert \,],

with ``s`` the target's start cell and ``A_d(g)`` whether step ``d`` does not bring it closer
(Euclidean) to ``s``.  ``b = 0`` is the paper's transition equation (uniform over all 8
neighbours, Sec. 2.2.1); ``b = 1`` is the strict ``outward`` kernel (uniform over the neighbours
that do not bring the target closer, so the belief spreads as a growing ring: the "tendency to
move away" the paper describes).  At the start cell every step moves away, so ``w_b`` is uniform
there for every ``b``.  The simulator samples from the same ``w`` the filter predicts with.

**Prediction.** ``b'(g') = (1 - p_move) b(g') + p_move * sum_d sum_g [g + d = g'] w_d(g) b(g)``;
mass that moves off the map is lost.

**Update.** Each observed cell ``c`` yields, per target, ``z in {0, 1}`` with ``P(z=1) = pD(c)`` if
the target is in ``c`` and ``p_fa`` otherwise.  With likelihood ratios
``L(c) = (pD/p_fa)^z ((1-pD)/(1-p_fa))^(1-z)`` on observed cells and ``L = 1`` elsewhere, the exact
posterior over the hypotheses "in cell g" and "escaped" is

.. math:: b'(g) = \frac{b(g) L(g)}{\sum_h b(h) L(h) + 1 - \sum_h b(h)}.
"""

from __future__ import annotations

import functools
from typing import cast

import numpy as np
import scipy.sparse

from sb3_mprs._validation import check_real
from sb3_mprs.envs.kinematics import DIRECTIONS

MOTION_BIAS = {"outward": 1.0, "uniform": 0.0}
"""The legacy kernel names and their outward bias (``SearchConfig(motion=...)`` before ``outward_bias``)."""


def outward_bias_of(motion: str | float) -> float:
    """The outward bias ``b`` of a kernel given by its bias or by a legacy name.

    :param motion: a bias in ``[0, 1]``, or ``"outward"`` (``b = 1``) or ``"uniform"`` (``b = 0``)
    :return: ``b`` as a float
    :raises ValueError: an unknown name or a bias outside ``[0, 1]``
    """
    if isinstance(motion, str):
        if motion not in MOTION_BIAS:
            raise ValueError(
                f"motion must be one of {sorted(MOTION_BIAS)} or an outward bias in [0, 1], got {motion!r}"
            )
        return MOTION_BIAS[motion]
    return cast(float, check_real("outward_bias", motion, 0.0, 1.0))


def motion_weights(starts: np.ndarray, grid_size: int, motion: str | float) -> np.ndarray:
    """Per-cell direction weights of each target's motion kernel ``w_b`` (see the module docstring).

    :param starts: int array ``(n_targets, 2)``, each target's start cell
    :param grid_size: cells per side
    :param motion: the outward bias ``b`` in ``[0, 1]`` (:attr:`SearchConfig.outward_bias`), or
        ``"outward"`` (``b = 1``) / ``"uniform"`` (``b = 0``)
    :return: float array ``(n_targets, 8, grid_size, grid_size)``, summing to 1 over axis 1
    """
    bias = outward_bias_of(motion)
    n_targets = len(starts)
    uniform = np.full((n_targets, len(DIRECTIONS), grid_size, grid_size), 1.0 / len(DIRECTIONS))
    if bias == 0.0:
        return uniform
    xs = np.arange(grid_size)
    gx = xs[None, :, None] - starts[:, 0, None, None]  # (n, G, 1) offset from start
    gy = xs[None, None, :] - starts[:, 1, None, None]  # (n, 1, G)
    d2 = gx**2 + gy**2  # (n, G, G)
    dx = DIRECTIONS[:, 0][None, :, None, None]
    dy = DIRECTIONS[:, 1][None, :, None, None]
    d2_next = (gx[:, None] + dx) ** 2 + (gy[:, None] + dy) ** 2  # (n, 8, G, G)
    allowed = d2_next >= d2[:, None]
    outward = allowed / allowed.sum(axis=1, keepdims=True)
    # b = 1 gives the strict kernel exactly (0 * 1/8 + 1 * x == x), b = 0 the uniform one
    return (1.0 - bias) * uniform + bias * outward


@functools.lru_cache(maxsize=64)
def _shift_slices(size: int) -> tuple[tuple[int, slice, slice, slice, slice], ...]:
    """For each direction d: (d, dst_x, dst_y, src_x, src_y) so that ``dst = src + d`` on the grid."""
    out = []
    for d, (dx, dy) in enumerate(DIRECTIONS.tolist()):
        out.append(
            (
                d,
                slice(max(dx, 0), size + min(dx, 0)),
                slice(max(dy, 0), size + min(dy, 0)),
                slice(max(-dx, 0), size - max(dx, 0)),
                slice(max(-dy, 0), size - max(dy, 0)),
            )
        )
    return tuple(out)


def predict(beliefs: np.ndarray, weights: np.ndarray, move_prob: float) -> np.ndarray:
    """One prediction step of every target's belief (mass leaving the map is lost).

    :param beliefs: ``(n_targets, G, G)``
    :param weights: ``(n_targets, 8, G, G)`` from :func:`motion_weights`
    :param move_prob: probability that a target moves this step
    :return: the predicted beliefs, a new array
    """
    out = (1.0 - move_prob) * beliefs
    flow = weights * (move_prob * beliefs)[:, None]  # (n, 8, G, G): mass leaving g in direction d
    for d, dst_x, dst_y, src_x, src_y in _shift_slices(beliefs.shape[-1]):
        out[:, dst_x, dst_y] += flow[:, d, src_x, src_y]
    return out


@functools.lru_cache(maxsize=64)
def _transition_structure(n_targets: int, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sparsity pattern of the block-diagonal transition matrix, column (= source cell) by column.

    :return: ``valid`` mask ``(n, G, G, 9)`` (stay + 8 directions, False where the move leaves the
        map), destination row indices and column pointers of the CSC matrix
    """
    x = np.arange(size)[None, :, None, None]
    y = np.arange(size)[None, None, :, None]
    moves = np.concatenate([[(0, 0)], DIRECTIONS])  # (9, 2): stay first
    tx, ty = x + moves[:, 0], y + moves[:, 1]  # (1, G, G, 9)
    valid = np.broadcast_to((tx >= 0) & (tx < size) & (ty >= 0) & (ty < size), (n_targets, size, size, 9))
    j = np.arange(n_targets)[:, None, None, None]
    dest = (j * size + np.clip(tx, 0, size - 1)) * size + np.clip(ty, 0, size - 1)
    dest = np.broadcast_to(dest, valid.shape)
    indptr = np.concatenate([[0], np.cumsum(valid.reshape(-1, 9).sum(axis=1))])
    return valid, dest[valid], indptr


def transition_matrix(weights: np.ndarray, move_prob: float) -> scipy.sparse.csc_matrix:
    """The prediction step as one sparse matrix ``M``: ``predict(b) == (M @ b.ravel()).reshape(b.shape)``.

    Block-diagonal over targets, at most 9 entries per column; build it once per episode (the
    kernel only depends on the start cells) and apply it with :func:`predict_sparse`.
    """
    n, _, size, _ = weights.shape
    valid, rows, indptr = _transition_structure(n, size)
    data = np.empty((n, size, size, 9))
    data[..., 0] = 1.0 - move_prob
    data[..., 1:] = move_prob * np.moveaxis(weights, 1, -1)
    total = n * size * size
    return scipy.sparse.csc_matrix((data[valid], rows, indptr), shape=(total, total))


def predict_sparse(beliefs: np.ndarray, matrix: scipy.sparse.csc_matrix) -> np.ndarray:
    """:func:`predict` with a matrix from :func:`transition_matrix`: the same prediction, one sparse mat-vec."""
    return (matrix @ beliefs.ravel()).reshape(beliefs.shape)


def sensor_footprint(sensor_lambda: float, p_max: float, p_min: float) -> tuple[np.ndarray, np.ndarray]:
    """Cell offsets inside the footprint and their detection probabilities.

    ``pD(d) = p_max * exp(-d / sensor_lambda)`` with ``d`` the Euclidean distance in cells; cells
    with ``pD < p_min`` are outside.

    :return: int offsets ``(k, 2)`` (the own cell first) and ``pD`` values ``(k,)``
    """
    radius = max(0, int(np.floor(sensor_lambda * np.log(p_max / p_min) + 1e-9)))
    r = np.arange(-radius, radius + 1)
    ox, oy = np.meshgrid(r, r, indexing="ij")
    dist = np.sqrt(ox**2 + oy**2).ravel()
    pd = p_max * np.exp(-dist / sensor_lambda)
    keep = pd >= p_min
    order = np.argsort(dist[keep], kind="stable")
    offsets = np.stack([ox.ravel()[keep], oy.ravel()[keep]], axis=1)[order]
    return offsets.astype(np.int64), pd[keep][order]


def likelihood_ratios(z: np.ndarray, p_detect: np.ndarray, p_fa: float) -> np.ndarray:
    """``L = (pD/p_fa)^z ((1-pD)/(1-p_fa))^(1-z)`` elementwise (``z`` boolean)."""
    return np.where(z, p_detect / p_fa, (1.0 - p_detect) / (1.0 - p_fa))


def update(beliefs: np.ndarray, ratios: np.ndarray) -> np.ndarray:
    """Exact Bayes update of each target's belief given per-cell likelihood ratios.

    :param beliefs: ``(n_targets, G, G)``
    :param ratios: ``(n_targets, G, G)``, 1 on cells that were not observed
    :return: the posterior, a new array
    """
    weighted = beliefs * ratios
    remain = beliefs.reshape(len(beliefs), -1).sum(axis=1)
    norm = weighted.reshape(len(beliefs), -1).sum(axis=1) + np.clip(1.0 - remain, 0.0, None)
    # norm > 0 always: L > 0 everywhere since 0 < p_fa, pD < 1; guard a fully zeroed map
    norm = np.where(norm > 0.0, norm, 1.0)
    return weighted / norm[:, None, None]


def update_at(beliefs: np.ndarray, cells: np.ndarray, ratios: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`update` when only a few cells were observed (the same posterior, without a full ratio map).

    Uses ``sum_h b(h) L(h) + 1 - sum_h b(h) = 1 + sum_c b(c) (L(c) - 1)`` over the observed cells.

    :param beliefs: ``(n_targets, G, G)``
    :param cells: flat indices ``x * G + y`` of the observed cells, all distinct
    :param ratios: ``(n_targets, len(cells))`` likelihood ratio of each target at each observed cell
    :return: the posterior (a new array) and its values at the observed cells ``(n_targets, len(cells))``
    """
    flat = beliefs.reshape(len(beliefs), -1)
    at = flat[:, cells]
    norm = 1.0 + (at * (ratios - 1.0)).sum(axis=1, keepdims=True)
    out = flat / norm
    post_at = at * ratios / norm
    out[:, cells] = post_at
    return out.reshape(beliefs.shape), post_at


def observe(
    beliefs: np.ndarray,
    cells: np.ndarray,
    z: np.ndarray,
    p_detect: np.ndarray,
    p_fa: float,
    unfound: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The Bayes update for one step's sensor readings (used by the env and the flight bridge).

    :param beliefs: ``(n_targets, G, G)`` prior
    :param cells: flat indices ``x * G + y`` of the ``k`` readings (a cell may appear more than once)
    :param z: bool ``(n_targets, k)``, the reading of each target at each cell
    :param p_detect: ``(k,)`` detection probability of each reading
    :param p_fa: false-alarm probability
    :param unfound: bool ``(n_targets,)``; found targets' maps are left as they are (zero)
    :return: the posterior and its value at each reading's cell ``(n_targets, k)``
    """
    ratios = likelihood_ratios(z, p_detect[None], p_fa)
    ratios[~unfound] = 1.0
    if len(set(cells.tolist())) == cells.size:  # no cell read twice: the usual case
        return update_at(beliefs, cells, ratios)
    # one cell read more than once: the readings are independent, so their ratios multiply
    unique, inverse = np.unique(cells, return_inverse=True)
    combined = np.ones((len(beliefs), unique.size))
    np.multiply.at(combined, (slice(None), inverse), ratios)  # type: ignore[arg-type]
    posterior, post_unique = update_at(beliefs, unique, combined)
    return posterior, post_unique[:, inverse]


# ---------------------------------------------------------------------------------------------------
# Batched filter: any leading axes (copies, targets), the same arithmetic as the per-copy functions above
# ---------------------------------------------------------------------------------------------------
N_MOVES = 1 + len(DIRECTIONS)
"""Moves of the transition kernel: index 0 stays, index ``1 + d`` moves in direction ``d``."""


def transition_coefficients(weights: np.ndarray, move_prob: float) -> np.ndarray:
    """The prediction step as dense per-cell move probabilities (the entries of :func:`transition_matrix`).

    :param weights: ``(..., 8, G, G)`` from :func:`motion_weights`
    :param move_prob: probability that a target moves this step
    :return: ``(..., 9, G, G)``: index 0 the probability of staying, index ``1 + d`` of moving in direction ``d``
    """
    out = np.empty((*weights.shape[:-3], N_MOVES, *weights.shape[-2:]))
    out[..., 0, :, :] = 1.0 - move_prob
    out[..., 1:, :, :] = move_prob * weights
    return out


@functools.lru_cache(maxsize=64)
def _gather_plan(size: int) -> tuple[tuple[int, slice, slice, slice, slice], ...]:
    """(move, dst_x, dst_y, src_x, src_y) for the 9 moves, in increasing order of the *source* cell.

    A destination cell receives from the sources ``dst - move``; :func:`predict_sparse` (a CSC
    mat-vec) adds them in increasing flat source index, so :func:`predict_batched` adds in that order
    too and both round identically.
    """
    moves = [(0, (0, 0))] + [(1 + d, (dx, dy)) for d, (dx, dy) in enumerate(DIRECTIONS.tolist())]
    moves.sort(key=lambda item: (-item[1][0], -item[1][1]))  # source = dst - move: ascending (x, y)
    plan = []
    for m, (dx, dy) in moves:
        plan.append(
            (
                m,
                slice(max(dx, 0), size + min(dx, 0)),
                slice(max(dy, 0), size + min(dy, 0)),
                slice(max(-dx, 0), size - max(dx, 0)),
                slice(max(-dy, 0), size - max(dy, 0)),
            )
        )
    return tuple(plan)


def predict_batched(beliefs: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    """:func:`predict_sparse` for any number of leading axes, with bit-identical results.

    :param beliefs: ``(..., G, G)``
    :param coefficients: ``(..., 9, G, G)`` from :func:`transition_coefficients`
    :return: the predicted beliefs, a new array
    """
    flow = coefficients * beliefs[..., None, :, :]  # mass leaving each source cell by each move
    out = np.zeros(beliefs.shape)
    for m, dst_x, dst_y, src_x, src_y in _gather_plan(beliefs.shape[-1]):
        out[..., dst_x, dst_y] += flow[..., m, src_x, src_y]
    return out


def observe_batched(
    beliefs: np.ndarray,
    cells: np.ndarray,
    valid: np.ndarray,
    z: np.ndarray,
    p_detect: np.ndarray,
    p_fa: float,
    unfound: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`observe` for ``B`` worlds at once, with bit-identical results.

    Each world has ``R`` reading slots, of which the ``valid`` ones were read (a footprint cell off
    the map is not); the normaliser sums over exactly the cells :func:`observe` sums over, in its
    order (the readings in order, or the sorted distinct cells when a cell was read twice), so
    numpy's pairwise summation rounds the same way.

    :param beliefs: ``(B, n_targets, K)`` prior maps, flattened (any flat layout of the cells)
    :param cells: int ``(B, R)`` index into the last axis of ``beliefs`` of each reading's cell
        (anything where not valid)
    :param valid: bool ``(B, R)``
    :param z: bool ``(B, n_targets, R)`` the readings
    :param p_detect: ``(R,)`` or ``(B, R)`` detection probability of each reading
    :param p_fa: false-alarm probability
    :param unfound: bool ``(B, n_targets)``; found targets' maps are left as they are (zero)
    :return: the posterior ``(B, n_targets, K)`` and its value at each reading's cell ``(B, n_targets, R)``
        (undefined where not valid)
    """
    n_b, n_t, _ = beliefs.shape
    r = cells.shape[1]
    ratios = likelihood_ratios(z, np.broadcast_to(p_detect, (n_b, r))[:, None, :], p_fa)
    ratios[~unfound] = 1.0
    all_valid = bool(valid.all())
    if all_valid:
        ordered = np.sort(cells, axis=1)
        dup = (ordered[:, 1:] == ordered[:, :-1]).any(axis=1)
    else:
        dup = _has_duplicates(cells, valid)
    if all_valid and not dup.any():  # the usual case: R distinct cells, summed in reading order
        where = (np.arange(n_b)[:, None, None], np.arange(n_t)[None, :, None], cells[:, None, :])
        at = beliefs[where]
        norm = 1.0 + (at * (ratios - 1.0)).sum(axis=2, keepdims=True)
        out = beliefs / norm
        post_at = at * ratios / norm
        out[where] = post_at
        return out, post_at
    # slots: per world the cells the normaliser sums over, the first n_slots[b] of R
    reading = np.arange(r)
    safe_cells = np.where(valid, cells, 0)
    key = np.where(valid, np.where(dup[:, None], safe_cells, reading), beliefs.shape[2] + reading)
    order = np.argsort(key, axis=1, kind="stable")
    sorted_key = np.take_along_axis(key, order, axis=1)
    new = np.ones((n_b, r), dtype=bool)
    new[:, 1:] = sorted_key[:, 1:] != sorted_key[:, :-1]
    slot = np.empty((n_b, r), dtype=np.int64)
    np.put_along_axis(slot, order, np.cumsum(new, axis=1) - 1, axis=1)  # slot of each reading
    n_slots = np.where(valid, slot + 1, 0).max(axis=1)
    slot_used = reading[None] < n_slots[:, None]
    rows = np.broadcast_to(np.arange(n_b)[:, None], (n_b, r))
    slot_cell = np.zeros((n_b, r), dtype=np.int64)
    slot_cell[rows[valid], slot[valid]] = cells[valid]
    # a slot's likelihood ratio: the product of its readings' ratios, in reading order (np.multiply.at)
    combined = np.ones((n_b, r, n_t))
    np.multiply.at(combined, (rows[valid], slot[valid]), np.moveaxis(ratios, 1, 2)[valid])
    combined = np.moveaxis(combined, 2, 1)  # (B, n_t, R)
    at = np.take_along_axis(beliefs, np.broadcast_to(slot_cell[:, None, :], combined.shape), axis=2)
    at = np.where(slot_used[:, None, :], at, 0.0)
    terms = at * (combined - 1.0)
    total = np.empty((n_b, n_t, 1))
    for n in np.unique(n_slots).tolist():  # pairwise summation depends on the length: sum exactly n terms
        worlds = n_slots == n
        total[worlds] = terms[worlds][..., :n].sum(axis=2, keepdims=True)
    norm = 1.0 + total
    out = beliefs / norm
    post_slot = at * combined / norm
    wb, ws = np.nonzero(slot_used)
    out[wb, :, slot_cell[wb, ws]] = post_slot[wb, :, ws]
    post_at = np.take_along_axis(post_slot, np.broadcast_to(slot[:, None, :], post_slot.shape), axis=2)
    return out, post_at


def _has_duplicates(cells: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Per world: whether two valid readings share a cell."""
    marked = np.where(valid, cells, -1 - np.arange(cells.shape[1]))  # invalid ones: distinct negatives
    ordered = np.sort(marked, axis=1)
    return (ordered[:, 1:] == ordered[:, :-1]).any(axis=1)
