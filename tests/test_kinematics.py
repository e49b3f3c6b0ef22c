"""UAV kinematics: headings, the turn table inside and at every edge and corner, staying on the map."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sb3_mprs.envs.kinematics import (
    ACTION_NAMES,
    ACTION_TURNS,
    DIRECTIONS,
    N_ACTIONS,
    N_HEADINGS,
    TURN_TABLE,
    step_uavs,
)

G = 5  # a 5 x 5 map: (2, 2) is interior, the rest of the ring below is on the boundary
INTERIOR = (2, 2)
EDGES = {"west": (0, 2), "east": (4, 2), "south": (2, 0), "north": (2, 4)}
CORNERS = {"south-west": (0, 0), "north-west": (0, 4), "south-east": (4, 0), "north-east": (4, 4)}
BOUNDARY = {**EDGES, **CORNERS}
HEADINGS_ACTIONS = list(itertools.product(range(N_HEADINGS), range(N_ACTIONS)))


def _step_one(pos, heading, action, grid=G):
    new_pos, new_heading = step_uavs(np.array([pos]), np.array([heading]), np.array([action]), grid)
    return tuple(int(v) for v in new_pos[0]), int(new_heading[0])


def _on_map(pos, grid=G):
    return all(0 <= v < grid for v in pos)


def _signed_turn(old, new):
    """Turn in 45-degree units, in -3..4 (4 = 180 deg)."""
    t = (new - old) % N_HEADINGS
    return t - N_HEADINGS if t > 4 else t


def test_direction_table_is_45_degree_steps_counter_clockwise_from_east():
    # heading h points at angle 45*h deg: (cos, sin) rounded to the grid, e.g. h=1 -> (1, 1), h=6 -> (0, -1)
    for h in range(N_HEADINGS):
        angle = np.deg2rad(45 * h)
        assert tuple(DIRECTIONS[h]) == (round(np.cos(angle)), round(np.sin(angle)))
    assert DIRECTIONS.tolist() == [[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1]]


def test_action_turns_and_names():
    # straight, left 45 (+1 = +45 deg, counter-clockwise), left 90, right 45, right 90
    assert ACTION_TURNS.tolist() == [0, 1, 2, -1, -2]
    assert ACTION_NAMES == ("straight", "left45", "left90", "right45", "right90")
    assert N_ACTIONS == 5 and N_HEADINGS == 8


def test_turn_table_shape_and_range():
    assert TURN_TABLE.shape == (3, 3, N_HEADINGS, N_ACTIONS)
    assert TURN_TABLE.min() >= 0 and TURN_TABLE.max() < N_HEADINGS


@pytest.mark.parametrize(("heading", "action"), HEADINGS_ACTIONS)
def test_interior_turns_as_requested_and_moves_one_cell(heading, action):
    pos, new_heading = _step_one(INTERIOR, heading, action)
    assert new_heading == (heading + ACTION_TURNS[action]) % N_HEADINGS
    assert pos == (INTERIOR[0] + DIRECTIONS[new_heading][0], INTERIOR[1] + DIRECTIONS[new_heading][1])
    assert TURN_TABLE[1, 1, heading, action] == new_heading


def _legal(pos, heading, turn):
    dx, dy = DIRECTIONS[(heading + turn) % N_HEADINGS]
    return _on_map((pos[0] + dx, pos[1] + dy))


@pytest.mark.parametrize("where", sorted(BOUNDARY))
@pytest.mark.parametrize(("heading", "action"), HEADINGS_ACTIONS)
def test_boundary_follows_documented_rule(where, heading, action):
    """Closest allowed turn to the request whose move stays inside; ties: requested side, then left.

    Only in a corner, heading diagonally outwards, does no allowed turn stay inside; then +135 deg.
    """
    start = BOUNDARY[where]
    pos, new_heading = _step_one(start, heading, action)
    assert _on_map(pos)
    assert max(abs(pos[0] - start[0]), abs(pos[1] - start[1])) == 1  # one step, Chebyshev 1
    assert pos == (start[0] + DIRECTIONS[new_heading][0], start[1] + DIRECTIONS[new_heading][1])
    turn = _signed_turn(heading, new_heading)
    requested = int(ACTION_TURNS[action])
    legal = [t for t in ACTION_TURNS.tolist() if _legal(start, heading, t)]
    if legal:
        assert turn in legal
        best = min(abs(t - requested) for t in legal)
        assert abs(turn - requested) == best
        ties = [t for t in legal if abs(t - requested) == best]
        same_side = [t for t in ties if np.sign(t) == np.sign(requested)]
        expected = max(same_side) if same_side else max(ties)  # max = the leftmost (positive) turn
        assert turn == expected
    else:
        # a corner, heading diagonally out of it: every one of the five moves leaves the map
        assert where in CORNERS
        dx, dy = DIRECTIONS[heading]
        assert dx != 0 and dy != 0 and not _on_map((start[0] + dx, start[1] + dy))
        assert turn == 3  # 135 deg, left first (the documented rule)


@pytest.mark.parametrize(
    ("start", "heading", "action", "expected_pos", "expected_heading"),
    [
        # west edge heading west, straight: left 90 and right 90 are the closest legal turns -> left wins,
        # and left of west is south (heading 6): (0, 2) -> (0, 1)
        ((0, 2), 4, 0, (0, 1), 6),
        # west edge heading west, right 90 requested: north is legal -> (0, 3) heading 2
        ((0, 2), 4, 4, (0, 3), 2),
        # west edge heading west, left 45 (SW, off the map): left 90 (south) is closest on the requested side
        ((0, 2), 4, 1, (0, 1), 6),
        # north edge heading NE, left 45 (north) is off; legal: right 45 / right 90 -> right 45 (east)
        ((2, 4), 1, 1, (3, 4), 0),
        # east edge heading north, straight: legal, nothing changes
        ((4, 2), 2, 0, (4, 3), 2),
        # east edge heading north, right 45 (NE) off; straight is closest -> north
        ((4, 2), 2, 3, (4, 3), 2),
        # south-west corner heading SW: all five moves leave -> 135 deg left -> east
        ((0, 0), 5, 0, (1, 0), 0),
        ((0, 0), 5, 4, (1, 0), 0),
        # north-east corner heading NE: 135 deg left of NE (heading 1 + 3 = 4) -> west
        ((4, 4), 1, 2, (3, 4), 4),
        # south-west corner heading west: only right 90 (north) stays inside, whatever is asked
        ((0, 0), 4, 0, (0, 1), 2),
        ((0, 0), 4, 2, (0, 1), 2),
        # south-east corner heading SE: 135 deg left of SE (7 + 3 = 10 = 2) -> north
        ((4, 0), 7, 3, (4, 1), 2),
    ],
)
def test_hand_worked_boundary_cases(start, heading, action, expected_pos, expected_heading):
    assert _step_one(start, heading, action) == (expected_pos, expected_heading)


@pytest.mark.parametrize("where", sorted(CORNERS))
def test_corner_diagonal_outward_takes_a_135_degree_turn(where):
    start = CORNERS[where]
    # the outward diagonal: away from the centre in both coordinates
    out = (-1 if start[0] == 0 else 1, -1 if start[1] == 0 else 1)
    heading = [tuple(d) for d in DIRECTIONS.tolist()].index(out)
    for action in range(N_ACTIONS):
        pos, new_heading = _step_one(start, heading, action)
        assert abs(_signed_turn(heading, new_heading)) == 3
        assert _on_map(pos)


@pytest.mark.parametrize("grid", [3, 4, 7])
def test_table_depends_only_on_edge_class(grid):
    """Every cell of a map (3 x 3 included) behaves like the class of its edges in TURN_TABLE."""
    for x, y in itertools.product(range(grid), range(grid)):
        cx = 0 if x == 0 else (2 if x == grid - 1 else 1)
        cy = 0 if y == 0 else (2 if y == grid - 1 else 1)
        for heading, action in HEADINGS_ACTIONS:
            pos, new_heading = _step_one((x, y), heading, action, grid)
            assert new_heading == TURN_TABLE[cx, cy, heading, action]
            assert _on_map(pos, grid)


def test_vectorised_step_equals_one_uav_at_a_time():
    rng = np.random.default_rng(0)
    n = 200
    positions = rng.integers(0, 6, size=(n, 2))
    headings = rng.integers(0, N_HEADINGS, size=n)
    actions = rng.integers(0, N_ACTIONS, size=n)
    new_pos, new_head = step_uavs(positions, headings, actions, 6)
    for i in range(n):
        assert _step_one(tuple(positions[i]), headings[i], actions[i], 6) == (tuple(new_pos[i]), new_head[i])


def test_step_does_not_modify_its_inputs():
    positions = np.array([[0, 0], [2, 2]])
    headings = np.array([5, 1])
    before = positions.copy(), headings.copy()
    step_uavs(positions, headings, np.array([0, 0]), 5)
    assert np.array_equal(positions, before[0]) and np.array_equal(headings, before[1])


@pytest.mark.parametrize("grid", [3, 4, 5, 15])
def test_uavs_never_leave_the_map_over_long_random_flights(grid):
    rng = np.random.default_rng(grid)
    n = 64
    positions = rng.integers(0, grid, size=(n, 2))
    headings = rng.integers(0, N_HEADINGS, size=n)
    for _ in range(500):
        actions = rng.integers(0, N_ACTIONS, size=n)
        new_pos, new_head = step_uavs(positions, headings, actions, grid)
        assert ((new_pos >= 0) & (new_pos < grid)).all()
        assert np.array_equal(new_pos - positions, DIRECTIONS[new_head])  # one step along the new heading
        turns = (new_head - headings) % N_HEADINGS
        assert np.isin(turns, [0, 1, 2, 3, 5, 6, 7]).all()  # never a U-turn
        positions, headings = new_pos, new_head
