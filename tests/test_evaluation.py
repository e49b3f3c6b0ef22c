"""evaluate(): metrics on a scripted episode worked out by hand, CIs, decentralised execution, baselines."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_mprs.baselines import GreedyBeliefPolicy, RandomPolicy, ScanlinePolicy
from sb3_mprs.envs import hard_world, make_config
from sb3_mprs.evaluation import bootstrap_ci, evaluate, objective

# one UAV, one still target, a near-perfect sensor, 4 x 4 cells, 10 steps
SCRIPTED = make_config("field", grid_size=4, target_speed=0.0, p_max=0.999999, p_fa=1e-6, max_steps=10)


def always_straight(local: np.ndarray) -> np.ndarray:
    return np.zeros(len(local), dtype=np.int64)


def test_objective_by_hand():
    # finds at steps 3 and 10 of a 10-step horizon, one target never found (counted at T = 10):
    # 2 - (3 + 10 + 10) / 10 = -0.3
    assert objective([3, 10, -1], 10) == pytest.approx(-0.3)
    assert objective([-1], 10) == pytest.approx(-1.0)


def test_scripted_episode_metrics_by_hand():
    """Seeds 0, 1, 2 with the action "straight" every step.

    Seed 2: the UAV starts at (0, 1) heading north-west (3), the target at (3, 1).  Straight
    would leave the map, so the boundary rule turns it: it follows the edge (0,2) (0,3) (1,3)
    (2,3) (3,3) (3,2) and reaches (3,1) at step 7.  The prior there is 1 (a still target): reward
    20 * 1 + 50 = 70, found, terminated at step 7; objective 1 - 7/10 = 0.3.
    Seeds 0 and 1: the edge walk never reaches the target within 10 steps: return 0, truncated at
    10, objective 0 - 10/10 = -1, no first-detection step.
    """
    res = evaluate(always_straight, SCRIPTED, n_episodes=3, seed=0)
    rows = {r["seed"]: r for r in res.episodes}
    assert rows[2]["detection_rate"] == 1.0 and rows[2]["global_return"] == pytest.approx(70.0)
    assert rows[2]["episode_length"] == 7 and rows[2]["first_detection_step"] == 7.0
    assert rows[2]["objective"] == pytest.approx(0.3) and rows[2]["false_confirmations"] == 0
    for s in (0, 1):
        assert rows[s]["detection_rate"] == 0.0 and rows[s]["global_return"] == 0.0
        assert rows[s]["episode_length"] == 10 and rows[s]["first_detection_step"] is None
        assert rows[s]["objective"] == pytest.approx(-1.0)
    summary = res.summary
    assert summary["detection_rate"]["mean"] == pytest.approx(1 / 3)
    assert summary["global_return"]["mean"] == pytest.approx(70 / 3)
    assert summary["episode_length"]["mean"] == pytest.approx(9.0)
    assert summary["objective"]["mean"] == pytest.approx((-1 - 1 + 0.3) / 3)
    assert summary["first_detection_step"] == {"mean": 7.0, "ci_low": 7.0, "ci_high": 7.0, "n": 1}
    for s in summary.values():
        assert s["ci_low"] <= s["mean"] <= s["ci_high"]


def test_bootstrap_ci_brackets_the_mean_and_never_nan():
    values = np.random.default_rng(0).normal(10.0, 2.0, size=200)
    low, high = bootstrap_ci(values)
    assert low < values.mean() < high and high - low < 1.0  # ~ 2 * 1.96 * 2 / sqrt(200) = 0.55
    assert bootstrap_ci(np.full(5, 3.0)) == (3.0, 3.0)
    with pytest.raises(ValueError, match="at least one value"):
        bootstrap_ci(np.array([]))


def test_bad_arguments_rejected():
    with pytest.raises(ValueError, match=r"n_episodes must be an int in \[1, 2147483647\], got 0"):
        evaluate(always_straight, "2v3", n_episodes=0)
    with pytest.raises(TypeError, match="n_episodes"):
        evaluate(always_straight, "2v3", n_episodes=True)
    with pytest.raises(TypeError, match="n_episodes"):
        evaluate(always_straight, "2v3", n_episodes=2.0)
    with pytest.raises(ValueError, match=r"seed must be an int in \[0, 2147483647\], got -1"):
        evaluate(always_straight, "2v3", n_episodes=1, seed=-1)
    with pytest.raises(TypeError, match="deterministic must be a bool"):
        evaluate(always_straight, "2v3", n_episodes=1, deterministic="yes")
    with pytest.raises(TypeError, match="integer actions"):
        evaluate(lambda local: np.zeros(len(local)), "2v3", n_episodes=1)
    assert evaluate(always_straight, SCRIPTED, n_episodes=1, seed=np.int64(2)).episodes[0]["seed"] == 2
    with pytest.raises(TypeError, match="predict"):
        evaluate(object(), "2v3", n_episodes=1)
    with pytest.raises(ValueError, match="actions of shape"):
        evaluate(lambda local: np.zeros(7, dtype=int), "2v3", n_episodes=1)


def test_model_acts_on_local_observation_only():
    """evaluate() zeroes the "state"; a centralised-critic model's actions are the same as with the true state."""
    import torch as th

    from sb3_mprs import MPRSPPO, make_vec_env
    from sb3_mprs.envs import parallel_env

    th.set_num_threads(1)
    model = MPRSPPO("MlpPolicy", make_vec_env("2v3", n_envs=1, seed=0), seed=0, n_steps=16, batch_size=32)
    env = parallel_env("2v3")
    obs, _ = env.reset(seed=3)
    local = np.stack([obs[a]["local"] for a in env.possible_agents])
    state = np.stack([obs[a]["state"] for a in env.possible_agents])
    with_state, _ = model.predict({"local": local, "state": state}, deterministic=True)
    without, _ = model.predict({"local": local, "state": np.zeros_like(state)}, deterministic=True)
    assert np.array_equal(with_state, without)
    res = evaluate(model, "2v3", n_episodes=2, seed=3)
    assert len(res.episodes) == 2 and np.isfinite(res.summary["global_return"]["mean"])


def test_greedy_beats_random_on_4v6_with_separate_cis():
    """100 seeded 4v6 episodes: the greedy belief planner's CI lies above the random team's."""
    random = evaluate(RandomPolicy("4v6", seed=0), "4v6", n_episodes=100, seed=0).summary
    greedy = evaluate(GreedyBeliefPolicy("4v6"), "4v6", n_episodes=100, seed=0).summary
    for metric in ("detection_rate", "global_return"):
        assert greedy[metric]["ci_low"] > random[metric]["ci_high"], metric


def test_scanline_runs_and_is_scored_like_the_others():
    """Scanline's rows are well formed (whether it beats random is a measured result, see the docs)."""
    res = evaluate(ScanlinePolicy("4v6"), "4v6", n_episodes=10, seed=0)
    assert all(0.0 <= r["detection_rate"] <= 1.0 for r in res.episodes)
    assert res.summary["episode_length"]["mean"] <= make_config("4v6").max_steps


# numbers of evaluate(GreedyBeliefPolicy("4v6"), "4v6", n_episodes=3, seed=10), computed with the
# evaluation loop as it was before the single episode loop of sb3_mprs.rollout replaced it, in the world
# that was then the default (now hard_world("4v6"))
GREEDY_4V6_SEEDS_10_12 = [
    {
        "seed": 10,
        "detection_rate": 0.5,
        "global_return": 205.44476679030518,
        "episode_length": 38,
        "first_detection_step": 3.6666666666666665,
        "false_confirmations": 0,
        "objective": -0.05500000000000016,
        "n_found": 3,
        "n_escaped": 3,
    },
    {
        "seed": 11,
        "detection_rate": 0.5,
        "global_return": 244.17543743732583,
        "episode_length": 73,
        "first_detection_step": 24.666666666666668,
        "false_confirmations": 0,
        "objective": -0.3700000000000001,
        "n_found": 3,
        "n_escaped": 3,
    },
    {
        "seed": 12,
        "detection_rate": 0.16666666666666666,
        "global_return": 136.24563648689846,
        "episode_length": 60,
        "first_detection_step": 3.0,
        "false_confirmations": 1,
        "objective": -4.015,
        "n_found": 1,
        "n_escaped": 5,
    },
]


def test_numbers_unchanged_by_the_single_episode_loop():
    """The same episodes and the same numbers as the evaluation loop before the refactor (heuristic, 3 seeds)."""
    hard = hard_world("4v6")
    res = evaluate(GreedyBeliefPolicy(hard), hard, n_episodes=3, seed=10)
    assert len(res.episodes) == 3
    for got, expected in zip(res.episodes, GREEDY_4V6_SEEDS_10_12, strict=True):
        assert got.keys() == expected.keys()
        for key, value in expected.items():
            assert got[key] == pytest.approx(value, rel=1e-12, abs=1e-12), (expected["seed"], key)
    assert res.summary["global_return"]["mean"] == pytest.approx(195.2886135715098, rel=1e-12)
    assert res.summary["detection_rate"]["ci_low"] == pytest.approx(1 / 6)
    assert res.summary["objective"]["ci_low"] == pytest.approx(-4.015)
