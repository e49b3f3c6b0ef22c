"""The observation options: the critic's agent-specific ``obs["state"]`` and the paper's local observation.

``SearchConfig.critic_state`` appends, to every UAV's ``obs["state"]``, its one-hot (``"agent_id"``) or its
one-hot and its own ``obs["local"]`` (``"agent_local"``), while ``env.state()`` stays the global state and
:meth:`StateLayout.decode` reads the global part of either.  ``SearchConfig.local_obs="paper"`` gives the
actor its pose and every target's belief map, nothing else.  Both views (the PettingZoo env, the batched
VecEnv), the deploy side (:class:`SearchMission`, the exported actor's metadata) and evaluation honour them.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from sb3_mprs import MPRSPPO, evaluate, make_vec_env
from sb3_mprs.deploy import SearchMission, export_actor, load_actor
from sb3_mprs.envs import SCENARIOS, SearchConfig, SearchEngine, parallel_env
from sb3_mprs.envs.state import LocalLayout, StateLayout

th.set_num_threads(1)

TINY = dict(n_steps=16, batch_size=64, n_epochs=1)


def _random_episode(env, seed):
    """Yield the observations of one episode under random actions (the reset's first)."""
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    yield obs
    while env.agents:
        obs, *_ = env.step({a: int(rng.integers(5)) for a in env.agents})
        yield obs


# ----------------------------------------------------------------------------------- config
@pytest.mark.parametrize(("field", "value"), [("critic_state", "agent"), ("local_obs", "full"), ("local_obs", 1)])
def test_config_rejects_unknown_options_naming_the_field(field, value):
    with pytest.raises(ValueError, match=rf"SearchConfig\.{field} must be one of .* got {value!r}"):
        SearchConfig(**{field: value})


def test_defaults_are_the_agent_specific_critic_state_and_the_rich_observation():
    """The default critic input is "agent_local" (chosen by measurement, docs/results/calibrated/probes.md);
    the "global" option feeds the plain global state."""
    cfg = SearchConfig()
    assert (cfg.critic_state, cfg.local_obs) == ("agent_local", "rich")
    env = parallel_env("4v6")
    local = env.observation_space("uav_0")["local"].shape[0]
    assert env.observation_space("uav_0")["state"].shape == (env.state_space.shape[0] + 4 + local,)
    plain = parallel_env("4v6", critic_state="global")
    assert plain.observation_space("uav_0")["state"] == plain.state_space == env.state_space


# ----------------------------------------------------------------------------- critic state
@pytest.mark.parametrize("critic_state", ["agent_id", "agent_local"])
@pytest.mark.parametrize("local_obs", ["rich", "paper"])
def test_two_uavs_of_one_world_share_the_global_part_and_differ_in_the_agent_part(critic_state, local_obs):
    env = parallel_env("4v6", critic_state=critic_state, local_obs=local_obs, max_steps=25)
    layout, n = env.state_layout, env.config.n_uavs
    local_size = env.observation_space("uav_0")["local"].shape[0]
    suffix = n + (local_size if critic_state == "agent_local" else 0)
    assert env.observation_space("uav_0")["state"].shape == (layout.size + suffix,) == (layout.critic_size,)
    assert env.state_space.shape == (layout.size,)
    for obs in _random_episode(env, seed=2):
        states = np.stack([obs[a]["state"] for a in env.possible_agents])
        glob, agent = layout.split(states)
        np.testing.assert_array_equal(glob, np.broadcast_to(env.state(), glob.shape))  # the same global part
        np.testing.assert_array_equal(agent[:, :n], np.eye(n, dtype=np.float32))  # each its own one-hot
        assert len({row.tobytes() for row in agent}) == n  # ...so the critic inputs differ
        if critic_state == "agent_local":
            np.testing.assert_array_equal(agent[:, n:], np.stack([obs[a]["local"] for a in env.possible_agents]))


def test_decode_reads_the_global_part_of_critic_states_and_rejects_other_lengths():
    env = parallel_env("2v3", critic_state="agent_local", max_steps=10)
    layout = env.state_layout
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step({a: 1 for a in env.agents})
    critic = np.stack([obs[a]["state"] for a in env.possible_agents])
    plain = np.stack([env.state()] * 2)
    for field, a, b in zip(
        ("uav_positions", "uav_headings", "time_fraction", "found", "beliefs"),
        vars(layout.decode(critic)).values(),
        vars(layout.decode(plain)).values(),
        strict=True,
    ):
        np.testing.assert_array_equal(a, b, err_msg=field)
    with pytest.raises(ValueError, match=rf"length {layout.size} \(global\) or {layout.critic_size}"):
        layout.decode(critic[:, :-1])
    with pytest.raises(ValueError, match="local_size must be > 0 exactly when critic_state='agent_local'"):
        StateLayout(2, 3, 15, "agent_local", 0)
    with pytest.raises(ValueError, match="StateLayout.critic_state must be one of"):
        StateLayout(2, 3, 15, "team")


def test_engine_slot_observations_match_the_env_and_the_layout():
    """The batched engine's slot rows are the layout's ``critic_states`` of its global states (every copy)."""
    cfg = SCENARIOS["2v3"].replace(critic_state="agent_local", local_obs="paper")
    engine = SearchEngine(cfg, 3)
    engine.seed(range(3), [4, 5, 6])
    engine.reset()
    rng = np.random.default_rng(0)
    for _ in range(5):
        engine.step(rng.integers(0, 5, size=(3, 2)))
        local, state = engine.slot_observations()
        expected = engine.state_layout.critic_states(engine.states(), engine.local_observations())
        np.testing.assert_array_equal(state, expected.reshape(6, -1))
        np.testing.assert_array_equal(local, engine.local_observations().reshape(6, -1))
        rows, rows_state = engine.slot_observations(np.array([2]))
        np.testing.assert_array_equal(rows_state, state[4:])
        np.testing.assert_array_equal(rows, local[4:])


# ------------------------------------------------------------------------------ paper local
def test_paper_local_observation_is_pose_and_every_target_map():
    """``o_i = (q_i, psi_i, {G_j, P_j})``: own xy / (G-1), heading one-hot, every target's belief map."""
    env = parallel_env("4v6", local_obs="paper", grid_size=7, eta_exist=0.05, max_steps=40)
    cfg, layout = env.config, env.local_layout
    g, nt = cfg.grid_size, cfg.n_targets
    assert layout.size == 2 + 8 + nt * g * g == env.observation_space("uav_0")["local"].shape[0]
    assert list(layout.blocks) == ["position", "heading", "beliefs"]
    found_some = False
    for obs in _random_episode(env, seed=3):
        for i, agent in enumerate(env.possible_agents):
            local = obs[agent]["local"]
            xy = (env.uav_positions[i] / (g - 1)).astype(np.float32)
            np.testing.assert_array_equal(local[layout.blocks["position"]], xy)
            np.testing.assert_array_equal(local[layout.blocks["heading"]], np.eye(8)[env.uav_headings[i]])
            np.testing.assert_array_equal(local[layout.blocks["beliefs"]], env.beliefs.astype(np.float32).ravel())
        found_some |= bool(env.target_found.any())
    assert found_some  # found targets' maps (zero) were compared too


def test_paper_observation_has_no_agent_id_lookahead_or_teammates():
    """Two UAVs in the same pose see the same paper observation (no index, no teammates), not the same rich one."""
    rich, paper = (SCENARIOS["2v3"].replace(local_obs=k) for k in ("rich", "paper"))
    pos, head = np.array([[3, 4], [3, 4]]), np.array([2, 2])
    beliefs = np.random.default_rng(0).random((3, 15, 15)) / 225
    obs = {c.local_obs: LocalLayout.from_config(c).encode(pos, head, 0.5, 1.0, beliefs) for c in (rich, paper)}
    np.testing.assert_array_equal(obs["paper"][0], obs["paper"][1])
    assert not np.array_equal(obs["rich"][0], obs["rich"][1])  # the rich one carries the agent one-hot
    rich_blocks = LocalLayout.from_config(rich).blocks
    assert {"agent", "lookahead", "teammates", "time"} <= set(rich_blocks)
    assert rich_blocks["coverage"].stop == LocalLayout.from_config(rich).size
    with pytest.raises(ValueError, match="reads the 'rich' layout"):
        LocalLayout.from_config(paper).decode(obs["paper"])
    with pytest.raises(ValueError, match="n_targets must be > 0 exactly when kind='paper'"):
        LocalLayout(2, 15, True, "paper")


def test_paper_observation_ignores_share_positions():
    sizes = {s: parallel_env("4v6", local_obs="paper", share_positions=s).local_layout.size for s in (True, False)}
    assert sizes[True] == sizes[False] == 2 + 8 + 6 * 15 * 15


# ------------------------------------------------------------------------ training and deploy
@pytest.mark.parametrize("critic_state", ["global", "agent_id", "agent_local"])
def test_decentralised_execution_with_each_critic_state(critic_state):
    """The actor never reads ``"state"`` whatever its layout; the critic does read the agent part."""
    env = make_vec_env("2v3", n_envs=2, seed=0, grid_size=8, max_steps=30, critic_state=critic_state)
    model = MPRSPPO("MlpPolicy", env, seed=0, **TINY)
    obs_t, _ = model.policy.obs_to_tensor(env.reset())
    probs = model.policy.get_distribution(obs_t).distribution.probs
    scrambled = {"local": obs_t["local"], "state": th.rand_like(obs_t["state"]) * 5}
    assert th.equal(probs, model.policy.get_distribution(scrambled).distribution.probs)
    assert model.policy.vf_features_extractor.features_dim == env.observation_space["state"].shape[0]
    values = model.policy.predict_values(obs_t).ravel()
    if critic_state != "global":  # the two UAVs of a copy get their own values from one global state
        assert values[0] != values[1] and values[2] != values[3]
    else:
        assert values[0] == values[1] and values[2] == values[3]
    env.close()


@pytest.mark.parametrize(
    "options",
    [
        dict(critic_state="agent_local"),
        dict(local_obs="paper", critic_state="agent_id"),
    ],
)
def test_models_with_the_options_train_evaluate_and_fly_a_mission(options, tmp_path):
    world = dict(grid_size=6, max_steps=12, **options)
    model = MPRSPPO("MlpPolicy", make_vec_env("2v3", n_envs=2, seed=0, **world), seed=0, **TINY)
    model.learn(64)
    result = evaluate(model, "2v3", n_episodes=2, seed=0, **world)  # predict gets the critic-sized "state"
    assert len(result.episodes) == 2
    cfg = SCENARIOS["2v3"].replace(**world)
    mission = SearchMission(cfg, target_starts_m=[[500, 500]] * 3, uav_starts_m=[[1500, 500], [500, 2500]])
    obs = mission.observation()
    assert obs["state"].shape == (2, StateLayout.from_config(cfg).critic_size)
    assert len(mission.step(model)) == 2
    path = export_actor(model, tmp_path / "actor.pt", config=cfg)  # the file records the layout
    actor = load_actor(path)
    assert actor.config is not None and actor.config.local_obs == cfg.local_obs
    assert actor.obs_size == LocalLayout.from_config(actor.config).size
    np.testing.assert_array_equal(actor.predict(obs["local"])[0], model.predict(obs, deterministic=True)[0])
    other = cfg.replace(local_obs="rich" if cfg.local_obs == "paper" else "paper")
    with pytest.raises(ValueError, match="local_obs="):
        export_actor(model, tmp_path / "other.pt", config=other)
