"""The three potential fields (sb3_mprs.shaping.potentials) against hand-worked grids.

Cells are ``(x, y)``; a map ``b[x, y]``; distances Euclidean in cells.  Column order of every
result: ``FIELDS = ("edge", "pmax", "pcov")``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from sb3_mprs.shaping.potentials import FIELDS, compute_potentials, field_distances, sigmoid

EDGE, PMAX, PCOV = range(3)
PARAMS = dict(c0=1.0, steepness=10.0, centre=0.5, support_threshold=0.05)
SQ2, SQ5, SQ8 = math.sqrt(2), math.sqrt(5), math.sqrt(8)


def one_copy(positions: list[tuple[int, int]], maps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batch of one env copy: positions ``(1, N, 2)``, beliefs ``(1, n_t, G, G)``."""
    return np.array([positions], dtype=np.int64), np.asarray(maps, dtype=np.float64)[None]


def plus_map(grid: int = 5) -> np.ndarray:
    """One target: 0.5 at (2, 2), 0.1 on each 4-neighbour; support (b >= 0.05) is the plus.

    (2, 2) has all four neighbours in the support -> interior; the boundary is the four arms
    (1, 2), (3, 2), (2, 1), (2, 3).  Argmax (2, 2).
    """
    b = np.zeros((1, grid, grid))
    b[0, 2, 2] = 0.5
    for x, y in [(1, 2), (3, 2), (2, 1), (2, 3)]:
        b[0, x, y] = 0.1
    return b


def reference_distances(positions: np.ndarray, beliefs: np.ndarray, threshold: float) -> np.ndarray:
    """The definitions written out with loops over cells: the oracle for the vectorised code."""
    n_copies, n_uavs, _ = positions.shape
    _, n_targets, grid, _ = beliefs.shape
    out = np.full((n_copies, n_uavs, 3), np.inf)
    for b in range(n_copies):
        boundary, peaks = [], []
        for j in range(n_targets):
            m = beliefs[b, j]
            inside = m >= threshold
            for x in range(grid):
                for y in range(grid):
                    if not inside[x, y]:
                        continue
                    for nx, ny in [(x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)]:
                        if not (0 <= nx < grid and 0 <= ny < grid) or not inside[nx, ny]:
                            boundary.append((x, y))
                            break
            if m.max() > 0:
                peaks.append(divmod(int(np.argmax(m)), grid))
        cov = beliefs[b].sum(axis=0)
        cov_peaks = [divmod(int(np.argmax(cov)), grid)] if cov.max() > 0 else []
        for i in range(n_uavs):
            px, py = positions[b, i]
            for f, cells in enumerate([boundary, peaks, cov_peaks]):
                if cells:
                    out[b, i, f] = min(math.hypot(px - x, py - y) for x, y in cells)
    return out


def expected_potential(dists: list[float], c0: float, steepness: float, centre: float) -> float:
    mean = sum(c0 / (d + 1) for d in dists) / len(dists)
    return 1 / (1 + math.exp(-steepness * (mean - centre)))


def test_fields_order() -> None:
    assert FIELDS == ("edge", "pmax", "pcov")


@pytest.mark.parametrize(
    ("uav", "expected"),
    [
        # edge: nearest arm (1, 2) or (2, 1) -> sqrt(1 + 4); pmax, pcov: (2, 2) -> sqrt(4 + 4)
        ((0, 0), (SQ5, SQ8, SQ8)),
        # on the interior cell: an arm is 1 away; on the argmax
        ((2, 2), (1.0, 0.0, 0.0)),
        # (2, 1) is an arm -> 1; the argmax is 2 cells up
        ((2, 0), (1.0, 2.0, 2.0)),
        # on an arm
        ((3, 2), (0.0, 1.0, 1.0)),
        # nearest arm (3, 2) or (2, 3) -> sqrt(1 + 4)
        ((4, 4), (SQ5, SQ8, SQ8)),
    ],
)
def test_plus_support_distances(uav: tuple[int, int], expected: tuple[float, float, float]) -> None:
    pos, beliefs = one_copy([uav], plus_map())
    np.testing.assert_allclose(field_distances(pos, beliefs, 0.05)[0, 0], expected, rtol=1e-12)


@pytest.mark.parametrize(
    ("uav", "expected"),
    [
        # uniform 1/25 >= 0.01 everywhere: the support is the whole map, its boundary the border
        # ring (off-map neighbours count as outside); argmax tie -> first cell (0, 0)
        ((2, 2), (2.0, SQ8, SQ8)),
        ((1, 1), (1.0, SQ2, SQ2)),
        ((0, 3), (0.0, 3.0, 3.0)),
        ((3, 4), (0.0, 5.0, 5.0)),
    ],
)
def test_full_support_boundary_is_the_map_border(uav: tuple[int, int], expected: tuple[float, float, float]) -> None:
    pos, beliefs = one_copy([uav], np.full((1, 5, 5), 1 / 25))
    np.testing.assert_allclose(field_distances(pos, beliefs, 0.01)[0, 0], expected, rtol=1e-12)


@pytest.mark.parametrize(
    ("uav", "edge"),
    [
        # support = the strip x in {0, 1, 2}; interior = (1, 1), (1, 2), (1, 3) (y = 0 and y = 4
        # touch the map's edge).  The row x = 0 is boundary because off-map counts as outside
        # (were it inside, (0, 2) would be interior and 2 away from the boundary row x = 2).
        ((0, 2), 0.0),
        ((1, 2), 1.0),
        ((1, 0), 0.0),
        ((4, 2), 2.0),
    ],
)
def test_support_touching_the_map_edge(uav: tuple[int, int], edge: float) -> None:
    b = np.zeros((1, 5, 5))
    b[0, :3, :] = 0.1
    pos, beliefs = one_copy([uav], b)
    assert field_distances(pos, beliefs, 0.05)[0, 0, EDGE] == pytest.approx(edge)


@pytest.mark.parametrize("hole", [(1, 2), (3, 2), (2, 1), (2, 3)])
def test_each_of_the_four_neighbours_decides_the_boundary(hole: tuple[int, int]) -> None:
    # support = the whole 5x5 map but one hole next to (2, 2): (2, 2) loses its interior status
    # through that one neighbour (x - 1, x + 1, y - 1 or y + 1), so a UAV there is on the boundary.
    # Without the hole the nearest boundary cell (the border ring) is 2 away.
    b = np.full((1, 5, 5), 0.1)
    pos, full = one_copy([(2, 2)], b)
    assert field_distances(pos, full, 0.05)[0, 0, EDGE] == 2.0
    b[0, hole[0], hole[1]] = 0.0
    pos, holed = one_copy([(2, 2)], b)
    assert field_distances(pos, holed, 0.05)[0, 0, EDGE] == 0.0


@pytest.mark.parametrize("seed", range(4))
def test_every_cell_matches_the_reference(seed: int) -> None:
    # random sparse supports on a 6x6 grid, one UAV on every cell, against the loop oracle
    rng = np.random.default_rng(seed)
    beliefs = rng.random((3, 2, 6, 6)) * (rng.random((3, 2, 6, 6)) < 0.6) / 10
    beliefs[2, 1] = 0.0
    cells = np.array([(x, y) for x in range(6) for y in range(6)])
    pos = np.repeat(cells[None], 3, axis=0)
    np.testing.assert_allclose(field_distances(pos, beliefs, 0.02), reference_distances(pos, beliefs, 0.02))


def test_several_targets_pmax_and_pcov_differ() -> None:
    # t0: 0.6 at (0, 0); t1: 0.5 at (4, 4), 0.45 at (4, 3); t2: 0.45 at (4, 3), 0.1 at (4, 4).
    # Argmax cells (0, 0), (4, 4), (4, 3).  Coverage: (0, 0) 0.6, (4, 4) 0.6, (4, 3) 0.9 -> (4, 3).
    # Supports (b >= 0.05) are the nonzero cells, every one of them a boundary cell.
    b = np.zeros((3, 5, 5))
    b[0, 0, 0] = 0.6
    b[1, 4, 4], b[1, 4, 3] = 0.5, 0.45
    b[2, 4, 3], b[2, 4, 4] = 0.45, 0.1
    pos, beliefs = one_copy([(1, 0), (4, 0)], b)
    expected = [
        [1.0, 1.0, math.sqrt(18)],  # (1, 0): (0, 0) is 1 away; (4, 3) is (3, 3) away
        [3.0, 3.0, 3.0],  # (4, 0): (4, 3) is 3 away, (0, 0) is 4
    ]
    np.testing.assert_allclose(field_distances(pos, beliefs, 0.05)[0], expected, rtol=1e-12)


def test_argmax_tie_goes_to_the_first_cell_in_row_major_order() -> None:
    # equal maxima at (1, 3) (flat 8) and (3, 1) (flat 16): (1, 3) wins, so a UAV sitting on
    # (3, 1) is sqrt(8) from the "peak"
    b = np.zeros((1, 5, 5))
    b[0, 1, 3] = b[0, 3, 1] = 0.3
    pos, beliefs = one_copy([(3, 1)], b)
    d = field_distances(pos, beliefs, 0.05)[0, 0]
    assert d[PMAX] == pytest.approx(SQ8)
    assert d[PCOV] == pytest.approx(SQ8)


@pytest.mark.parametrize("slot", [0, 1, 2])
def test_found_target_is_ignored(slot: int) -> None:
    # the live target peaks at (4, 4); a found target's zero map has argmax (0, 0) under
    # np.argmax, which must not count: the UAV at (0, 0) stays sqrt(32) from every field
    live = np.zeros((5, 5))
    live[4, 4] = 0.8
    maps = [live, live.copy()]
    maps.insert(slot, np.zeros((5, 5)))
    pos, beliefs = one_copy([(0, 0)], np.stack(maps))
    np.testing.assert_allclose(field_distances(pos, beliefs, 0.05)[0, 0], [math.sqrt(32)] * 3)
    with_found = compute_potentials(pos, beliefs, **PARAMS)
    without = compute_potentials(pos, np.delete(beliefs, slot, axis=1), **PARAMS)
    np.testing.assert_array_equal(with_found, without)


def test_mass_below_the_threshold_has_no_edge_but_a_peak() -> None:
    b = np.zeros((1, 5, 5))
    b[0, 3, 3] = 0.01  # below support_threshold = 0.05
    pos, beliefs = one_copy([(0, 0)], b)
    d = field_distances(pos, beliefs, 0.05)[0, 0]
    assert d[EDGE] == np.inf
    np.testing.assert_allclose(d[1:], [math.sqrt(18)] * 2)
    phi = compute_potentials(pos, beliefs, **PARAMS)[0]
    assert phi[EDGE] == 0.0
    assert phi[PMAX] > 0.0


@pytest.mark.parametrize("n_targets", [1, 3])
def test_all_zero_beliefs_give_exactly_zero_potential(n_targets: int) -> None:
    pos = np.array([[(0, 0), (2, 3)], [(4, 4), (1, 1)]])
    beliefs = np.zeros((2, n_targets, 5, 5))
    assert np.all(field_distances(pos, beliefs, 0.05) == np.inf)
    phi = compute_potentials(pos, beliefs, **PARAMS)
    assert phi.shape == (2, 3)
    assert np.all(phi == 0.0)


def test_potential_hand_worked() -> None:
    # plus map, UAVs at (0, 0) and (2, 2); c0 = 1, a = 10, c = 0.5
    # edge: d = sqrt5, 1 -> phi_i = 0.309017, 0.5 -> mean 0.404508 -> sigma = 1/(1+e^0.954915) = 0.277897
    # pmax, pcov: d = sqrt8, 0 -> phi_i = 0.261204, 1 -> mean 0.630602 -> sigma = 1/(1+e^-1.306019) = 0.786846
    pos, beliefs = one_copy([(0, 0), (2, 2)], plus_map())
    phi = compute_potentials(pos, beliefs, **PARAMS)
    np.testing.assert_allclose(phi, [[0.27789744517, 0.78684629091, 0.78684629091]], rtol=1e-10)
    assert phi[0, EDGE] == pytest.approx(expected_potential([SQ5, 1.0], 1.0, 10.0, 0.5), rel=1e-12)
    assert phi[0, PMAX] == pytest.approx(expected_potential([SQ8, 0.0], 1.0, 10.0, 0.5), rel=1e-12)


@pytest.mark.parametrize(
    ("c0", "steepness", "centre"),
    [(1.0, 10.0, 0.3), (5.0, 1.0, 0.0), (0.01, 1e6, 2.0), (1.0, 1e6, -3.0), (100.0, 0.001, 1e3)],
)
def test_potentials_in_unit_interval_without_warnings(c0: float, steepness: float, centre: float) -> None:
    rng = np.random.default_rng(0)
    beliefs = rng.random((4, 3, 6, 6)) / 36
    beliefs[1, 0] = 0.0
    beliefs[2] = 0.0
    pos = rng.integers(0, 6, size=(4, 3, 2))
    phi = compute_potentials(
        pos, beliefs, c0=c0, steepness=steepness, centre=centre, support_threshold=0.01
    )  # pytest runs with -W error: an overflow warning would fail here
    assert phi.shape == (4, 3)
    assert np.all((phi >= 0.0) & (phi <= 1.0))
    assert np.all(phi[2] == 0.0)


def test_batched_equals_per_copy() -> None:
    rng = np.random.default_rng(1)
    beliefs = rng.random((5, 4, 7, 7)) * (rng.random((5, 4, 7, 7)) < 0.4) / 10
    beliefs[0, 1] = 0.0
    beliefs[3] = 0.0
    pos = rng.integers(0, 7, size=(5, 3, 2))
    batched = compute_potentials(pos, beliefs, **PARAMS)
    batched_d = field_distances(pos, beliefs, 0.05)
    for k in range(5):
        np.testing.assert_array_equal(batched[k], compute_potentials(pos[k : k + 1], beliefs[k : k + 1], **PARAMS)[0])
        np.testing.assert_array_equal(batched_d[k], field_distances(pos[k : k + 1], beliefs[k : k + 1], 0.05)[0])
    np.testing.assert_allclose(batched_d, reference_distances(pos, beliefs, 0.05), rtol=1e-12)


def test_potential_increases_toward_the_argmax() -> None:
    # one target peaked at (5, 5) on a 7x7 grid; UAV 0 walks the diagonal to it, UAV 1 stays put
    b = np.zeros((1, 7, 7))
    b[0, 5, 5], b[0, 4, 5], b[0, 5, 4] = 0.6, 0.1, 0.1
    path = [(0, 0), (1, 1), (2, 2), (3, 3), (4, 4), (5, 5)]
    pos = np.array([[step, (6, 0)] for step in path])  # the walk as a batch of copies
    beliefs = np.repeat(b[None], len(path), axis=0)
    phi = compute_potentials(pos, beliefs, c0=1.0, steepness=2.0, centre=0.5, support_threshold=0.05)
    assert np.all(np.diff(phi[:, PMAX]) > 0)
    assert np.all(np.diff(phi[:, PCOV]) > 0)


def test_small_int_positions_do_not_overflow() -> None:
    # x * G + y = 16 * 17 + 16 = 288 does not fit uint8
    b = np.zeros((1, 17, 17))
    b[0, 0, 0] = 0.5
    pos8, beliefs = one_copy([(16, 16)], b)
    d8 = field_distances(pos8.astype(np.uint8), beliefs, 0.05)
    np.testing.assert_allclose(d8[0, 0], [16 * SQ2] * 3)


def test_inputs_are_not_mutated() -> None:
    pos, beliefs = one_copy([(0, 0), (2, 2)], plus_map())
    pos_copy, beliefs_copy = pos.copy(), beliefs.copy()
    compute_potentials(pos, beliefs, **PARAMS)
    np.testing.assert_array_equal(pos, pos_copy)
    np.testing.assert_array_equal(beliefs, beliefs_copy)


def test_float32_beliefs_match_float64() -> None:
    pos, beliefs = one_copy([(0, 0), (2, 2)], plus_map())
    np.testing.assert_allclose(
        compute_potentials(pos, beliefs.astype(np.float32), **PARAMS), compute_potentials(pos, beliefs, **PARAMS)
    )


@pytest.mark.parametrize("x", [-3.0, 0.0, 0.3, 0.5, 1.0, 4.0])
def test_sigmoid_matches_its_formula(x: float) -> None:
    assert sigmoid(x, 10.0, 0.5) == pytest.approx(1 / (1 + math.exp(-10.0 * (x - 0.5))), rel=1e-12, abs=1e-300)


def test_sigmoid_centre_symmetry_and_saturation() -> None:
    x = np.array([-1e300, -50.0, 0.2, 0.7, 1e300])
    y = sigmoid(x, 3.0, 0.2)
    assert y[2] == 0.5
    assert 0.0 <= y[0] < 1e-300
    assert y[-1] == 1.0
    np.testing.assert_allclose(sigmoid(0.2 + 0.5, 3.0, 0.2) + sigmoid(0.2 - 0.5, 3.0, 0.2), 1.0)
    assert y.shape == x.shape


@st.composite
def belief_batches(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, float]:
    n_copies = draw(st.integers(1, 3))
    n_uavs = draw(st.integers(1, 3))
    n_targets = draw(st.integers(1, 3))
    grid = draw(st.integers(1, 6))
    # few distinct values, so that ties and exact zero maps are common
    values = st.sampled_from([0.0, 0.0, 0.01, 0.05, 0.1, 0.25, 1.0]) | st.floats(0.0, 1.0)
    beliefs = draw(hnp.arrays(np.float64, (n_copies, n_targets, grid, grid), elements=values))
    pos = draw(hnp.arrays(np.int64, (n_copies, n_uavs, 2), elements=st.integers(0, grid - 1)))
    threshold = draw(st.sampled_from([0.01, 0.05, 0.1, 1.0]) | st.floats(1e-6, 1.0))
    return pos, beliefs, threshold


@settings(max_examples=150, deadline=None)
@given(belief_batches())
def test_property_matches_the_definitions_and_stays_in_unit_interval(
    batch: tuple[np.ndarray, np.ndarray, float],
) -> None:
    pos, beliefs, threshold = batch
    d = field_distances(pos, beliefs, threshold)
    np.testing.assert_allclose(d, reference_distances(pos, beliefs, threshold), rtol=1e-12)
    phi = compute_potentials(pos, beliefs, c0=1.0, steepness=10.0, centre=0.3, support_threshold=threshold)
    assert phi.shape == (len(pos), 3)
    assert np.all(np.isfinite(phi))
    assert np.all((phi >= 0.0) & (phi <= 1.0))
    assert np.array_equal(phi == 0.0, np.isinf(d).all(axis=1))  # sigma > 0 wherever a field has a cell


GOOD_POS = np.zeros((2, 3, 2), dtype=np.int64)
GOOD_BELIEFS = np.full((2, 2, 4, 4), 0.05)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        (dict(c0=0.0), ValueError, "c0 must be"),
        (dict(c0=float("nan")), ValueError, "c0 must be"),
        (dict(steepness=-1.0), ValueError, "steepness must be"),
        (dict(centre=float("inf")), ValueError, "centre must be"),
        (dict(c0=True), TypeError, "c0 must be a finite number"),
        (dict(steepness="10"), TypeError, "steepness must be a finite number"),
        (dict(support_threshold=None), TypeError, "support_threshold must be a finite number"),
        (dict(support_threshold=0.0), ValueError, r"support_threshold must be a finite number in \(0.0, 1.0\], got 0"),
        (dict(support_threshold=1.5), ValueError, r"support_threshold must be a finite number in \(0.0, 1.0\]"),
        (dict(support_threshold=float("nan")), ValueError, "support_threshold"),
        (dict(uav_positions=GOOD_POS.astype(float)), TypeError, "uav_positions must be an integer"),
        (dict(uav_positions=GOOD_POS[:1]), ValueError, r"uav_positions must have shape \(B, N, 2\) with B = 2"),
        (dict(uav_positions=GOOD_POS[..., :1]), ValueError, "uav_positions must have shape"),
        (dict(uav_positions=GOOD_POS[:, :0]), ValueError, "N >= 1"),
        (dict(uav_positions=GOOD_POS + 4), ValueError, r"cells in 0\.\.3 .*got values in \[4, 4\]"),
        (dict(uav_positions=GOOD_POS - 1), ValueError, r"got values in \[-1, -1\]"),
        (dict(beliefs=GOOD_BELIEFS.astype(int)), TypeError, "beliefs must be a float"),
        (dict(beliefs=GOOD_BELIEFS[0]), ValueError, r"beliefs must have shape \(B, n_targets, G, G\)"),
        (dict(beliefs=GOOD_BELIEFS[..., :3]), ValueError, "beliefs must have shape"),
        (dict(beliefs=GOOD_BELIEFS[:, :0]), ValueError, "beliefs must have shape"),
        (dict(beliefs=GOOD_BELIEFS * np.nan), ValueError, r"finite probabilities in \[0, 1\]"),
        (dict(beliefs=GOOD_BELIEFS - 0.1), ValueError, r"finite probabilities in \[0, 1\]"),
        (dict(beliefs=GOOD_BELIEFS * 30), ValueError, r"finite probabilities in \[0, 1\]"),
    ],
)
def test_invalid_arguments_are_rejected(kwargs: dict, error: type[Exception], match: str) -> None:
    args = dict(uav_positions=GOOD_POS, beliefs=GOOD_BELIEFS, **PARAMS)
    args.update(kwargs)
    with pytest.raises(error, match=match):
        compute_potentials(args.pop("uav_positions"), args.pop("beliefs"), **args)


# ---------------------------------------------------------------- the compiled kernel of the shaping callback
try:
    from sb3_mprs.shaping import _kernels as field_kernel
except ImportError:  # numba is optional: the callback then decodes and calls compute_potentials
    field_kernel = None  # type: ignore[assignment]
needs_numba = pytest.mark.skipif(field_kernel is None, reason="numba is not installed")


def _random_states(layout, n_copies: int, rng: np.random.Generator, kind: str) -> np.ndarray:
    """Global state vectors with beliefs of one ``kind``: sparse blobs, dense noise, exact ties or found maps."""
    g, nt = layout.grid_size, layout.n_targets
    pos = rng.integers(0, g, size=(n_copies, layout.n_uavs, 2))
    heads = rng.integers(0, 8, size=(n_copies, layout.n_uavs))
    beliefs = np.zeros((n_copies, nt, g, g))
    if kind == "dense":
        beliefs = rng.random((n_copies, nt, g, g)) * rng.choice([0.1, 1.0])
    elif kind == "blobs":
        for b in range(n_copies):
            for j in range(nt):
                x, y = rng.integers(0, g, size=2)
                beliefs[b, j, max(0, x - 2) : x + 3, max(0, y - 1) : y + 2] = rng.random() * 0.3
                beliefs[b, j, x, y] = 0.6
    elif kind == "ties":  # every map flat: argmax ties everywhere, support all or nothing
        beliefs[:] = rng.choice([0.04, 0.05, 0.5], size=(n_copies, nt))[:, :, None, None]
    found = rng.random((n_copies, nt)) < (0.5 if kind != "found" else 1.0)
    beliefs[found] = 0.0  # a found target's map is all zeros
    beliefs /= np.maximum(1.0, beliefs.reshape(n_copies, nt, -1).sum(axis=-1))[:, :, None, None]
    return layout.encode_batch(pos, heads, rng.random(n_copies), found, beliefs)


@needs_numba
@pytest.mark.parametrize("kind", ["blobs", "dense", "ties", "found"])
@pytest.mark.parametrize(
    "shape", [(4, 6, 15), (1, 1, 3), (3, 2, 7), (9, 10, 8)], ids=lambda s: "N{}-T{}-G{}".format(*s)
)
def test_compiled_state_potentials_are_bit_identical_to_decode_and_compute(shape, kind) -> None:
    """The callback's kernel reads the state vectors directly; every potential equals the numpy path's exactly."""
    from sb3_mprs.envs.state import StateLayout
    from sb3_mprs.shaping.callback import state_potentials
    from sb3_mprs.shaping.config import ShapingConfig

    n_uavs, n_targets, grid = shape
    layout = StateLayout(n_uavs, n_targets, grid)
    rng = np.random.default_rng(sum(shape) + len(kind))
    for shaping in (ShapingConfig(), ShapingConfig(c0=2.5, steepness=3.0, centre=0.2, support_threshold=0.5)):
        states = _random_states(layout, 16, rng, kind)
        reference = state_potentials(states, layout, shaping, kernel=None)
        compiled = state_potentials(states, layout, shaping, kernel=field_kernel)
        np.testing.assert_array_equal(compiled, reference)
        assert compiled.dtype == reference.dtype == np.float64
        np.testing.assert_array_equal(state_potentials(states[0], layout, shaping, kernel=field_kernel), reference[:1])


@needs_numba
def test_compiled_state_potentials_on_env_states_and_critic_states() -> None:
    """States of real episodes (4v6, random actions), as the global state and as agent-specific critic states."""
    from sb3_mprs.envs.state import StateLayout
    from sb3_mprs.shaping.callback import state_potentials
    from sb3_mprs.shaping.config import ShapingConfig
    from sb3_mprs.vec_env import make_vec_env

    env = make_vec_env("4v6", n_envs=3, seed=1, critic_state="agent_local")
    layout = StateLayout.from_config(env.config)
    rng = np.random.default_rng(0)
    env.reset()
    states = []
    for _ in range(120):
        obs, *_ = env.step(rng.integers(0, 5, size=env.num_envs))
        states.append(obs["state"])
    batch = np.concatenate(states)  # critic states, (steps * slots, critic_size)
    shaping = ShapingConfig()
    compiled = state_potentials(batch, layout, shaping, kernel=field_kernel)
    np.testing.assert_array_equal(compiled, state_potentials(batch, layout, shaping, kernel=None))
    np.testing.assert_array_equal(compiled, state_potentials(batch[:, : layout.size], layout, shaping, kernel=None))
    assert (compiled > 0).any() and (compiled < 1).all()


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "numba"])
@pytest.mark.parametrize(
    "spoil, match",
    [
        (lambda s, lay: s.__setitem__((0, -1), np.nan), r"beliefs must be finite probabilities"),
        (lambda s, lay: s.__setitem__((1, -3), 1.5), r"beliefs must be finite probabilities in \[0, 1\]"),
        (lambda s, lay: s.__setitem__((0, -2), -0.25), r"beliefs must be finite probabilities"),
        (lambda s, lay: s.__setitem__((0, 0), 1.7), r"off the grid|uav_positions must be cells"),
    ],
    ids=["nan", "above-one", "negative", "off-grid"],
)
def test_state_potentials_reject_bad_states(compiled, spoil, match) -> None:
    if compiled and field_kernel is None:
        pytest.skip("numba is not installed")
    from sb3_mprs.envs.state import StateLayout
    from sb3_mprs.shaping.callback import state_potentials
    from sb3_mprs.shaping.config import ShapingConfig

    layout = StateLayout(2, 3, 5)
    states = _random_states(layout, 2, np.random.default_rng(3), "blobs")
    spoil(states, layout)
    with pytest.raises(ValueError, match=match):
        state_potentials(states, layout, ShapingConfig(), kernel=field_kernel if compiled else None)
    with pytest.raises(ValueError, match="state vectors must have length"):
        state_potentials(states[:, :-1], layout, ShapingConfig(), kernel=field_kernel if compiled else None)


def test_sb3_mprs_numba_0_turns_the_callback_kernel_off(monkeypatch: pytest.MonkeyPatch) -> None:
    from sb3_mprs.shaping.fields import field_kernel as _field_kernel

    monkeypatch.setenv("SB3_MPRS_NUMBA", "0")
    assert _field_kernel() is None
    monkeypatch.setenv("SB3_MPRS_NUMBA", "1")
    assert _field_kernel() is field_kernel
