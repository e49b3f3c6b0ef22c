"""UAVSearchEnv's API: PettingZoo's own checks, state, episode end, rewards, metrics, views, invalid input."""

from __future__ import annotations

import contextlib
import warnings

import gymnasium
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test, state_test

from sb3_mprs.envs import SCENARIOS, UAVSearchEnv, belief, parallel_env, uav_search_v0
from sb3_mprs.envs.kinematics import step_uavs
from sb3_mprs.envs.state import StateLayout

SCENARIO_NAMES = sorted(SCENARIOS)
METRIC_KEYS = {
    "detection_rate",
    "global_return",
    "episode_length",
    "first_detection_steps",
    "false_confirmations",
    "n_found",
    "n_escaped",
}
# PettingZoo's api_test only knows Box/Discrete observations; these two are expected for a Dict space
DICT_OBS_WARNINGS = (
    "Observation is not a NumPy array",
    "Observation space for each agent probably should be",
)


@contextlib.contextmanager
def _only_dict_obs_warnings():
    """Fail on any warning but the expected Dict-observation ones."""
    with warnings.catch_warnings(record=True) as records:
        warnings.simplefilter("always")
        yield
    unexpected = [str(w.message) for w in records if not str(w.message).startswith(DICT_OBS_WARNINGS)]
    assert not unexpected, unexpected


def _random_actions(env, rng):
    return {a: int(rng.integers(5)) for a in env.agents}


def _run_episode(env, seed):
    """Yield (obs, rewards, terminations, truncations, infos) of one episode under random actions."""
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    while env.agents:
        yield env.step(_random_actions(env, rng))


# --------------------------------------------------------------------------- PettingZoo's checks
@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_parallel_api(name):
    with _only_dict_obs_warnings():
        parallel_api_test(parallel_env(name), num_cycles=250)  # > max_steps: episodes run to their end


@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_parallel_seed(name):
    parallel_seed_test(lambda: parallel_env(name))


@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_aec_api(name):
    with _only_dict_obs_warnings():
        api_test(uav_search_v0.env(name), num_cycles=250)


@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_aec_seed(name):
    seed_test(lambda: uav_search_v0.env(name), num_cycles=50)


@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_pettingzoo_state_test(name):
    with _only_dict_obs_warnings():
        state_test(uav_search_v0.env(name), uav_search_v0.parallel_env(name), num_cycles=20)


OPTIONS = [
    pytest.param({"critic_state": "global"}, id="global"),
    pytest.param({"critic_state": "agent_id"}, id="agent_id"),
    pytest.param({"critic_state": "agent_local"}, id="agent_local"),
    pytest.param({"local_obs": "paper"}, id="paper"),
    pytest.param({"local_obs": "paper", "critic_state": "agent_local"}, id="paper-agent_local"),
]


@pytest.mark.parametrize("options", OPTIONS)
def test_pettingzoo_checks_with_the_observation_options(options):
    """PettingZoo's API, seed and state checks hold for the agent-specific critic states and the paper's
    local observation: ``state()`` / ``state_space`` stay the plain global state."""
    with _only_dict_obs_warnings():
        parallel_api_test(parallel_env("2v3", max_steps=60, **options), num_cycles=150)
        state_test(uav_search_v0.env("2v3", **options), uav_search_v0.parallel_env("2v3", **options), num_cycles=20)
    parallel_seed_test(lambda: parallel_env("2v3", max_steps=60, **options))
    plain, env = parallel_env("2v3"), parallel_env("2v3", **options)
    assert env.state_space == plain.state_space
    obs, _ = env.reset(seed=3)
    plain_obs, _ = plain.reset(seed=3)
    np.testing.assert_array_equal(env.state(), plain.state())
    for agent in env.possible_agents:
        assert env.observation_space(agent).contains(obs[agent])
        np.testing.assert_array_equal(obs[agent]["state"][: plain.state_space.shape[0]], plain.state())


def test_entry_points():
    assert isinstance(uav_search_v0.parallel_env("2v3"), UAVSearchEnv)
    assert uav_search_v0.raw_env("2v3").unwrapped.config == SCENARIOS["2v3"]
    env = parallel_env("2v3", grid_size=9, motion="uniform")
    assert env.config == SCENARIOS["2v3"].replace(grid_size=9, motion="uniform")
    assert UAVSearchEnv().config == SCENARIOS["4v6"]  # default scenario
    assert env.metadata["name"] == "uav_search_v0"


@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_agents_and_spaces(name):
    env = parallel_env(name)
    n = SCENARIOS[name].n_uavs
    assert env.possible_agents == [f"uav_{i}" for i in range(n)]
    obs, infos = env.reset(seed=0)
    assert env.agents == env.possible_agents and set(obs) == set(infos) == set(env.agents)
    for agent in env.agents:
        assert env.action_space(agent) == gymnasium.spaces.Discrete(5)
        assert env.observation_space(agent) is env.observation_space(agent)
        assert set(env.observation_space(agent).spaces) == {"local", "state"}
        # obs["state"]: the global state (state_space), then the default critic input's agent-specific part
        space, size = env.observation_space(agent)["state"], env.state_space.shape[0]
        assert space.shape == (StateLayout.from_config(env.config).critic_size,) and space.shape[0] > size
        np.testing.assert_array_equal(space.low[:size], env.state_space.low)
        np.testing.assert_array_equal(space.high[:size], env.state_space.high)


# ------------------------------------------------------------------------------------- state
@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_state_matches_space_and_every_observation(name):
    env = parallel_env(name)
    cfg = env.config
    g, nt = cfg.grid_size, cfg.n_targets
    # [ xy (2N) | heading one-hot (8N) | step / max_steps | found (n_t) | beliefs (n_t G G) ]
    assert env.state_space.shape == (cfg.n_uavs * 10 + 1 + nt + nt * g * g,)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(1)
    while True:
        state = env.state()
        assert state.dtype == np.float32 and state.shape == env.state_space.shape
        assert env.state_space.contains(state)
        np.testing.assert_array_equal(state[-nt * g * g :], env.beliefs.astype(np.float32).ravel())
        assert state[10 * cfg.n_uavs] == np.float32(env.num_steps / cfg.max_steps)
        for agent in env.possible_agents:
            np.testing.assert_array_equal(obs[agent]["state"][: state.size], state)  # then the agent's part
            assert env.observation_space(agent).contains(obs[agent])
            # "local" ends with the coverage map C = sum_j b_j
            np.testing.assert_allclose(obs[agent]["local"][-g * g :], env.coverage.ravel(), rtol=1e-6, atol=1e-7)
        if not env.agents:
            break
        obs, *_ = env.step(_random_actions(env, rng))


def test_local_observation_layout():
    """Documented order: own xy, own heading one-hot, own index one-hot, step / max_steps, fraction of
    targets not yet found, per-action lookahead (2 x 5), teammates' xy (if shared), coverage map."""
    env = parallel_env("4v6", share_positions=True, eta_exist=0.05, grid_size=6)
    cfg = env.config
    g, n = cfg.grid_size, cfg.n_uavs
    obs, _ = env.reset(seed=5)
    rng = np.random.default_rng(5)
    for _ in range(6):
        obs, *_ = env.step(_random_actions(env, rng))
        pos = env.uav_positions / (g - 1)
        cov = env.coverage
        for i, agent in enumerate(env.possible_agents):
            local = obs[agent]["local"]
            np.testing.assert_allclose(local[:2], pos[i], rtol=1e-6)
            assert local[2:10].tolist() == np.eye(8)[env.uav_headings[i]].tolist()
            assert local[10 : 10 + n].tolist() == np.eye(n)[i].tolist()
            col = 10 + n
            assert local[col] == np.float32(env.num_steps / cfg.max_steps)
            assert local[col + 1] == np.float32(1.0 - env.target_found.sum() / cfg.n_targets)
            # lookahead: coverage of the cell each action leads to (boundary rule applied)
            for a in range(5):
                nxt, _ = step_uavs(env.uav_positions[i : i + 1], env.uav_headings[i : i + 1], np.array([a]), g)
                assert local[col + 2 + a] == pytest.approx(cov[tuple(nxt[0])], rel=1e-5, abs=1e-7)
            tail = local[-(g * g + 2 * (n - 1)) :]
            np.testing.assert_allclose(tail[: 2 * (n - 1)], np.delete(pos, i, axis=0).ravel(), rtol=1e-6)
            np.testing.assert_allclose(tail[2 * (n - 1) :], cov.ravel(), rtol=1e-6, atol=1e-7)
            decoded = env.local_layout.decode(local)
            assert decoded.agent_index[0] == i and tuple(decoded.position[0]) == tuple(env.uav_positions[i])
        if not env.agents:
            break
    alone = parallel_env("4v6", share_positions=False, grid_size=6)
    size = env.observation_space("uav_0")["local"].shape[0]
    assert alone.observation_space("uav_0")["local"].shape == (size - 2 * (n - 1),)


# ---------------------------------------------------------------------------------- episode end
@pytest.mark.parametrize(
    "overrides",
    [
        {},  # 4v6 defaults: targets escape, some are found
        {"grid_size": 15, "target_speed": 0.0, "max_steps": 4, "n_uavs": 1},  # mostly truncated
        {"grid_size": 3, "target_speed": 60.0, "motion": "uniform", "max_steps": 30},  # escape fast
        {"grid_size": 5, "sensor_lambda": 2.0, "eta_exist": 0.05, "max_steps": 30},  # mostly found
    ],
)
def test_terminated_and_truncated_are_kept_apart(overrides):
    env = parallel_env("4v6", **overrides)
    outcomes = set()
    for seed in range(12):
        for _, _, term, trunc, _ in _run_episode(env, seed):
            assert len(set(term.values())) == 1 and len(set(trunc.values())) == 1  # the same for every UAV
            terminated, truncated = term["uav_0"], trunc["uav_0"]
            assert not (terminated and truncated)
            assert terminated == (not env.target_active.any())  # every target found or escaped
            assert truncated == (not terminated and env.num_steps == env.config.max_steps)
            assert env.num_steps <= env.config.max_steps
            assert (env.agents == []) == (terminated or truncated)
            if terminated or truncated:
                outcomes.add("terminated" if terminated else "truncated")
    if overrides.get("max_steps") == 4:
        assert "truncated" in outcomes
    if overrides.get("grid_size") in (3, 5):
        assert "terminated" in outcomes


def test_termination_on_the_last_step_is_not_truncation():
    # 3 x 3, one target that moves every step (uniform): from a corner it escapes at step 1 w.p. 5/8.
    # With max_steps = 1 both limits meet at step 1; the episode must be terminated, not truncated.
    env = parallel_env("field", grid_size=3, target_speed=15.0, motion="uniform", max_steps=1)
    seen = False
    for seed in range(60):
        env.reset(seed=seed)
        _, _, term, trunc, _ = env.step({"uav_0": 0})
        assert term["uav_0"] != trunc["uav_0"]
        if not env.target_active.any():
            assert term["uav_0"] and not trunc["uav_0"]
            seen = True
    assert seen


def test_step_after_the_end_raises():
    env = parallel_env("field", max_steps=1)
    env.reset(seed=0)
    env.step({"uav_0": 0})
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"uav_0": 0})


# --------------------------------------------------------------------------- rewards and metrics
@pytest.mark.parametrize(
    "overrides", [{}, {"grid_size": 6, "sensor_lambda": 1.0, "eta_exist": 0.1}, {"motion": "uniform"}]
)
def test_rewards_follow_the_spec_and_sum_to_global_return(overrides):
    """reward_i = 20 * C_pred(q_i) + 50 * (targets UAV i found); C_pred from the *predicted* belief."""
    env = parallel_env("4v6", **overrides)
    cfg = env.config
    total_finds = 0
    for seed in range(8):
        env.reset(seed=seed)
        weights = belief.motion_weights(np.array(env.target_starts), cfg.grid_size, cfg.outward_bias)
        rng = np.random.default_rng(seed)
        episode_sum = 0.0
        while env.agents:
            prior = belief.predict(np.array(env.beliefs), weights, cfg.move_prob)
            found_before = int(env.target_found.sum())
            obs, rewards, term, trunc, infos = env.step(_random_actions(env, rng))
            new_finds = int(env.target_found.sum()) - found_before
            total_finds += new_finds
            ux, uy = env.uav_positions[:, 0], env.uav_positions[:, 1]
            prior_part = cfg.prior_reward_scale * prior[:, ux, uy].sum(axis=0)
            find_part = np.array([rewards[a] for a in env.possible_agents]) - prior_part
            np.testing.assert_allclose(find_part / cfg.find_reward, np.rint(find_part / cfg.find_reward), atol=1e-9)
            assert np.rint(find_part / cfg.find_reward).sum() == new_finds and find_part.min() > -1e-9
            episode_sum += sum(rewards.values())
            if not env.agents:
                for agent in env.possible_agents:
                    assert set(infos[agent]) == {"search"}
                    assert set(infos[agent]["search"]) == METRIC_KEYS
                m = infos["uav_0"]["search"]
                assert m["global_return"] == pytest.approx(episode_sum, rel=1e-12, abs=1e-9)
                assert m["episode_length"] == env.num_steps
                assert m["n_found"] == int(env.target_found.sum())
                assert m["detection_rate"] == m["n_found"] / cfg.n_targets
                assert m["n_escaped"] == int((~env.target_active & ~env.target_found).sum())
                assert (m["n_found"] + m["n_escaped"] == cfg.n_targets) == term["uav_0"]
                steps = m["first_detection_steps"]
                assert len(steps) == cfg.n_targets
                assert sum(s != -1 for s in steps) == m["n_found"]
                assert all(s == -1 or 1 <= s <= m["episode_length"] for s in steps)
                assert m["false_confirmations"] >= 0
                assert m == env.episode_metrics()
            else:
                assert all(info == {} for info in infos.values())
    assert total_finds > 0  # the +50 path was exercised


def test_shared_reward_gives_every_uav_the_team_sum():
    own = parallel_env("4v6", grid_size=8, eta_exist=0.2)
    shared = parallel_env("4v6", grid_size=8, eta_exist=0.2, shared_reward=True)
    for seed in range(4):
        team_total = 0.0
        # same seed, same actions: the two worlds evolve identically, only the reward split differs
        for (_, r_own, *_), (_, r_shared, *_) in zip(_run_episode(own, seed), _run_episode(shared, seed), strict=True):
            team = sum(r_own.values())
            for agent in shared.possible_agents:
                assert r_shared[agent] == pytest.approx(team, rel=1e-12, abs=1e-12)
            team_total += r_shared["uav_0"]
        # global_return stays the sum of base rewards (not n_uavs times it)
        assert shared.episode_metrics()["global_return"] == pytest.approx(team_total)
        assert own.episode_metrics() == shared.episode_metrics()


# ----------------------------------------------------------------------------------- beliefs
@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_true_cell_of_every_active_target_has_positive_belief(name):
    env = parallel_env(name)
    for seed in range(3):
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        while True:
            for j in np.flatnonzero(env.target_active):
                assert env.beliefs[j][tuple(env.target_positions[j])] > 0
            for j in np.flatnonzero(env.target_found):
                assert not env.beliefs[j].any()
            if not env.agents:
                break
            env.step(_random_actions(env, rng))


def test_reset_puts_all_belief_on_the_known_start():
    env = parallel_env("6v9")
    env.reset(seed=3)
    for j, start in enumerate(env.target_starts):
        assert env.beliefs[j][tuple(start)] == 1.0 and env.beliefs[j].sum() == 1.0
    np.testing.assert_array_equal(env.target_positions, env.target_starts)
    assert env.target_active.all() and not env.target_found.any() and env.num_steps == 0


# ---------------------------------------------------------------------------------- read-only
VIEWS = [
    "beliefs",
    "target_positions",
    "target_active",
    "target_found",
    "target_starts",
    "uav_positions",
    "uav_headings",
]


@pytest.mark.parametrize("view", VIEWS)
def test_views_are_read_only(view):
    env = parallel_env("2v3")
    env.reset(seed=0)
    array = getattr(env, view)
    saved = np.array(array)
    with pytest.raises(ValueError, match="read-only"):
        array[...] = 0
    with pytest.raises(ValueError, match="read-only"):
        array.flat[0] = 1
    np.testing.assert_array_equal(getattr(env, view), saved)


# ----------------------------------------------------------------------------- invalid input
@pytest.mark.parametrize("bad", [5, -1, 100, np.int64(7), "two"])
def test_invalid_action_raises_value_error_and_changes_nothing(bad):
    env = parallel_env("2v3")
    env.reset(seed=0)
    state = env.state()
    with pytest.raises(ValueError):
        env.step({"uav_0": bad, "uav_1": 0})
    assert env.num_steps == 0
    np.testing.assert_array_equal(env.state(), state)


@pytest.mark.parametrize("bad", [1.5, 0.7, np.float64(3.9)])
def test_non_integral_action_raises_value_error(bad):
    env = parallel_env("2v3")
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step({"uav_0": bad, "uav_1": 0})


def test_unknown_agent_action_raises_value_error():
    env = parallel_env("2v3")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="uav_9"):
        env.step({"uav_0": 0, "uav_1": 0, "uav_9": 1})


def test_missing_action_raises_key_error():
    env = parallel_env("2v3")
    env.reset(seed=0)
    with pytest.raises(KeyError, match="uav_1"):
        env.step({"uav_0": 0})


def test_invalid_render_mode():
    with pytest.raises(ValueError, match="render_mode"):
        parallel_env("2v3", render_mode="ascii")


def test_unknown_scenario_and_override():
    with pytest.raises(ValueError, match="scenario"):
        parallel_env("3v3")
    with pytest.raises(TypeError, match="grid"):
        parallel_env("2v3", grid=5)


def test_pettingzoo_registry():
    import pettingzoo

    import sb3_mprs  # noqa: F401  (registers on import)

    par = pettingzoo.make("parallel", "sb3_mprs/UAVSearch-v0", scenario_or_config="2v3", eta_exist=0.5)
    assert isinstance(par, UAVSearchEnv) and par.config.n_uavs == 2 and par.config.eta_exist == 0.5
    aec = pettingzoo.make("aec", "sb3_mprs/UAVSearch-v0", max_cycles=7)
    aec.reset(seed=0)
    assert aec.unwrapped.config.max_steps == 7  # max_cycles became max_steps
    steps = 0
    for _agent in aec.agent_iter():
        _, _, term, trunc, _ = aec.last()
        aec.step(None if term or trunc else 0)
        steps += 1
    assert steps <= 7 * 4 + 4


def test_reset_checks_its_seed_and_options():
    """issue 28: a NumPy int seed was refused with gymnasium.error.Error, seed=-1 raised gymnasium.error.Error;
    options must be a dict (any key is taken: PettingZoo's API tests pass one the env does not read)."""
    env = parallel_env("2v3", grid_size=6, max_steps=20)
    plain, _ = env.reset(seed=3)
    numpy_seeded, _ = env.reset(seed=np.int64(3))  # as make_vec_env takes it
    for agent in env.possible_agents:
        np.testing.assert_array_equal(plain[agent]["local"], numpy_seeded[agent]["local"])
    env.reset(seed=2**32 - 1)
    for bad in (-1, 2**32):
        with pytest.raises(ValueError, match=rf"seed must be None or an int in \[0, 4294967295\], got {bad}"):
            env.reset(seed=bad)
    for bad in (1.5, "3", True):
        with pytest.raises(TypeError, match=r"seed must be None or an int in \[0, 4294967295\]"):
            env.reset(seed=bad)
    # options are taken and not read: PettingZoo's API tests pass options={"options": 1} and expect that
    assert sorted(env.reset(seed=0, options={"options": 1})[0]) == ["uav_0", "uav_1"]
    with pytest.raises(TypeError, match=r"UAVSearchEnv.reset: options must be None or a dict, got \[1\] \(list\)"):
        env.reset(options=[1])
    assert sorted(env.reset(seed=0, options={})[0]) == ["uav_0", "uav_1"]
    assert sorted(env.reset(options=None)[0]) == ["uav_0", "uav_1"]
    aec = uav_search_v0.env("2v3", grid_size=6, max_steps=20)  # the AEC env resets the parallel one
    with pytest.raises(ValueError, match=r"seed must be None or an int"):
        aec.reset(seed=-1)
    with pytest.raises(TypeError, match=r"options must be None or a dict"):
        aec.reset(seed=np.int64(3), options="x")
    aec.reset(seed=np.int64(3))
