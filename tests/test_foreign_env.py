"""Any PettingZoo ParallelEnv through make_vec_env: the {"local", "state"} observation, padding, departures, errors."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo import ParallelEnv

pytest.importorskip("mpe2")
pytest.importorskip("supersuit")

from mpe2 import simple_adversary_v3, simple_spread_v4  # noqa: E402

from sb3_mprs.vec_env import make_vec_env  # noqa: E402
from sb3_mprs.vec_env.centralise import CentralisedObservations  # noqa: E402

SPREAD = functools.partial(simple_spread_v4.parallel_env, max_cycles=25)


class Departures(ParallelEnv):
    """Two agents; ``"b"`` terminates at step ``leave`` and ``"a"`` at step ``end``; reward 1 per agent-step.

    Observations are ``[step, agent index]``; ``actions`` is recorded as the env received it.
    """

    metadata = {"name": "departures_v0"}
    render_mode = None

    def __init__(self, leave: int = 2, end: int = 5, spaces_of: dict | None = None) -> None:
        self.possible_agents = ["a", "b"]
        self.leave, self.end = leave, end
        self._act = spaces_of or {a: spaces.Discrete(3) for a in self.possible_agents}
        self.received: list[dict] = []

    def observation_space(self, agent):
        return spaces.Box(-np.inf, np.inf, (2,), np.float32)

    def action_space(self, agent):
        return self._act[agent]

    def _obs(self):
        return {a: np.array([self.t, i], dtype=np.float32) for i, a in enumerate(self.agents)}

    def reset(self, seed=None, options=None):
        self.t = 0
        self.agents = list(self.possible_agents)
        return self._obs(), {a: {} for a in self.agents}

    def step(self, actions):
        self.received.append(dict(actions))
        self.t += 1
        rewards = {a: 1.0 for a in self.agents}
        terms = {a: (a == "b" and self.t >= self.leave) or self.t >= self.end for a in self.agents}
        truncs = dict.fromkeys(self.agents, False)
        obs = self._obs()
        self.agents = [a for a in self.agents if not terms[a]]
        return obs, rewards, terms, truncs, {a: {} for a in terms}


def test_observation_is_local_and_the_envs_state() -> None:
    venv = make_vec_env(SPREAD, n_envs=2, seed=3)
    assert venv.observation_space["local"].shape == (18,) and venv.observation_space["state"].shape == (54,)
    assert venv.num_envs == 6 and venv.n_agents == 3 and venv.state_size == 54 and venv.config is None
    reference = [SPREAD() for _ in range(2)]
    ref_obs = [env.reset(seed=3 + c)[0] for c, env in enumerate(reference)]
    obs = venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(5):
        for c, env in enumerate(reference):
            for i, agent in enumerate(env.possible_agents):
                np.testing.assert_allclose(obs["local"][3 * c + i], ref_obs[c][agent])
                np.testing.assert_allclose(obs["state"][3 * c + i], env.state())
        actions = rng.integers(5, size=6)
        obs, rewards, _, _ = venv.step(actions)
        steps = [
            env.step({a: int(actions[3 * c + i]) for i, a in enumerate(env.possible_agents)})
            for c, env in enumerate(reference)
        ]
        ref_obs = [s[0] for s in steps]
        np.testing.assert_allclose(rewards, [s[1][a] for s in steps for a in reference[0].possible_agents], rtol=1e-6)


def test_agent_id_appends_the_one_hot_to_the_state_only() -> None:
    venv = make_vec_env(SPREAD, n_envs=2, seed=0, agent_id=True)
    obs = venv.reset()
    assert obs["state"].shape == (6, 57) and obs["local"].shape == (6, 18) and venv.state_size == 54
    np.testing.assert_array_equal(obs["state"][:, 54:], np.tile(np.eye(3), (2, 1)))
    np.testing.assert_array_equal(obs["state"][0, :54], obs["state"][2, :54])


def test_different_spaces_are_padded_with_an_agent_indicator() -> None:
    env = CentralisedObservations(simple_adversary_v3.parallel_env(max_cycles=5))
    raw = simple_adversary_v3.parallel_env(max_cycles=5)
    obs, _ = env.reset(seed=1)
    raw_obs, _ = raw.reset(seed=1)
    assert env.observation_space("adversary_0")["local"].shape == (10 + 3,)
    adversary = obs["adversary_0"]["local"]
    np.testing.assert_allclose(adversary[:8], raw_obs["adversary_0"])
    np.testing.assert_array_equal(adversary[8:], [0, 0, 1, 0, 0])  # padding, then indicator of agent 0
    np.testing.assert_allclose(obs["agent_1"]["local"][:10], raw_obs["agent_1"])
    np.testing.assert_array_equal(obs["agent_1"]["local"][10:], [0, 0, 1])
    np.testing.assert_allclose(obs["agent_0"]["state"], raw.state())


def test_concat_state_and_missing_state() -> None:
    env = CentralisedObservations(Departures(leave=9, end=9), state="auto")
    assert env.state_source == "concat" and env.state_size == 4
    obs, _ = env.reset()
    np.testing.assert_array_equal(obs["a"]["state"], [0, 0, 0, 1])
    with pytest.raises(ValueError, match=r"state='env' reads env.state\(\), which Departures does not have"):
        CentralisedObservations(Departures(), state="env")
    with pytest.raises(ValueError, match=r"state must be one of"):
        make_vec_env(SPREAD, state="global")


def test_an_agent_that_leaves_early_is_an_error_naming_it_and_the_step() -> None:
    env = CentralisedObservations(Departures(leave=2, end=5))
    env.reset()
    env.step({"a": 0, "b": 0})
    with pytest.raises(
        ValueError, match=r"agent 'b' left the episode at step 2 while \['a'\] remain.*black_death=True"
    ):
        env.step({"a": 0, "b": 0})


def test_black_death_keeps_a_departed_agent_in_its_slot_until_the_end() -> None:
    inner = Departures(leave=2, end=4)
    env = CentralisedObservations(inner, black_death=True)
    env.reset()
    dones = []
    for t in range(1, 5):
        obs, rewards, terms, truncs, _ = env.step({"a": 1, "b": 2})
        dones.append((terms["a"] or truncs["a"], terms["b"] or truncs["b"]))
        if t >= 3:  # "b" left at step 2: zero observation and reward, its action not passed on
            np.testing.assert_array_equal(obs["b"]["local"], [0, 0])
            assert rewards["b"] == 0.0 and "b" not in inner.received[-1]
    assert dones == [(False, False), (False, False), (False, False), (True, True)]
    assert terms == {"a": True, "b": True} and env.agents == []
    venv = make_vec_env(lambda: Departures(leave=2, end=4), n_envs=2, seed=0, black_death=True)
    venv.reset()
    for _ in range(3):
        assert not venv.step(np.zeros(4, dtype=np.int64))[2].any()
    _, _, done, infos = venv.step(np.zeros(4, dtype=np.int64))
    assert done.all() and infos[0]["episode"]["r"] == 4 + 2 and infos[0]["episode"]["l"] == 4


def test_discrete_actions_of_different_sizes_are_padded() -> None:
    inner = Departures(leave=9, end=9, spaces_of={"a": spaces.Discrete(3), "b": spaces.Discrete(5)})
    env = CentralisedObservations(inner)
    assert env.action_space("a") == spaces.Discrete(5)
    env.reset()
    env.step({"a": 4, "b": 4})
    assert inner.received[-1] == {"a": 0, "b": 4}  # an action "a" does not have is its action 0


def test_action_spaces_of_two_kinds_are_refused_naming_the_agent() -> None:
    mixed = {"a": spaces.Discrete(3), "b": spaces.Box(-1, 1, (2,), np.float32)}
    with pytest.raises(TypeError, match=r"agent 'b' acts in Box.*Discrete"):
        CentralisedObservations(Departures(spaces_of=mixed))


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"max_steps": 10}, TypeError, r"\['max_steps'\] are SearchConfig fields"),
        ({"render_mode": "rgb_array"}, TypeError, r"render_mode='rgb_array' goes into the callable"),
        ({"backend": "batched"}, ValueError, r"backend must be 'supersuit'"),
    ],
)
def test_search_world_options_are_refused_for_a_foreign_env(kwargs, error, match) -> None:
    with pytest.raises(error, match=match):
        make_vec_env(SPREAD, n_envs=1, **kwargs)


def test_foreign_env_options_are_refused_for_the_search_world() -> None:
    with pytest.raises(TypeError, match=r"agent_id=True is an option of a foreign PettingZoo env"):
        make_vec_env("2v3", n_envs=1, agent_id=True)


def test_not_a_parallel_env() -> None:
    with pytest.raises(TypeError, match=r"must be a PettingZoo ParallelEnv, got dict"):
        make_vec_env(lambda: {}, n_envs=1)


def test_an_env_with_its_own_local_and_state_keeps_them() -> None:
    """Flattening a {"local", "state"} observation would hand the actor the global state: it is kept as it is."""
    from sb3_mprs import UAVSearchEnv
    from sb3_mprs.envs import make_config

    config = make_config("2v3", grid_size=6, critic_state="agent_id")
    foreign = make_vec_env(lambda: UAVSearchEnv(config), n_envs=2, seed=0)
    native = make_vec_env(config, n_envs=2, seed=0)
    assert foreign.observation_space == native.observation_space
    obs_f, obs_n = foreign.reset(), native.reset()
    rng = np.random.default_rng(0)
    for _ in range(5):
        for key in ("local", "state"):
            np.testing.assert_array_equal(obs_f[key], obs_n[key])
        actions = rng.integers(5, size=4)
        (obs_f, rew_f, *_), (obs_n, rew_n, *_) = foreign.step(actions), native.step(actions)
        np.testing.assert_allclose(rew_f, rew_n)
