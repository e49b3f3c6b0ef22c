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

with ``a = steepness`` and ``c = centre``, clipped to ``[0, 1]``.  A field with no cell has
potential exactly 0 (there is nothing to guide towards), not ``sigma(0)``.

The cell-to-cell distance table of a grid is computed once per ``G`` and cached
(:func:`distance_table`).
"""

from __future__ import annotations

import functools

import numpy as np

FIELDS: tuple[str, ...] = ("edge", "pmax", "pcov")
"""Names of the potential fields, in the order of the last axis of every result."""

_N_FIELDS = len(FIELDS)
_BELIEF_TOL = 1e-9  # beliefs may exceed 1 by rounding only
_EXP_CLIP = 700.0  # |exponent| beyond which np.exp overflows float64


@functools.lru_cache(maxsize=32)
def distance_table(grid_size: int) -> np.ndarray:
    """Euclidean distances between all pairs of cells of a ``grid_size x grid_size`` grid.

    Cell ``(x, y)`` has flat index ``x * grid_size + y`` (row-major, as ``np.ravel``).  The result
    is cached per ``grid_size`` and read-only.

    :param grid_size: cells per side, ``>= 1``
    :return: float array ``(grid_size**2, grid_size**2)``
    """
    if not isinstance(grid_size, (int, np.integer)) or grid_size < 1:
        raise ValueError(f"grid_size must be an integer >= 1, got {grid_size!r}")
    xs, ys = np.divmod(np.arange(grid_size * grid_size), grid_size)
    table = np.hypot(xs[:, None] - xs[None, :], ys[:, None] - ys[None, :])
    table.setflags(write=False)
    return table


@functools.lru_cache(maxsize=32)
def _inner_mask(grid_size: int) -> np.ndarray:
    """Flat boolean mask ``(grid_size**2,)`` of the cells not on the map border (read-only, cached)."""
    xs, ys = np.divmod(np.arange(grid_size * grid_size), grid_size)
    mask = (xs > 0) & (xs < grid_size - 1) & (ys > 0) & (ys < grid_size - 1)
    mask.setflags(write=False)
    return mask


def sigmoid(x: np.ndarray | float, steepness: float, centre: float) -> np.ndarray:
    """The sigmoid-like fuzzy function ``1 / (1 + exp(-steepness * (x - centre)))``.

    The exponent is clipped so that extreme arguments saturate at 0 or 1 without overflow.

    :param x: argument, any shape
    :param steepness: ``a > 0``, slope parameter
    :param centre: ``c``, the point where the value is 1/2
    :return: float array of the shape of ``x``, in ``[0, 1]``
    """
    _check_positive("steepness", steepness)
    _check_finite("centre", centre)
    z = np.clip(-steepness * (np.asarray(x, dtype=np.float64) - centre), -_EXP_CLIP, _EXP_CLIP)
    return 1.0 / (1.0 + np.exp(z))


def field_distances(uav_positions: np.ndarray, beliefs: np.ndarray, support_threshold: float) -> np.ndarray:
    """Distance from each UAV to each field's nearest cell.

    :param uav_positions: int array ``(B, N, 2)``, cells ``(x, y)`` in ``0..G-1``
    :param beliefs: float array ``(B, n_t, G, G)`` with values in ``[0, 1]``
    :param support_threshold: ``eps`` in ``(0, 1]``; the support of a target is ``b_j >= eps``
    :return: float array ``(B, N, 3)``, one column per field in :data:`FIELDS` order; ``np.inf``
        where the field has no cell
    """
    _check_threshold(support_threshold)
    flat_pos = _validate_inputs(uav_positions, beliefs)
    n_copies, n_targets, grid, _ = beliefs.shape
    n_cells = grid * grid
    table = distance_table(grid)
    flat = beliefs.reshape(n_copies, n_targets, n_cells)
    out = np.empty((n_copies, flat_pos.shape[1], _N_FIELDS))

    # pmax: per-target argmax cells of the targets with mass
    peak = flat.argmax(axis=-1)  # (B, n_t)
    peak_value = np.take_along_axis(flat, peak[..., None], axis=-1)[..., 0]  # per-target max
    b_lo, b_hi = flat.min(), peak_value.max()
    if not (b_lo >= 0.0 and b_hi <= 1.0 + _BELIEF_TOL):  # also catches NaN
        raise ValueError(f"beliefs must be finite probabilities in [0, 1], got values in [{b_lo}, {b_hi}]")
    to_peaks = table[flat_pos[:, :, None], peak[:, None, :]]  # (B, N, n_t)
    out[..., 1] = np.where(peak_value[:, None, :] > 0.0, to_peaks, np.inf).min(axis=-1)

    # pcov: argmax of the coverage map
    coverage = flat.sum(axis=1)  # (B, G*G)
    cov_peak = coverage.argmax(axis=-1)  # (B,)
    cov_alive = coverage[np.arange(n_copies), cov_peak] > 0.0
    out[..., 2] = np.where(cov_alive[:, None], table[flat_pos, cov_peak[:, None]], np.inf)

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
    out[..., 0] = np.where(boundary[:, None, :], table[flat_pos], np.inf).min(axis=-1)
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
    _check_positive("c0", c0)
    _check_positive("steepness", steepness)
    _check_finite("centre", centre)
    dist = field_distances(uav_positions, beliefs, support_threshold)  # (B, N, F)
    per_uav = c0 / (dist + 1.0)  # 0 where dist is inf
    phi = sigmoid(per_uav.mean(axis=1), steepness, centre)  # (B, F)
    # a field has a cell for every UAV or for none, so the first UAV decides
    phi[np.isinf(dist[:, 0, :])] = 0.0
    return np.clip(phi, 0.0, 1.0, out=phi)


def _validate_inputs(uav_positions: np.ndarray, beliefs: np.ndarray) -> np.ndarray:
    """Check shapes, dtypes and ranges; return the flat cell index ``x * G + y`` of each UAV ``(B, N)``."""
    if not isinstance(beliefs, np.ndarray) or not np.issubdtype(beliefs.dtype, np.floating):
        raise TypeError(f"beliefs must be a float numpy array, got {type(beliefs).__name__} "
                        f"of dtype {getattr(beliefs, 'dtype', None)}")
    if beliefs.ndim != 4 or beliefs.shape[2] != beliefs.shape[3] or min(beliefs.shape) < 1:
        raise ValueError(f"beliefs must have shape (B, n_targets, G, G) with every size >= 1, "
                         f"got {beliefs.shape}")
    if not isinstance(uav_positions, np.ndarray) or not np.issubdtype(uav_positions.dtype, np.integer):
        raise TypeError(f"uav_positions must be an integer numpy array, got "
                        f"{type(uav_positions).__name__} of dtype {getattr(uav_positions, 'dtype', None)}")
    n_copies, _, grid, _ = beliefs.shape
    if uav_positions.ndim != 3 or uav_positions.shape[0] != n_copies or uav_positions.shape[2] != 2 \
            or uav_positions.shape[1] < 1:
        raise ValueError(f"uav_positions must have shape (B, N, 2) with B = {n_copies} (from beliefs) "
                         f"and N >= 1, got {uav_positions.shape}")
    lo, hi = uav_positions.min(), uav_positions.max()
    if lo < 0 or hi >= grid:
        raise ValueError(f"uav_positions must be cells in 0..{grid - 1} (G = {grid} from beliefs), "
                         f"got values in [{lo}, {hi}]")
    return uav_positions[..., 0] * grid + uav_positions[..., 1]


def _check_finite(name: str, value: float) -> None:
    if not np.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")


def _check_positive(name: str, value: float) -> None:
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _check_threshold(value: float) -> None:
    if not (0.0 < value <= 1.0):  # also rejects NaN
        raise ValueError(f"support_threshold must be in (0, 1], got {value!r}")
