"""Property tests of UAVSearchEnv over random valid configurations, seeds and action sequences."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mprs.envs import SearchConfig, UAVSearchEnv, belief
from sb3_mprs.envs.kinematics import DIRECTIONS, step_uavs

MAX_STEPS = 60


@st.composite
def configs(draw) -> SearchConfig:
    uav_speed = draw(st.floats(1.0, 100.0))
    p_max = draw(st.floats(0.05, 0.999))
    return SearchConfig(
        grid_size=draw(st.integers(3, 12)),
        cell_size_m=draw(st.floats(1.0, 2000.0)),
        n_uavs=draw(st.integers(1, 4)),
        n_targets=draw(st.integers(1, 5)),
        uav_speed=uav_speed,
        target_speed=draw(st.floats(0.0, 1.0)) * uav_speed,  # <= uav_speed exactly (x * 1.0 == x)
        max_steps=draw(st.integers(1, MAX_STEPS)),
        p_max=p_max,
        p_fa=draw(st.floats(0.001, 0.99)) * p_max,  # < p_max
        sensor_lambda=draw(st.floats(0.1, 2.0)),
        p_min=draw(st.floats(0.01, 1.0)) * p_max,  # in (0, p_max]
        eta_exist=draw(st.floats(0.01, 1.0)),
        outward_bias=draw(st.sampled_from([1.0, 0.0, 0.4])),
        shared_reward=draw(st.booleans()),
        share_positions=draw(st.booleans()),
    )


seeds = st.integers(0, 2**32 - 2)  # the env takes seeds in [0, 2**32 - 1]; a test re-seeds with seed + 1
action_lists = st.lists(st.integers(0, 4), min_size=1, max_size=MAX_STEPS * 4)


def _actions(env: UAVSearchEnv, actions: list[int], t: int) -> dict[str, int]:
    n = len(env.possible_agents)
    return {a: actions[(t * n + i) % len(actions)] for i, a in enumerate(env.agents)}


def _check_beliefs(env: UAVSearchEnv) -> None:
    b = env.beliefs
    assert b.shape == (env.config.n_targets, env.config.grid_size, env.config.grid_size)
    assert np.isfinite(b).all()
    assert b.min() >= 0.0 and b.max() <= 1.0 + 1e-12
    assert (b.reshape(len(b), -1).sum(axis=1) <= 1.0 + 1e-9).all()
    for j in np.flatnonzero(env.target_active):
        assert b[j][tuple(env.target_positions[j])] > 0.0, "the true cell of an active target lost all belief"
    for j in np.flatnonzero(env.target_found):
        assert not b[j].any(), "a found target's map must be zero"
    assert not (env.target_found & env.target_active).any()


@settings(max_examples=250, deadline=None)
@given(cfg=configs(), seed=seeds, actions=action_lists)
def test_beliefs_stay_probabilities(cfg, seed, actions):
    env = UAVSearchEnv(cfg)
    env.reset(seed=seed)
    _check_beliefs(env)
    t = 0
    while env.agents:
        obs, rewards, term, trunc, _ = env.step(_actions(env, actions, t))
        t += 1
        _check_beliefs(env)
        assert all(np.isfinite(r) and r >= 0.0 for r in rewards.values())
        for agent in env.possible_agents:
            assert env.observation_space(agent).contains(obs[agent])
    assert t <= cfg.max_steps


@settings(max_examples=150, deadline=None)
@given(cfg=configs(), seed=seeds, actions=action_lists)
def test_world_follows_its_dynamics(cfg, seed, actions):
    """UAVs move by kinematics.step_uavs; targets stay or make one move (never closer to the start if
    outward); a target leaves the map only by escaping, an escaped or found target never comes back, and a
    target is found only inside a UAV's sensor footprint."""
    env = UAVSearchEnv(cfg)
    env.reset(seed=seed)
    g = cfg.grid_size
    starts = np.array(env.target_starts)
    footprint, _ = belief.sensor_footprint(cfg.sensor_lambda, cfg.p_max, cfg.p_min)
    t = 0
    while env.agents:
        act = _actions(env, actions, t)
        t += 1
        pos, head = np.array(env.uav_positions), np.array(env.uav_headings)
        tpos, active, found = (
            np.array(env.target_positions),
            np.array(env.target_active),
            np.array(env.target_found),
        )
        env.step(act)
        exp_pos, exp_head = step_uavs(pos, head, np.array([act[a] for a in env.possible_agents]), g)
        np.testing.assert_array_equal(env.uav_positions, exp_pos)
        np.testing.assert_array_equal(env.uav_headings, exp_head)
        new = np.array(env.target_positions)
        step = new - tpos
        # inactive targets are frozen; active ones stay or move to one of the 8 neighbours
        assert not step[~active].any()
        moved = step.any(axis=1)
        assert (np.abs(step).max(axis=1) <= 1).all()
        if cfg.target_speed == 0.0:
            assert not moved.any()
        if cfg.motion == "outward":
            d2_old = ((tpos - starts) ** 2).sum(axis=1)
            d2_new = ((new - starts) ** 2).sum(axis=1)
            assert (d2_new >= d2_old).all()
        off = ((new < 0) | (new >= g)).any(axis=1)
        # off the map <=> escaped; found stays found, inactive stays inactive
        assert not (off & env.target_active).any()
        assert (env.target_found >= found).all()
        assert not (env.target_active & ~active).any()
        newly_inactive = active & ~env.target_active
        assert (off[newly_inactive] | env.target_found[newly_inactive]).all()
        # a find is a true detection: the target sits in some UAV's footprint
        seen = {tuple(p) for p in (env.uav_positions[:, None] + footprint[None]).reshape(-1, 2).tolist()}
        for j in np.flatnonzero(env.target_found & ~found):
            assert tuple(new[j].tolist()) in seen
    np.testing.assert_array_equal(env.trajectories.shape, (t + 1, cfg.n_uavs, 2))
    assert {tuple(d) for d in DIRECTIONS.tolist()} >= {
        tuple(d) for d in np.diff(env.trajectories, axis=0).reshape(-1, 2).tolist()
    }


def _episode(env: UAVSearchEnv, seed: int, actions: list[int]) -> list:
    obs, _ = env.reset(seed=seed)
    record = [(obs, np.array(env.beliefs))]
    t = 0
    while env.agents:
        out = env.step(_actions(env, actions, t))
        t += 1
        record.append((*out, np.array(env.beliefs), np.array(env.target_positions)))
    return record


def _assert_same(a, b) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            _assert_same(a[key], b[key])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_same(x, y)
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b)
    else:
        assert a == b


@settings(max_examples=60, deadline=None)
@given(cfg=configs(), seed=seeds, actions=action_lists)
def test_same_seed_same_actions_same_episode(cfg, seed, actions):
    first = _episode(UAVSearchEnv(cfg), seed, actions)
    _assert_same(first, _episode(UAVSearchEnv(cfg), seed, actions))  # a second env
    env = UAVSearchEnv(cfg)
    _episode(env, seed + 1, actions)  # re-seeding after another episode repeats the first one exactly
    _assert_same(first, _episode(env, seed, actions))
