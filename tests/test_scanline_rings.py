"""Scanline's rings: the ring geometry, the share-out over UAVs, coverage in flight, the options and their errors."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_mprs.baselines import GreedyBeliefPolicy, ScanlinePolicy
from sb3_mprs.baselines.heuristics.rings import cycle_states, join_loops, ring_assignment, ring_cells, ring_insets
from sb3_mprs.baselines.heuristics.scanline import footprint_reach
from sb3_mprs.baselines.heuristics.state_graph import transition_table
from sb3_mprs.envs import HARD_WORLD, make_config, parallel_env
from sb3_mprs.envs.kinematics import N_HEADINGS, step_uavs


def _obs_at(env, pos: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """The team's local observations with the UAVs put at ``pos`` / ``heading`` (pokes the engine: test-only)."""
    env.engine.uav_positions[env.copy] = pos
    env.engine.uav_headings[env.copy] = heading
    obs = env._observations()
    return np.stack([obs[f"uav_{i}"]["local"] for i in range(len(pos))])


def _fly(policy: ScanlinePolicy, pos: np.ndarray, heading: np.ndarray, steps: int) -> np.ndarray:
    """UAV cells ``(steps + 1, N, 2)`` flown by ``policy`` from ``pos`` / ``heading`` (the kinematics, no env step)."""
    env = parallel_env(policy.config)
    env.reset(seed=0)
    trail = [pos]
    for _ in range(steps):
        actions, _ = policy.predict(_obs_at(env, pos, heading))
        pos, heading = step_uavs(pos, heading, actions, policy.grid_size)
        trail.append(pos)
    return np.array(trail)


# ----------------------------------------------------------------------------- geometry
def test_ring_cells_by_hand():
    assert ring_cells(5, 1) == [(1, 1), (2, 1), (3, 1), (3, 2), (3, 3), (2, 3), (1, 3), (1, 2)]
    assert ring_cells(5, 1, counter_clockwise=False) == [(1, 1), (1, 2), (1, 3), (2, 3), (3, 3), (3, 2), (3, 1), (2, 1)]
    assert ring_cells(4, 1) == [(1, 1), (2, 1), (2, 2), (1, 2)]  # side 1: a 2 x 2 circle
    assert len(ring_cells(15, 2)) == 40 and len(ring_cells(15, 5)) == 16
    with pytest.raises(ValueError, match="inset 2 does not fit a 5x5 map"):
        ring_cells(5, 2)


@pytest.mark.parametrize(("g", "spacing", "first", "expected"), [
    (15, 3, 2, [2, 5]),  # the default for the 3 x 3 footprint: bands 1-3 and 4-6
    (15, 3, 1, [1, 4]),  # inset 7 would be a single cell: no ring
    (15, 3, 0, [0, 3, 6]),
    (15, 1, 1, [1, 2, 3, 4, 5, 6]),  # own-cell footprint (the hard world)
    (10, 1, 1, [1, 2, 3, 4]),
    (4, 3, 2, [1]),  # too small for the first inset: the innermost ring that fits
    (3, 3, 2, [0]),
])  # fmt: skip
def test_ring_insets(g, spacing, first, expected):
    assert ring_insets(g, spacing, first) == expected


def test_rings_are_flyable_closed_routes_without_revisits():
    for g in (3, 4, 5, 10, 15, 16):
        for r in ring_insets(g, 1, 0):
            for ccw in (True, False):
                cells = ring_cells(g, r, ccw)
                states = cycle_states(cells, g)
                assert states is not None and len(set(cells)) == len(cells)


# ------------------------------------------------------------------------------ share-out
@pytest.mark.parametrize(("n", "lengths", "expected"), [
    (2, [40, 16], [([0], True), ([1], True)]),
    (4, [40, 16], [([0], True), ([0], False), ([0], True), ([1], True)]),  # quotas 2.86 / 1.14
    (6, [40, 16], [([0], True), ([0], False), ([0], True), ([0], False), ([1], True), ([1], False)]),
    (3, [48, 24, 8], [([0], True), ([1], True), ([2], True)]),  # every ring gets a UAV
    (1, [28, 20, 12, 4], [([0, 1, 2, 3], True)]),
    (2, [48, 40, 32, 24, 16, 8], [([0, 1], True), ([2, 3, 4, 5], True)]),  # 88 / 80: the most even split
])  # fmt: skip
def test_ring_assignment_by_hand(n, lengths, expected):
    assert ring_assignment(n, lengths) == expected


@pytest.mark.parametrize("n", range(1, 13))
def test_ring_assignment_uses_every_uav_and_every_ring(n):
    lengths = [48, 40, 32, 24, 16, 8]
    out = ring_assignment(n, lengths)
    assert len(out) == n
    flown = sorted(k for rings, _ in out for k in rings)
    assert set(flown) == set(range(len(lengths)))
    if n < len(lengths):  # contiguous groups, each ring once
        assert flown == list(range(len(lengths)))


def test_joined_rings_fly_every_ring_once_per_lap():
    g = 10
    next_state, as_requested = transition_table(g)
    loops = [ring_cells(g, r) for r in (1, 2, 3, 4)]
    route = join_loops(loops, g, next_state, as_requested)
    assert cycle_states(route, g) is not None
    for loop in loops:
        assert set(loop) <= set(route)
    assert len(route) - sum(map(len, loops)) <= 4 * 3  # the transits are short


# ----------------------------------------------------------------------------- in flight
@pytest.mark.parametrize("scenario", ["2v3", "4v6", "6v9"])
def test_default_rings_match_the_footprint(scenario):
    policy = ScanlinePolicy(scenario)
    assert footprint_reach(policy.config) == 1  # the 3 x 3 block
    assert policy.ring_insets == [2, 5]  # spaced 3 = the footprint's width, the outer one 2 cells in
    assert sorted(map(len, policy.routes)) == sorted(40 if rings == [0] else 16 for rings, _ in policy.assignment)


@pytest.mark.parametrize("scenario", ["2v3", "4v6", "6v9"])
def test_rings_sweep_every_band_from_any_start(scenario):
    """From random starts, the team joins its rings and one lap later has seen every cell of insets 1..6.

    The edge row (inset 0) and the centre cell (inset 7) lie outside the rings' bands by design.
    """
    policy = ScanlinePolicy(scenario)
    g, n = policy.grid_size, policy.n_uavs
    rng = np.random.default_rng(7)
    inset = np.minimum(np.arange(g), g - 1 - np.arange(g))
    band = (np.minimum.outer(inset, inset) >= 1) & (np.minimum.outer(inset, inset) <= 6)
    for _ in range(5):
        pos, heading = rng.integers(0, g, size=(n, 2)), rng.integers(0, N_HEADINGS, size=n)
        join = 2 * g  # more than the kinematic distance from any state to any ring
        lap = max(map(len, policy.routes))
        trail = _fly(policy, pos, heading, join + 2 * lap)
        seen = np.zeros((g, g), dtype=bool)
        for cell in trail[join : join + lap + 1].reshape(-1, 2):
            x, y = cell
            seen[max(0, x - 1) : x + 2, max(0, y - 1) : y + 2] = True  # the 3 x 3 footprint
        assert seen[band].all()
        for k, route in enumerate(policy.routes):  # on its ring: periodic with the ring's length
            p = len(route)
            np.testing.assert_array_equal(trail[join + p : join + 2 * p, k], trail[join : join + p, k])
            assert {tuple(c) for c in trail[join : join + p, k].tolist()} == set(route)


def test_two_uavs_on_one_ring_fly_opposite_ways():
    policy = ScanlinePolicy("4v6")
    assert policy.assignment[0] == ([0], True) and policy.assignment[1] == ([0], False)
    assert policy.routes[1] == [policy.routes[0][0], *policy.routes[0][:0:-1]]


def test_rows_is_the_legacy_sweep_and_greedy_keeps_it():
    rows = ScanlinePolicy("4v6", pattern="rows")
    assert [len(r) for r in rows.routes] == [58, 60, 60, 60]  # strips of 3, 4, 4, 4 rows, one-cell lanes
    np.testing.assert_array_equal(GreedyBeliefPolicy("4v6")._sweep._table, rows._table)


def test_hard_world_rings_follow_the_own_cell_footprint():
    policy = ScanlinePolicy(make_config("4v6", **HARD_WORLD))
    assert footprint_reach(policy.config) == 0
    assert policy.ring_insets == [1, 2, 3, 4, 5, 6]  # one cell apart
    assert [rings for rings, _ in policy.assignment] == [[0], [1], [2], [3, 4, 5]]


def test_field_single_uav_flies_every_ring():
    policy = ScanlinePolicy("field")
    (route,) = policy.routes
    for r in policy.ring_insets:
        assert set(ring_cells(policy.grid_size, r)) <= set(route)


def test_inset_moves_the_rings():
    assert ScanlinePolicy("4v6", inset=1).ring_insets == [1, 4]
    assert ScanlinePolicy("4v6", inset=0).ring_insets == [0, 3, 6]
    assert ScanlinePolicy("4v6", inset=40).ring_insets == [6]  # larger than the map: the innermost ring


# --------------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"pattern": "spiral"}, ValueError, r"ScanlinePolicy.pattern must be one of \['rings', 'rows'\], got 'spiral'"),
        ({"inset": -1}, ValueError, r"ScanlinePolicy.inset must be None or an int in \[0, inf\), got -1"),
        ({"inset": 1.5}, TypeError, r"ScanlinePolicy.inset must be None or an int"),
        ({"inset": True}, TypeError, r"ScanlinePolicy.inset"),
        ({"pattern": "rows", "inset": 2}, ValueError, r"inset applies to pattern 'rings' only, got inset=2"),
    ],
)
def test_bad_options_are_named(kwargs, error, match):
    with pytest.raises(error, match=match):
        ScanlinePolicy("4v6", **kwargs)
