"""Heuristic baselines: kinematics obeyed in the env, Scanline coverage bound, Greedy steering, Mixed teams, API."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sb3_mprs.baselines import (
    GreedyBeliefPolicy,
    MixedTeamPolicy,
    OraclePolicy,
    RandomPolicy,
    ScanlinePolicy,
    strip_bounds,
)
from sb3_mprs.envs import HARD_WORLD, make_config, parallel_env
from sb3_mprs.envs.kinematics import ACTION_TURNS, N_ACTIONS, N_HEADINGS, TURN_TABLE, step_uavs
from sb3_mprs.envs.state import LocalLayout
from sb3_mprs.rollout import attach_env

POLICIES = {
    "scanline": ScanlinePolicy,
    "scanline-rows": lambda cfg, seed=None: ScanlinePolicy(cfg, seed, pattern="rows"),
    "greedy": GreedyBeliefPolicy,
    "random": RandomPolicy,
    "oracle": OraclePolicy,
}
"""The oracle is handed the env after each reset (``attach_env``, as ``run_episode`` does); the others ignore it."""
WORLDS = {
    "2v3": make_config("2v3", max_steps=80),
    "4v6": make_config("4v6", max_steps=80),
    "6v9": make_config("6v9", max_steps=80),
    "3x3-2v1": make_config(grid_size=3, n_uavs=2, n_targets=1, max_steps=40),
    "7x7-3v2": make_config(grid_size=7, n_uavs=3, n_targets=2, max_steps=60),
    "10x10-5v4-uniform": make_config(grid_size=10, n_uavs=5, n_targets=4, motion="uniform", max_steps=60),
    "4x4-7v2": make_config(grid_size=4, n_uavs=7, n_targets=2, max_steps=40),
    "9x9-3v3-private": make_config(grid_size=9, n_uavs=3, n_targets=3, share_positions=False, max_steps=60),
}


# ----------------------------------------------------------------------------- helpers
def _edge_class(v: np.ndarray, g: int) -> np.ndarray:
    return np.where(v <= 0, 0, np.where(v >= g - 1, 2, 1))


def _signed_turn(old: np.ndarray, new: np.ndarray) -> np.ndarray:
    t = (new - old) % N_HEADINGS
    return np.where(t > 4, t - N_HEADINGS, t)


def _any_action_as_requested(pos: np.ndarray, heading: np.ndarray, g: int) -> np.ndarray:
    """Per UAV: can some action be flown with the turn it asks for (False only in a corner facing out)?"""
    ok = np.zeros(len(pos), dtype=bool)
    for a in range(N_ACTIONS):
        new_h = TURN_TABLE[_edge_class(pos[:, 0], g), _edge_class(pos[:, 1], g), heading, a]
        ok |= new_h == (heading + ACTION_TURNS[a]) % N_HEADINGS
    return ok


def _batch(obs: dict) -> dict[str, np.ndarray]:
    agents = sorted(obs, key=lambda a: int(a.split("_")[1]))
    return {key: np.stack([obs[a][key] for a in agents]) for key in ("local", "state")}


def _obs_at(env, pos: np.ndarray, heading: np.ndarray, empty_map: bool = False) -> dict[str, np.ndarray]:
    """Observations of the whole team with the UAVs put at ``pos`` / ``heading`` on a reset env.

    The env builds them itself (so the local layout stays its business); this pokes the pose
    arrays of the engine the env is a view of, which is test-only.
    """
    engine, copy = env.engine, env.copy
    engine.uav_positions[copy] = np.asarray(pos, dtype=np.int64)
    engine.uav_headings[copy] = np.asarray(heading, dtype=np.int64)
    if empty_map:
        engine.beliefs[copy] = 0.0
    return _batch(env._observations())


def _kinematic_distance_to(cell: tuple[int, int], g: int) -> np.ndarray:
    """``D[x, y, h]``: fewest steps to reach ``cell`` from each UAV state, by value iteration over step_uavs."""
    x, y, h = (v.ravel() for v in np.meshgrid(np.arange(g), np.arange(g), np.arange(N_HEADINGS), indexing="ij"))
    n = len(x)
    succ = np.empty((n, N_ACTIONS), dtype=np.int64)
    for a in range(N_ACTIONS):
        p, nh = step_uavs(np.stack([x, y], axis=1), h, np.full(n, a), g)
        succ[:, a] = (p[:, 0] * g + p[:, 1]) * N_HEADINGS + nh
    dist = np.where((x == cell[0]) & (y == cell[1]), 0, 10**6)
    for _ in range(4 * g * g):
        new = np.minimum(dist, dist[succ].min(axis=1) + 1)
        if np.array_equal(new, dist):
            break
        dist = new
    return dist.reshape(g, g, N_HEADINGS)


# ------------------------------------------------------------------- kinematics in the env
@pytest.mark.parametrize("world", sorted(WORLDS))
@pytest.mark.parametrize("name", sorted(POLICIES))
def test_policies_obey_kinematics_in_env(name, world):
    """Whole episodes: one king move a step, on the map, the env's turn rule; heuristics fly what they ask for."""
    cfg = WORLDS[world]
    g = cfg.grid_size
    policy = POLICIES[name](cfg, seed=3)
    env = parallel_env(cfg)
    for seed in range(2):
        obs, _ = env.reset(seed=seed)
        attach_env(policy, env)
        while env.agents:
            pos, heading = env.uav_positions.copy(), env.uav_headings.copy()
            actions, _ = policy.predict(_batch(obs))
            assert actions.shape == (cfg.n_uavs,) and actions.dtype.kind == "i"
            assert ((actions >= 0) & (actions < N_ACTIONS)).all()
            obs, *_ = env.step({f"uav_{i}": int(a) for i, a in enumerate(actions)})
            new_pos, new_heading = env.uav_positions, env.uav_headings
            assert ((new_pos >= 0) & (new_pos < g)).all()
            assert (np.abs(new_pos - pos).max(axis=1) == 1).all()
            expected = TURN_TABLE[_edge_class(pos[:, 0], g), _edge_class(pos[:, 1], g), heading, actions]
            np.testing.assert_array_equal(new_heading, expected)
            turn = _signed_turn(heading, new_heading)
            feasible = _any_action_as_requested(pos, heading, g)
            # within +-90 deg unless the UAV sat in a corner facing out (boundary rule: +-135 / 180)
            assert (np.abs(turn[feasible]) <= 2).all()
            if name != "random":  # the heuristics ask for moves they can fly
                np.testing.assert_array_equal(turn[feasible], ACTION_TURNS[actions][feasible])
        assert len(env.trajectories) == env.num_steps + 1


# ------------------------------------------------------------------------------- scanline
def test_strip_bounds_tile_the_map():
    for g, n in [(15, 4), (15, 6), (3, 2), (16, 5), (4, 7)]:
        lo, hi = strip_bounds(n, g).T
        assert lo[0] == 0 and hi[-1] == g - 1 and (hi >= lo).all()
        if n <= g:  # contiguous, disjoint, widths differ by at most one
            np.testing.assert_array_equal(lo[1:], hi[:-1] + 1)
            assert np.ptp(hi - lo) <= 1


SWEEP_WORLDS = [(15, 4), (15, 2), (15, 6), (15, 1), (3, 1), (3, 2), (7, 3), (8, 3), (10, 4), (4, 7), (16, 5)]


@pytest.mark.parametrize(("g", "n"), SWEEP_WORLDS)
def test_scanline_rows_cover_their_strip_within_the_lane_bound(g, n):
    """Rows (the legacy sweep): each UAV alone sees its whole strip within ``d + 5 + P - 1`` steps, then repeats.

    Bound, per UAV with strip rows ``lo..hi`` (width ``w``) on a ``G x G`` map, starting ``d`` rows
    from its strip (any heading):

    - transit: ``d + 5`` steps (``d`` rows of king moves, plus at most 5 steps to turn round and
      line up with a lane);
    - one lap of ``P`` steps sees the whole strip, in ``P - 1`` moves after joining it.  Lanes are
      one cell apart and a U-turn is two 90-degree turns whose steps each land on a new cell, so a
      comb with a return lane costs no overhead: ``P = w * G`` if ``w`` is even, or ``G`` is even and
      ``w >= 2``.  Otherwise (both odd, or ``w = 1``) no revisit-free lap exists and the lap is closed by
      flying back along the strip: at most ``G - 1`` steps plus a 5-step turn-round, ``P <= w*G + G + 4``.
    """
    cfg = make_config(grid_size=g, n_uavs=n, n_targets=1)
    policy = ScanlinePolicy(cfg, pattern="rows")
    lo, hi = strip_bounds(n, g).T
    w = hi - lo + 1
    no_overhead = (w % 2 == 0) | ((g % 2 == 0) & (w >= 2))
    lap = np.where(no_overhead, w * g, w * g + g + 4)
    assert all(len(route) <= p for route, p in zip(policy.routes, lap, strict=True))
    strip_cells = [{(x, y) for x in range(a, b + 1) for y in range(g)} for a, b in zip(lo, hi, strict=True)]
    env = parallel_env(cfg)
    env.reset(seed=0)
    rng = np.random.default_rng(g * 100 + n)
    for _ in range(12):
        pos, heading = rng.integers(0, g, size=(n, 2)), rng.integers(0, N_HEADINGS, size=n)
        d = np.maximum(lo - pos[:, 0], 0) + np.maximum(pos[:, 0] - hi, 0)
        bound = d + 5 + lap - 1
        horizon = int(bound.max() + lap.max()) + 1
        trail = [pos]
        for _ in range(horizon):
            actions, _ = policy.predict(_obs_at(env, pos, heading))
            pos, heading = step_uavs(pos, heading, actions, g)
            trail.append(pos)
        trail = np.array(trail)  # (T+1, n, 2)
        for k in range(n):
            seen: set[tuple[int, int]] = set()
            t = 0
            for t, cell in enumerate(map(tuple, trail[:, k].tolist())):  # noqa: B007 (t is read after the loop)
                seen.add(cell)
                if strip_cells[k] <= seen:
                    break
            assert strip_cells[k] <= seen, f"UAV {k} never covered its strip"
            assert t <= bound[k], f"UAV {k} covered rows {lo[k]}..{hi[k]} after {t} > {bound[k]} steps"
            # the lap repeats: periodic once on the route (which it joins within the transit bound)
            p = len(policy.routes[k])
            start = int(d[k] + 5)
            np.testing.assert_array_equal(trail[start + p : start + 2 * p, k], trail[start : start + p, k])
    # union of the strips is the whole map
    assert set().union(*strip_cells) == {(x, y) for x in range(g) for y in range(g)}


def test_scanline_rows_cover_empty_map_in_env():
    """Rows (the legacy sweep) through the env's own observations: a target never confirmed, and env.trajectories."""
    # eta_exist = 1 and a moving target: the spread belief never reaches 1, so nothing is confirmed;
    # a slow target on a 16-cell-wide map rarely escapes before the sweep ends
    cfg = make_config(
        "4v6", grid_size=16, n_targets=1, eta_exist=1.0, target_speed=1.0, motion="uniform", max_steps=200
    )
    policy = ScanlinePolicy(cfg, pattern="rows")
    lo, hi = strip_bounds(cfg.n_uavs, cfg.grid_size).T
    lap = (hi - lo + 1) * cfg.grid_size  # even widths: no overhead
    env = parallel_env(cfg)
    obs, _ = env.reset(seed=0)
    d = np.maximum(lo - env.uav_positions[:, 0], 0) + np.maximum(env.uav_positions[:, 0] - hi, 0)
    bound = int((d + 5 + lap - 1).max())
    while env.agents and env.num_steps < bound:
        actions, _ = policy.predict(_batch(obs))
        obs, *_ = env.step({f"uav_{i}": int(a) for i, a in enumerate(actions)})
    assert env.num_steps == bound, "the episode ended before the sweep could finish (pick another seed)"
    seen = np.zeros((cfg.grid_size, cfg.grid_size), dtype=bool)
    trail = env.trajectories.reshape(-1, 2)
    seen[trail[:, 0], trail[:, 1]] = True
    assert seen.all()


# --------------------------------------------------------------------------------- greedy
@pytest.mark.parametrize("seed", range(6))
def test_greedy_heads_straight_for_a_single_cell_belief(seed):
    """One still target: the belief is one cell; every UAV's kinematic distance to it falls by one each step.

    The own-cell footprint of the hard world: with the default 3 x 3 block a UAV one cell away may confirm
    the find before anyone arrives."""
    cfg = make_config("2v3", **HARD_WORLD, n_targets=1, target_speed=0.0)
    policy = GreedyBeliefPolicy(cfg)
    env = parallel_env(cfg)
    obs, _ = env.reset(seed=seed)
    goal = tuple(int(v) for v in env.target_starts[0])
    dist = _kinematic_distance_to(goal, cfg.grid_size)
    decoded = LocalLayout.from_config(cfg).decode(_batch(obs)["local"])
    np.testing.assert_array_equal(policy.claims(decoded), [goal[0] * cfg.grid_size + goal[1]] * cfg.n_uavs)

    def dist_now():
        return dist[env.uav_positions[:, 0], env.uav_positions[:, 1], env.uav_headings]

    d0 = dist_now()
    first_arrival = None
    reached = np.zeros(cfg.n_uavs, dtype=bool)
    while env.agents and not reached.all():
        before = dist_now()
        actions, _ = policy.predict(_batch(obs))
        obs, *_ = env.step({f"uav_{i}": int(a) for i, a in enumerate(actions)})
        after = dist_now()
        np.testing.assert_array_equal(after[~reached], before[~reached] - 1)
        reached |= after == 0
        if first_arrival is None and reached.any():
            first_arrival = env.num_steps
    assert first_arrival == d0.min()  # the nearest UAV arrives by the shortest flyable path


def test_greedy_assignment_is_the_same_from_every_uav():
    cfg = make_config("6v9")
    policy = GreedyBeliefPolicy(cfg, claim_radius=1)
    env = parallel_env(cfg)
    layout = LocalLayout.from_config(cfg)
    obs, _ = env.reset(seed=5)
    for _ in range(15):
        decoded = layout.decode(_batch(obs)["local"])
        assignment = policy.assignment(decoded)
        assert (assignment == assignment[0]).all()
        np.testing.assert_array_equal(policy.claims(decoded), assignment[0])
        # a claim blocks its radius-1 neighbourhood for later UAVs (plenty of belief is left here)
        cells = np.stack(np.divmod(assignment[0], cfg.grid_size), axis=1)
        gap = np.abs(cells[:, None] - cells[None]).max(axis=2)
        assert (gap[np.triu_indices(cfg.n_uavs, 1)] > 1).all()
        actions, _ = policy.predict(_batch(obs))
        obs, *_ = env.step({f"uav_{i}": int(a) for i, a in enumerate(actions)})
        if not env.agents:
            break


def test_greedy_team_positions_rebuilt_in_index_order():
    cfg = make_config("4v6")
    env = parallel_env(cfg)
    env.reset(seed=0)
    pos = np.array([[0, 1], [2, 3], [4, 5], [6, 7]])
    local = _obs_at(env, pos, np.zeros(4, dtype=np.int64))["local"]
    team = GreedyBeliefPolicy(cfg).team_positions(LocalLayout.from_config(cfg).decode(local))
    np.testing.assert_array_equal(team, np.broadcast_to(pos, (4, 4, 2)))


def test_greedy_falls_back_to_the_sweep_on_an_empty_map():
    cfg = make_config("4v6")
    env = parallel_env(cfg)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pos, heading = rng.integers(0, 15, size=(4, 2)), rng.integers(0, N_HEADINGS, size=4)
    local = _obs_at(env, pos, heading, empty_map=True)["local"]
    sweep = ScanlinePolicy(cfg, pattern="rows")  # the fallback of the greedy runs made so far
    np.testing.assert_array_equal(GreedyBeliefPolicy(cfg).predict(local)[0], sweep.predict(local)[0])


def test_greedy_beats_random_on_4v6():
    cfg = make_config("4v6")
    rates = {}
    for name, policy in {"greedy": GreedyBeliefPolicy(cfg), "random": RandomPolicy(cfg, seed=0)}.items():
        env = parallel_env(cfg)
        found = []
        for seed in range(10):
            obs, _ = env.reset(seed=seed)
            while env.agents:
                actions, _ = policy.predict(_batch(obs))
                obs, _, _, _, infos = env.step({f"uav_{i}": int(a) for i, a in enumerate(actions)})
            found.append(infos["uav_0"]["search"]["detection_rate"])
        rates[name] = np.mean(found)
    assert rates["greedy"] > rates["random"] + 0.1, rates


# ------------------------------------------------------------------------------ mixed team
class _Recorder:
    """A stand-in for a trained model: constant action, remembers what it was given."""

    def __init__(self, action: int) -> None:
        self.action = action
        self.calls: list = []

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        self.calls.append((observation, deterministic))
        n = len(observation["local"]) if isinstance(observation, dict) else len(observation)
        return np.full(n, self.action), None


@pytest.mark.parametrize("n_coop", [0, 1, 2, 4])
def test_mixed_team_routes_cooperative_and_random_uavs(n_coop):
    cfg = make_config("4v6")
    env = parallel_env(cfg)
    obs, _ = env.reset(seed=0)
    batch = _batch(obs)
    order = np.array([3, 0, 2, 1])  # rows in any order: routing goes by the index in the observation
    shuffled = {k: v[order] for k, v in batch.items()}
    recorder = _Recorder(action=4)
    mixed = MixedTeamPolicy(recorder, n_coop, cfg, seed=7)
    actions, state = mixed.predict(shuffled, deterministic=False)
    assert state is None and actions.shape == (4,)
    coop = order < n_coop
    assert (actions[coop] == 4).all()
    expected_random = RandomPolicy(cfg, seed=7).predict(shuffled["local"][~coop])[0] if (~coop).any() else []
    np.testing.assert_array_equal(actions[~coop], expected_random)
    if n_coop == 0:
        assert recorder.calls == []
    else:
        (sub, deterministic), *_ = recorder.calls
        assert deterministic is False
        assert set(sub) == {"local", "state"}  # an SB3 model with a Dict space gets its whole observation
        np.testing.assert_array_equal(sub["local"], shuffled["local"][coop])
    # a single observation goes through the same routing
    single, _ = mixed.predict({k: v[1] for k, v in shuffled.items()})
    assert isinstance(single, int)
    if order[1] < n_coop:
        assert single == 4


def test_mixed_team_with_heuristic_runs_an_episode():
    cfg = make_config("4v6")
    mixed = MixedTeamPolicy(GreedyBeliefPolicy(cfg), 2, cfg, seed=0)
    greedy = GreedyBeliefPolicy(cfg)
    env = parallel_env(cfg)
    obs, _ = env.reset(seed=1)
    while env.agents:
        batch = _batch(obs)
        actions, _ = mixed.predict(batch)
        np.testing.assert_array_equal(actions[:2], greedy.predict(batch)[0][:2])
        obs, *_ = env.step({f"uav_{i}": int(a) for i, a in enumerate(actions)})


# ----------------------------------------------------------------------------------- API
@pytest.mark.parametrize("name", ["scanline", "greedy", "oracle"])
@pytest.mark.parametrize("world", ["4v6", "9x9-3v3-private"])
def test_single_and_batch_predict_agree(name, world):
    cfg = WORLDS[world]
    policy = POLICIES[name](cfg)
    env = parallel_env(cfg)
    obs, _ = env.reset(seed=2)
    attach_env(policy, env)
    for _ in range(10):
        batch = _batch(obs)
        actions, state = policy.predict(batch, state="kept", episode_start=np.zeros(cfg.n_uavs, dtype=bool))
        assert state == "kept"
        np.testing.assert_array_equal(policy.predict(batch["local"])[0], actions)  # bare array
        singles = [policy.predict(obs[f"uav_{i}"])[0] for i in range(cfg.n_uavs)]
        assert all(isinstance(a, int) for a in singles)
        np.testing.assert_array_equal(singles, actions)
        np.testing.assert_array_equal(policy.predict(batch["local"][::-1])[0], actions[::-1])  # rows independent
        obs, *_ = env.step({f"uav_{i}": int(a) for i, a in enumerate(actions)})
        if not env.agents:
            break


def test_random_policy_is_seeded_and_uniform():
    cfg = make_config("4v6")
    env = parallel_env(cfg)
    local = _batch(env.reset(seed=0)[0])["local"]
    runs = [[RandomPolicy(cfg, seed=s).predict(local)[0] for _ in range(3)] for s in (11, 11, 12)]
    p = RandomPolicy(cfg, seed=11)
    first = [p.predict(local)[0] for _ in range(3)]
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])
    p.reset()
    np.testing.assert_array_equal([p.predict(local)[0] for _ in range(3)], first)
    draws = RandomPolicy(cfg, seed=0).predict(np.repeat(local, 2500, axis=0))[0]
    counts = np.bincount(draws, minlength=N_ACTIONS)
    assert counts.sum() == 10_000 and (np.abs(counts - 2000) < 200).all()
    assert isinstance(RandomPolicy(cfg, seed=0).predict(local[0])[0], int)


@pytest.mark.parametrize(
    ("build", "error", "match"),
    [
        (lambda: ScanlinePolicy("5v5"), ValueError, "unknown scenario"),
        (lambda: ScanlinePolicy(4), TypeError, "scenario_or_config"),
        (lambda: RandomPolicy("4v6", seed=-1), ValueError, "seed"),
        (lambda: RandomPolicy("4v6", seed=1.5), TypeError, "seed"),
        (lambda: GreedyBeliefPolicy("4v6", distance_scale=0.0), ValueError, "distance_scale"),
        (lambda: GreedyBeliefPolicy("4v6", distance_scale="far"), TypeError, "distance_scale"),
        (lambda: GreedyBeliefPolicy("4v6", claim_radius=-1), ValueError, "claim_radius"),
        (lambda: GreedyBeliefPolicy("4v6", claim_radius=1.5), TypeError, "claim_radius"),
        (lambda: GreedyBeliefPolicy("4v6", belief_floor=-1.0), ValueError, "belief_floor"),
        (lambda: MixedTeamPolicy(RandomPolicy("4v6"), 5, "4v6"), ValueError, r"n_cooperative .*an int in \[0, 4\]"),
        (lambda: GreedyBeliefPolicy("4v6", distance_scale=True), TypeError, "distance_scale"),
        (lambda: GreedyBeliefPolicy("4v6", belief_floor=math.nan), ValueError, "belief_floor"),
        (lambda: RandomPolicy("4v6", seed=True), TypeError, "seed"),
        (lambda: MixedTeamPolicy(RandomPolicy("4v6"), -1, "4v6"), ValueError, "n_cooperative"),
        (lambda: MixedTeamPolicy(RandomPolicy("4v6"), 2.0, "4v6"), TypeError, "n_cooperative"),
        (lambda: MixedTeamPolicy(object(), 2, "4v6"), TypeError, "predict"),
    ],
)
def test_constructor_arguments_are_validated(build, error, match):
    with pytest.raises(error, match=match):
        build()


def test_unbounded_distance_scale_and_callable_teammates_are_accepted():
    """``distance_scale=math.inf`` disables the discount; a mixed team takes a local -> actions callable too."""
    assert GreedyBeliefPolicy("4v6", distance_scale=math.inf).distance_scale == math.inf
    calls = []
    team = MixedTeamPolicy(lambda local: calls.append(len(local)) or np.full(len(local), 2), 2, "4v6", seed=0)
    env = parallel_env("4v6")
    obs, _ = env.reset(seed=0)
    actions, _ = team.predict(np.stack([obs[a]["local"] for a in env.possible_agents]))
    assert calls == [2] and actions[:2].tolist() == [2, 2]  # UAVs 0 and 1 cooperate, 2 and 3 act randomly


def test_predict_rejects_malformed_observations():
    policy = GreedyBeliefPolicy("4v6")
    with pytest.raises(ValueError, match="local observations must have shape"):
        policy.predict(np.zeros((4, 10), dtype=np.float32))
    with pytest.raises(ValueError, match="local observations must have shape"):
        policy.predict(np.zeros((2, 4, policy.layout.size), dtype=np.float32))
    with pytest.raises(KeyError, match="'local'"):
        policy.predict({"state": np.zeros(3)})
