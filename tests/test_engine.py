"""The batched engine: bit-identical to a plain per-copy world, for any batch size and any subset of resets.

The reference below is the world written one copy at a time with the per-copy functions of
:mod:`sb3_mprs.envs.belief` and :mod:`sb3_mprs.envs.kinematics` (what ``UAVSearchEnv`` was before it
became the engine's view); the engine must match it exactly, float for float.
"""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils import seeding

from sb3_mprs.envs import SCENARIOS, SearchConfig, belief, make_config
from sb3_mprs.envs.engine import BeliefTracker, SearchEngine
from sb3_mprs.envs.kinematics import DIRECTIONS, step_uavs
from sb3_mprs.envs.state import LocalLayout, StateLayout

try:
    import numba  # noqa: F401

    PATHS = [False, True]  # the numpy path and the compiled kernels
except ImportError:  # numba is optional: the numpy path alone
    PATHS = [False]
ACCELERATE = pytest.mark.parametrize("accelerate", PATHS, ids=lambda a: "numba" if a else "numpy")

CUSTOM = SearchConfig(grid_size=6, n_uavs=3, n_targets=4, outward_bias=0.0, sensor_lambda=1.0, max_steps=25)
WIDE = SearchConfig(grid_size=8, n_uavs=9, n_targets=10, sensor_lambda=1.2, eta_exist=0.2, max_steps=20)


class ReferenceWorld:
    """One copy of the world, step by step, with the per-copy belief functions (the specification)."""

    def __init__(self, config: SearchConfig, seed: int) -> None:
        self.cfg = cfg = config
        self.rng = seeding.np_random(seed)[0]
        self.footprint, self.pd = belief.sensor_footprint(cfg.sensor_lambda, cfg.p_max, cfg.p_min)
        self.reset()

    def reset(self) -> None:
        cfg, rng, g = self.cfg, self.rng, self.cfg.grid_size
        self.starts = rng.integers(0, g, size=(cfg.n_targets, 2))
        self.targets = self.starts.copy()
        self.uavs = rng.integers(0, g, size=(cfg.n_uavs, 2))
        self.headings = rng.integers(0, 8, size=cfg.n_uavs)
        weights = belief.motion_weights(self.starts, g, cfg.outward_bias)
        self.cum = np.cumsum(weights, axis=1)
        self.matrix = belief.transition_matrix(weights, cfg.move_prob)
        self.beliefs = np.zeros((cfg.n_targets, g, g))
        self.beliefs[np.arange(cfg.n_targets), self.starts[:, 0], self.starts[:, 1]] = 1.0
        self.active = np.ones(cfg.n_targets, dtype=bool)
        self.found = np.zeros(cfg.n_targets, dtype=bool)
        self.t = 0

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, bool, bool]:
        cfg, rng, g = self.cfg, self.rng, self.cfg.grid_size
        self.uavs, self.headings = step_uavs(self.uavs, self.headings, actions, g)
        act = np.flatnonzero(self.active)
        if act.size and cfg.move_prob > 0.0:
            moving = act[rng.random(act.size) < cfg.move_prob]
            if moving.size:
                cum = self.cum[moving, :, self.targets[moving, 0], self.targets[moving, 1]]
                direction = np.minimum((rng.random((moving.size, 1)) > cum).sum(axis=1), 7)
                self.targets[moving] += DIRECTIONS[direction]
                off = ((self.targets[moving] < 0) | (self.targets[moving] >= g)).any(axis=1)
                self.active[moving[off]] = False
        prior = belief.predict_sparse(self.beliefs, self.matrix)
        rewards = cfg.prior_reward_scale * prior[:, self.uavs[:, 0], self.uavs[:, 1]].sum(axis=0)
        cells = (self.uavs[:, None] + self.footprint[None]).reshape(-1, 2)
        pd = np.tile(self.pd, cfg.n_uavs)
        owner = np.repeat(np.arange(cfg.n_uavs), len(self.footprint))
        inside = ((cells >= 0) & (cells < g)).all(axis=1)
        cells, pd, owner = cells[inside], pd[inside], owner[inside]
        lin = cells[:, 0] * g + cells[:, 1]
        present = self.active[:, None] & ((self.targets[:, 0] * g + self.targets[:, 1])[:, None] == lin[None])
        z = rng.random(present.shape) < np.where(present, pd[None], cfg.p_fa)
        posterior, post_at = belief.observe(prior, lin, z, pd, cfg.p_fa, ~self.found)
        true_conf = z & (post_at >= cfg.eta_exist) & ~self.found[:, None] & present
        self.t += 1
        for j in np.flatnonzero(true_conf.any(axis=1)):
            self.found[j], self.active[j] = True, False
            posterior[j] = 0.0
            rewards[owner[np.argmax(true_conf[j])]] += cfg.find_reward
        self.beliefs = posterior
        if cfg.shared_reward:
            rewards = np.full(cfg.n_uavs, rewards.sum())
        terminated = not self.active.any()
        return rewards, terminated, (not terminated) and self.t >= cfg.max_steps

    def observations(self) -> tuple[np.ndarray, np.ndarray]:
        cfg = self.cfg
        state = StateLayout.from_config(cfg).encode(
            self.uavs, self.headings, self.t / cfg.max_steps, self.found, self.beliefs
        )
        remaining = 1.0 - self.found.sum() / cfg.n_targets
        local = LocalLayout.from_config(cfg).encode(
            self.uavs, self.headings, self.t / cfg.max_steps, remaining, self.beliefs
        )
        return state, local


@pytest.mark.parametrize(
    ("config", "n_steps"),
    [
        (SCENARIOS["4v6"].replace(max_steps=30), 70),
        (SCENARIOS["6v9"].replace(max_steps=30, shared_reward=True), 50),
        (SCENARIOS["field"].replace(grid_size=3, max_steps=10), 60),
        (CUSTOM, 60),
        (WIDE, 40),
        (WIDE.replace(outward_bias=0.4, n_targets=6), 40),
        (SCENARIOS["4v6"].replace(outward_bias=1.0, eta_exist=0.5, max_steps=30), 70),
    ],
    ids=["4v6", "6v9-shared", "field-3x3", "custom", "9-uavs-overlapping", "mixed-bias-0.4", "4v6-hard"],
)
@ACCELERATE
def test_engine_matches_the_per_copy_reference_bit_for_bit(
    config: SearchConfig, n_steps: int, accelerate: bool
) -> None:
    n_copies = 3
    engine = SearchEngine(config, n_copies, accelerate=accelerate)
    engine.seed(range(n_copies), [20 + c for c in range(n_copies)])
    engine.reset()
    worlds = [ReferenceWorld(config, 20 + c) for c in range(n_copies)]
    rng = np.random.default_rng(0)
    n_ends = 0
    for _ in range(n_steps):
        states, locals_ = engine.states(), engine.local_observations()
        slot_local, slot_state = engine.slot_observations()
        np.testing.assert_array_equal(slot_local, locals_.reshape(slot_local.shape))
        # every slot's critic input: the copy's global state, then (the default "agent_local") its one-hot and local
        n, size = config.n_uavs, states.shape[1]
        np.testing.assert_array_equal(slot_state[:, :size], np.repeat(states, n, axis=0))
        layout = StateLayout.from_config(config)
        critic = layout.critic_states(states, locals_.reshape(n_copies, n, -1)).reshape(slot_state.shape)
        np.testing.assert_array_equal(slot_state, critic)
        if config.critic_state == "agent_local":
            np.testing.assert_array_equal(slot_state[:, size + n :], slot_local)
        for c, world in enumerate(worlds):
            state, local = world.observations()
            np.testing.assert_array_equal(states[c], state)
            np.testing.assert_array_equal(locals_[c], local)
            np.testing.assert_array_equal(engine.beliefs[c], world.beliefs)
        actions = rng.integers(0, 5, size=(n_copies, config.n_uavs))
        result = engine.step(actions)
        ended = []
        for c, world in enumerate(worlds):
            rewards, terminated, truncated = world.step(actions[c])
            np.testing.assert_array_equal(result.rewards[c], rewards)
            assert (bool(result.terminated[c]), bool(result.truncated[c])) == (terminated, truncated)
            if terminated or truncated:
                assert not engine.running[c]
                world.reset()
                ended.append(c)
        if ended:
            n_ends += len(ended)
            engine.reset(ended)
    assert n_ends >= n_copies


@ACCELERATE
def test_a_copy_does_not_depend_on_the_batch(accelerate: bool) -> None:
    """Copy c of a batch, reset on its own schedule, runs the episode a lone engine with its seed runs."""
    config = CUSTOM
    batch = SearchEngine(config, 5, accelerate=accelerate)
    batch.seed(range(5), range(5))
    batch.reset()
    lone = SearchEngine(config, 1, accelerate=False)
    lone.seed([0], [3])
    lone.reset()
    rng = np.random.default_rng(1)
    for _ in range(80):
        actions = rng.integers(0, 5, size=(5, config.n_uavs))
        result = batch.step(actions)
        alone = lone.step(actions[3:4])
        np.testing.assert_array_equal(result.rewards[3], alone.rewards[0])
        np.testing.assert_array_equal(batch.states(np.array([3])), lone.states())
        done = np.flatnonzero(result.terminated | result.truncated)
        if done.size:
            batch.reset(done)
        if alone.terminated[0] or alone.truncated[0]:
            assert 3 in done
            lone.reset()
        batch.reset([0])  # resetting another copy every step changes nothing for copy 3


def test_belief_tracker_matches_the_per_copy_filter() -> None:
    rng = np.random.default_rng(5)
    for trial in range(20):
        g = int(rng.integers(3, 12))
        config = make_config(
            "4v6", grid_size=g, n_targets=int(rng.integers(1, 9)), outward_bias=(1.0, 0.0, 0.4)[trial % 3]
        )
        n_b, n_t = 4, config.n_targets
        tracker = BeliefTracker(config, n_b)
        starts = rng.integers(0, g, size=(n_b, n_t, 2))
        tracker.reset(starts)
        refs = []
        for c in range(n_b):
            weights = belief.motion_weights(starts[c], g, config.outward_bias)
            refs.append([belief.transition_matrix(weights, config.move_prob), tracker.beliefs[c].copy()])
        for _ in range(6):
            tracker.predict()
            r = int(rng.integers(1, 7))
            cells_xy = rng.integers(-1, g + 1, size=(n_b, r, 2))
            cells_xy[:, -1] = cells_xy[:, 0]  # a cell read twice
            valid = ((cells_xy >= 0) & (cells_xy < g)).all(axis=2)
            z = rng.random((n_b, n_t, r)) < 0.3
            pd = rng.uniform(0.3, 0.95, size=r)
            safe = np.where(valid[..., None], cells_xy, 0)
            post_at = tracker.observe(tracker.cell_index(safe), valid, z & valid[:, None], pd)
            for c, ref in enumerate(refs):
                prior = belief.predict_sparse(ref[1], ref[0])
                lin = safe[c, valid[c], 0] * g + safe[c, valid[c], 1]
                posterior, ref_at = belief.observe(
                    prior, lin, z[c][:, valid[c]], pd[valid[c]], config.p_fa, ~tracker.found[c]
                )
                ref[1] = posterior
                np.testing.assert_array_equal(tracker.beliefs[c], posterior)
                np.testing.assert_array_equal(post_at[c][:, valid[c]], ref_at)


def test_batched_belief_functions_equal_the_per_copy_ones() -> None:
    rng = np.random.default_rng(2)
    for g in (3, 7, 15):
        starts = rng.integers(0, g, size=(5, 2))
        weights = belief.motion_weights(starts, g, "outward")
        b = rng.random((5, g, g)) ** 4 / g**2
        matrix = belief.transition_matrix(weights, 0.4)
        coefficients = belief.transition_coefficients(weights, 0.4)
        np.testing.assert_array_equal(
            belief.predict_batched(b[None], coefficients[None])[0], belief.predict_sparse(b, matrix)
        )
        cells = np.array([[0, 1, g * g - 1, 1], [2, 3, 4, 5]])
        valid = np.array([[True, True, True, True], [True, False, True, True]])
        z = rng.random((2, 5, 4)) < 0.5
        pd = np.array([0.9, 0.5, 0.3, 0.7])
        unfound = np.array([[True, False, True, True, True], [True] * 5])
        post, at = belief.observe_batched(np.stack([b, b]).reshape(2, 5, -1), cells, valid, z, pd, 0.05, unfound)
        for c in range(2):
            ref, ref_at = belief.observe(b, cells[c, valid[c]], z[c][:, valid[c]], pd[valid[c]], 0.05, unfound[c])
            np.testing.assert_array_equal(post[c].reshape(5, g, g), ref)
            np.testing.assert_array_equal(at[c][:, valid[c]], ref_at)


@ACCELERATE
def test_a_world_pickles_and_deep_copies(accelerate: bool) -> None:
    import copy
    import pickle

    engine = SearchEngine(CUSTOM, 2, accelerate=accelerate)
    engine.seed(range(2), range(2))
    engine.reset()
    engine.step(np.zeros((2, 3), dtype=np.int64))
    for clone in (copy.deepcopy(engine), pickle.loads(pickle.dumps(engine))):
        actions = np.ones((2, 3), dtype=np.int64)
        np.testing.assert_array_equal(clone.step(actions).rewards, copy.deepcopy(engine).step(actions).rewards)
        np.testing.assert_array_equal(clone.states(), SearchEngine.states(clone))


def test_engine_validates_and_reports_its_size() -> None:
    with pytest.raises(ValueError, match="n_copies"):
        SearchEngine("2v3", 0)
    with pytest.raises(TypeError, match="n_copies"):
        SearchEngine("2v3", 1.5)  # type: ignore[arg-type]
    # targets that (almost) never move and a threshold no posterior reaches: every episode runs 300 steps
    engine = SearchEngine(
        make_config("4v6", max_steps=300, target_speed=1e-9, eta_exist=1.0), 4, track_trajectories=True
    )
    with pytest.raises(RuntimeError, match="track_trajectories"):
        SearchEngine("4v6", 1).trajectories(0)
    engine.seed(range(4), range(4))
    engine.reset()
    for _ in range(280):  # past the first trail buffer (256 rows): it grows
        result = engine.step(np.zeros((4, 4), dtype=np.int64))
        done = np.flatnonzero(result.terminated | result.truncated)
        if done.size:
            engine.reset(done)
    assert engine.steps.tolist() == [280] * 4
    for c in range(4):
        trail = engine.trajectories(c)
        assert trail.shape == (engine.steps[c] + 1, 4, 2)
        np.testing.assert_array_equal(trail[-1], engine.uav_positions[c])
    kernel = 9 * 6 * 17 * 17 * 8  # move probabilities on the padded 17 x 17 grid, float64
    maps = 6 * 17 * 17 * 8
    # the numpy path keeps a scratch array the size of the move probabilities
    scratch = kernel if not engine.accelerated else 0
    assert kernel + maps + scratch < engine.nbytes_per_copy() < kernel + maps + scratch + 10_000


def test_accelerate_true_without_numba_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    real_import = builtins.__import__

    def no_kernels(name, *args, **kwargs):
        if name == "sb3_mprs.envs" and args and args[2] and "_kernels" in args[2]:
            raise ImportError("no numba")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_kernels)
    with pytest.raises(ImportError, match="numba"):
        SearchEngine("2v3", 1, accelerate=True)
    assert not SearchEngine("2v3", 1).accelerated  # accelerate=None falls back to numpy
    monkeypatch.setattr(builtins, "__import__", real_import)
    monkeypatch.setenv("SB3_MPRS_NUMBA", "0")
    assert not SearchEngine("2v3", 1).accelerated


def test_the_engine_module_still_serves_its_old_names() -> None:
    """``BeliefTracker`` and ``spaces`` moved to their own modules; ``sb3_mprs.envs.engine`` still hands them out."""
    from sb3_mprs.envs import engine, observations, tracker

    assert engine.BeliefTracker is tracker.BeliefTracker is BeliefTracker
    assert engine.spaces is observations.spaces
    world = SearchEngine("2v3", 2)
    assert world.encoder.tracker is world.tracker  # the encodings read the engine's own filter
