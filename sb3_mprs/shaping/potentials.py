r"""The three potential fields of MPRS-MAPPO (Hong et al., Drones 2025, section 3.3.2), pure numpy.

Everything is batched over ``B`` copies of the environment: UAV positions are an int array
``(B, N, 2)`` of cells ``(x, y)`` in ``0..G-1``; beliefs are ``(B, n_t, G, G)`` with
``beliefs[b, j, x, y]`` the probability that target ``j`` is in cell ``(x, y)``.  The map of a
found target is all zeros.  Distances are Euclidean, in cells.

**Fields** (one column each, in the order of :data:`FIELDS`):

- ``edge``: the *support* of target ``j`` is the set of cells with ``b_j >= support_threshold``
  (empty for a found target).  A *boundary cell* of a support is a support cell with at least one
  4-neighbour outside the support; a neighbour off the map counts as outside.  Each target's
  boundary is taken separately, then the boundaries are united.  ``d_i`` is the distance from
  UAV ``i`` to the nearest boundary cell of any target.
- ``pmax``: ``d_i`` is the distance to the nearest per-target argmax cell, over the targets whose
  map has nonzero mass.  Ties go to the first cell in row-major order (``np.argmax`` of the
  flattened map, flat index ``x * G + y``).
- ``pcov``: ``d_i`` is the distance to the argmax (same tie rule) of the coverage map
  ``C(g) = sum_j b_j(g)``.

A field with no cell at all (every map zero, or no support) gives ``d_i = inf``.

**Potential.** Per UAV ``phi_i = c0 / (d_i + 1)`` (0 when ``d_i = inf``); per field

.. math:: \phi(s) = \sigma\Big(\frac{1}{N} \sum_i \phi_i\Big), \qquad
          \sigma(x) = \frac{1}{1 + e^{-a (x - c)}}

with ``a = steepness`` and ``c = centre``; the value lies in ``[0, 1]``.  A field with no cell
has potential exactly 0 (there is nothing to guide towards), not ``sigma(0)``.

**Implementation.** The squared cell-to-cell distances of a grid are exact integers, tabulated
once per ``G`` (cached, with a sentinel column for "no cell"); a square root is taken only of the
``(B, N, 3)`` minima.  There is no Python loop: the support boundary comes from four shifts of
the flattened support maps, the minima from one masked reduction per field.
"""

from __future__ import annotations

import functools

import numpy as np

from sb3_mprs._validation import check_real

FIELDS: tuple[str, ...] = ("edge", "pmax", "pcov")
"""Names of the potential fields, in the order of the last axis of every result."""

_N_FIELDS = len(FIELDS)
_BELIEF_TOL = 1e-9  # beliefs may exceed 1 by rounding only
_EXP_CAP = 700.0  # exp(700) ~ 1e304 is finite in float64


@functools.lru_cache(maxsize=32)
def _inner_mask(grid_size: int) -> np.ndarray:
    """Flat boolean mask ``(grid_size**2,)`` of the cells not on the map border (read-only, cached)."""
    xs, ys = np.divmod(np.arange(grid_size * grid_size), grid_size)
    mask = (xs > 0) & (xs < grid_size - 1) & (ys > 0) & (ys < grid_size - 1)
    mask.setflags(write=False)
    return mask


@functools.lru_cache(maxsize=32)
def _squared_distance_table(grid_size: int) -> np.ndarray:
    """Exact squared distances between cells as unsigned ints, ``(G*G, G*G + 1)`` (read-only, cached).

    The extra last column holds the dtype's maximum, the index of "no cell"; no true squared
    distance (at most ``2 (G - 1)**2``) reaches it.
    """
    n_cells = grid_size * grid_size
    dtype = np.uint16 if 2 * (grid_size - 1) ** 2 < np.iinfo(np.uint16).max else np.uint32
    xs, ys = np.divmod(np.arange(n_cells), grid_size)
    table = np.full((n_cells, n_cells + 1), np.iinfo(dtype).max, dtype=dtype)
    table[:, :n_cells] = (xs[:, None] - xs[None, :]) ** 2 + (ys[:, None] - ys[None, :]) ** 2
    table.setflags(write=False)
    return table


@functools.lru_cache(maxsize=32)
def _map_offsets(n_maps: int, n_cells: int) -> np.ndarray:
    """Offsets ``k * n_cells`` of the flattened maps, ``(n_maps,)`` (read-only, cached)."""
    offsets = np.arange(n_maps) * n_cells
    offsets.setflags(write=False)
    return offsets


def sigmoid(x: np.ndarray | float, steepness: float, centre: float) -> np.ndarray:
    """The sigmoid-like fuzzy function ``1 / (1 + exp(-steepness * (x - centre)))``.

    The exponent is capped at 700 so that very negative arguments give a tiny positive value
    (about ``1e-304``) instead of an overflow warning.

    :param x: argument, any shape
    :param steepness: ``a > 0``, slope parameter
    :param centre: ``c``, the point where the value is 1/2
    :return: float array of the shape of ``x`` (a numpy scalar for a scalar ``x``), in ``[0, 1]``
    """
    check_real("steepness", steepness, 0.0, low_open=True)
    check_real("centre", centre)
    neg_ax = np.array(x, dtype=np.float64)
    neg_ax *= -steepness
    return _sigmoid_of_scaled(neg_ax, steepness, centre)[()]


def _sigmoid_of_scaled(neg_ax: np.ndarray, steepness: float, centre: float) -> np.ndarray:
    """``sigmoid(x)`` given ``neg_ax = -steepness * x``, an array overwritten with the result.

    The result ``1 / (1 + e)`` with ``e >= 0`` lies in ``[0, 1]`` exactly in floating point.
    """
    neg_ax += steepness * centre  # -a (x - c)
    np.minimum(neg_ax, _EXP_CAP, out=neg_ax)
    np.exp(neg_ax, out=neg_ax)
    neg_ax += 1.0
    return np.divide(1.0, neg_ax, out=neg_ax)


def check_belief_range(lo: float, hi: float) -> None:
    """Raise ``ValueError`` unless the smallest and largest belief ``lo``, ``hi`` are probabilities (NaN fails)."""
    if not (lo >= 0.0 and hi <= 1.0 + _BELIEF_TOL):  # also catches NaN
        raise ValueError(
            f"beliefs must be finite probabilities in [0, 1], got values in [{lo}, {hi}]; "
            "pass the env's belief maps (a found target's map is all zeros)"
        )


def field_distances(uav_positions: np.ndarray, beliefs: np.ndarray, support_threshold: float) -> np.ndarray:
    """Distance from each UAV to each field's nearest cell.

    :param uav_positions: int array ``(B, N, 2)``, cells ``(x, y)`` in ``0..G-1``
    :param beliefs: float array ``(B, n_t, G, G)`` with values in ``[0, 1]``
    :param support_threshold: ``eps`` in ``(0, 1]``; the support of a target is ``b_j >= eps``
    :return: float array ``(B, N, 3)``, one column per field in :data:`FIELDS` order; ``np.inf``
        where the field has no cell
    """
    check_real("support_threshold", support_threshold, 0.0, 1.0, low_open=True)
    flat_pos = _validate_inputs(uav_positions, beliefs)
    n_copies, n_targets, grid, _ = beliefs.shape
    n_cells = grid * grid
    table = _squared_distance_table(grid)  # exact ints; column n_cells is the "no cell" sentinel
    no_cell = np.iinfo(table.dtype).max
    flat = beliefs.reshape(n_copies, n_targets, n_cells)
    squared = np.empty((n_copies, flat_pos.shape[1], _N_FIELDS), dtype=table.dtype)

    # edge: a support cell is interior when it is off the map border and its 4 neighbours are in
    # the support.  On the flattened maps the shifts by +-1 and +-G wrap only onto border cells,
    # which ``_inner_mask`` has already excluded, so no padding is needed.
    support = np.greater_equal(flat, support_threshold).reshape(-1, n_cells)  # (B * n_t, G*G)
    interior = support & _inner_mask(grid)
    s, i = support.reshape(-1), interior.reshape(-1)
    i[grid:-grid] &= s[: -2 * grid]
    i[grid:-grid] &= s[2 * grid :]
    i[1:-1] &= s[:-2]
    i[1:-1] &= s[2:]
    boundary = np.greater(support, interior).reshape(n_copies, n_targets, n_cells).any(axis=1)  # S & ~I
    penalty = np.logical_not(boundary).astype(table.dtype)
    penalty *= no_cell  # 0 on boundary cells, the sentinel elsewhere
    to_cells = table[flat_pos][..., :n_cells]  # (B, N, G*G)
    squared[..., 0] = np.maximum(to_cells, penalty[:, None, :], out=to_cells).min(axis=-1)

    # pmax: per-target argmax cells; a target without mass points to the sentinel column
    peak = flat.argmax(axis=-1)  # (B, n_t)
    peak_value = np.take(flat, peak + _map_offsets(n_copies * n_targets, n_cells).reshape(peak.shape))
    check_belief_range(flat.min(), peak_value.max())
    alive = peak_value > 0.0
    peak[~alive] = n_cells
    squared[..., 1] = table[flat_pos[:, :, None], peak[:, None, :]].min(axis=-1)

    # pcov: argmax of the coverage map, which has mass iff some target has
    cov_peak = flat.sum(axis=1).argmax(axis=-1)  # (B,)
    cov_peak[~alive.any(axis=1)] = n_cells
    squared[..., 2] = table[flat_pos, cov_peak[:, None]]

    out = np.sqrt(squared, dtype=np.float64)
    out[squared == no_cell] = np.inf
    return out


def compute_potentials(
    uav_positions: np.ndarray,
    beliefs: np.ndarray,
    *,
    c0: float,
    steepness: float,
    centre: float,
    support_threshold: float,
) -> np.ndarray:
    """Potential of each field in each copy of the environment.

    :param uav_positions: int array ``(B, N, 2)``, cells ``(x, y)`` in ``0..G-1``
    :param beliefs: float array ``(B, n_t, G, G)`` with values in ``[0, 1]``
    :param c0: scale factor ``C0 > 0`` of the per-UAV potential ``c0 / (d + 1)``
    :param steepness: slope ``a > 0`` of the sigmoid
    :param centre: centre ``c`` of the sigmoid
    :param support_threshold: ``eps`` in ``(0, 1]`` defining each target's support (``edge`` field)
    :return: float array ``(B, 3)`` in ``[0, 1]``, columns in :data:`FIELDS` order; exactly 0 for a
        field with no cell
    """
    check_real("c0", c0, 0.0, low_open=True)
    check_real("steepness", steepness, 0.0, low_open=True)
    check_real("centre", centre)
    dist = field_distances(uav_positions, beliefs, support_threshold)  # (B, N, F)
    no_cell = np.isinf(dist[:, 0, :])  # a field has a cell for every UAV or for none
    dist += 1.0
    # -a * phi_i / N with phi_i = c0 / (d_i + 1), 0 where d_i is inf
    scaled = np.divide(sum_coefficient(c0, steepness, dist.shape[1]), dist, out=dist)
    return potentials_of_sums(scaled.sum(axis=1), no_cell, steepness=steepness, centre=centre)


def sum_coefficient(c0: float, steepness: float, n_uavs: int) -> float:
    """``-steepness * c0 / N``: each UAV's term of the sigmoid's argument is this over ``d_i + 1``."""
    return -steepness * c0 / n_uavs


def potentials_of_sums(sums: np.ndarray, no_cell: np.ndarray, *, steepness: float, centre: float) -> np.ndarray:
    """The last step of :func:`compute_potentials` (parameters unchecked): the sigmoid of each field's
    ``sum_i coef / (d_i + 1)``, and 0 for a field with no cell.

    :param sums: float array ``(B, 3)``, overwritten
    :param no_cell: bool array ``(B, 3)``
    :return: float array ``(B, 3)`` in ``[0, 1]`` (``sums`` itself)
    """
    phi = _sigmoid_of_scaled(sums, steepness, centre)  # sigma(mean_i phi_i), (B, F)
    phi[no_cell] = 0.0
    return phi  # in [0, 1] by construction, see _sigmoid_of_scaled


def _validate_inputs(uav_positions: np.ndarray, beliefs: np.ndarray) -> np.ndarray:
    """Check shapes, dtypes and ranges; return the flat cell index ``x * G + y`` of each UAV ``(B, N)``."""
    if not isinstance(beliefs, np.ndarray) or beliefs.dtype.kind != "f":
        raise TypeError(
            f"beliefs must be a float numpy array, got {type(beliefs).__name__} "
            f"of dtype {getattr(beliefs, 'dtype', None)}"
        )
    if beliefs.ndim != 4 or beliefs.shape[2] != beliefs.shape[3] or min(beliefs.shape) < 1:
        raise ValueError(f"beliefs must have shape (B, n_targets, G, G) with every size >= 1, got {beliefs.shape}")
    if not isinstance(uav_positions, np.ndarray) or uav_positions.dtype.kind not in "iu":
        raise TypeError(
            f"uav_positions must be an integer numpy array, got {type(uav_positions).__name__} "
            f"of dtype {getattr(uav_positions, 'dtype', None)}"
        )
    n_copies, _, grid, _ = beliefs.shape
    if not (
        uav_positions.ndim == 3
        and uav_positions.shape[0] == n_copies
        and uav_positions.shape[1] >= 1
        and uav_positions.shape[2] == 2
    ):
        raise ValueError(
            f"uav_positions must have shape (B, N, 2) with B = {n_copies} (from beliefs) and N >= 1, "
            f"got {uav_positions.shape}"
        )
    # viewed as unsigned, a negative coordinate is huge: one reduction checks both ends
    if uav_positions.view(f"u{uav_positions.itemsize}").max() >= grid:
        lo, hi = uav_positions.min(), uav_positions.max()
        raise ValueError(
            f"uav_positions must be cells in 0..{grid - 1} (G = {grid} from beliefs), got values in [{lo}, {hi}]"
        )
    pos = uav_positions.astype(np.intp, copy=False)  # a small int dtype could overflow x * G
    return pos[..., 0] * grid + pos[..., 1]
