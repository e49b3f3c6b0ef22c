"""Tests of :mod:`sb3_mprs.vec_env`: the SB3 ``VecEnv`` conventions of both :func:`make_vec_env` backends.

Each numbered SuperSuit problem of docs/env.md ("SuperSuit and SB3") has a test here, for the
SuperSuit path with one process and two and, where it is a convention of the search world's VecEnv,
for the batched backend (:class:`~sb3_mprs.batched_vec_env.UAVSearchVecEnv`) too.
"""

from __future__ import annotations

import functools

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.spaces import Box, Discrete
from mpe2 import simple_spread_v4
from pettingzoo import ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper
from stable_baselines3 import PPO
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecEnv

from sb3_mprs.envs import SearchConfig, parallel_env
from sb3_mprs.vec_env import PettingZooVecEnv, UAVSearchVecEnv, make_vec_env, pettingzoo_to_vec_env

torch.set_num_threads(1)

CPUS = pytest.mark.parametrize("num_cpus", [1, 2])
# make_vec_env's backends: the batched engine, and SuperSuit with one process and two
BACKENDS = pytest.mark.parametrize(("backend", "num_cpus"), [("batched", 1), ("supersuit", 1), ("supersuit", 2)])
# a world that ends by termination within a few steps: one target on a 3x3 grid that moves every
# step (target_speed = uav_speed) and escapes or is found almost at once; max_steps is out of reach
TERMINATING = {"grid_size": 3, "n_targets": 1, "target_speed": 60.0, "max_steps": 50}


class BufferEnv(ParallelEnv):
    """Two agents, episodes of ``max_steps`` steps, returns known in closed form (1 and 2 per step).

    It is deliberately awkward for SuperSuit: one info dict shared by every agent, no per-agent reset
    infos, and observation buffers that ``step`` and ``reset`` overwrite in place.  The observation of
    agent ``i`` at step ``t`` is ``(i, t)``.
    """

    metadata = {"name": "buffer_env_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(
        self,
        max_steps: int = 3,
        terminate: bool = False,
        render_mode: str | None = None,
        drop_final_obs: bool = False,
    ) -> None:
        self.possible_agents = ["a", "b"]
        self.drop_final_obs = drop_final_obs
        self.agents: list[str] = []
        self.max_steps = max_steps
        self.terminate = terminate
        self.render_mode = render_mode
        self._space = Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
        self._buf = {a: np.zeros(2, dtype=np.float32) for a in self.possible_agents}
        self._t = 0

    def observation_space(self, agent: str) -> Box:
        return self._space

    def action_space(self, agent: str) -> Discrete:
        return Discrete(2)

    def _write(self) -> dict[str, np.ndarray]:
        for i, agent in enumerate(self.possible_agents):
            self._buf[agent][:] = (i, self._t)
        return dict(self._buf)

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        self.agents = list(self.possible_agents)
        self._t = 0
        return self._write(), {}

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        self._t += 1
        obs = self._write()
        done = self._t >= self.max_steps
        shared: dict = {}
        infos = {a: shared for a in self.agents}
        rewards = {a: float(i + 1) for i, a in enumerate(self.agents)}
        terms = {a: done and self.terminate for a in self.agents}
        truncs = {a: done and not self.terminate for a in self.agents}
        if done:
            self.agents = []
            if self.drop_final_obs:
                obs = {}
        return obs, rewards, terms, truncs, infos

    def render(self) -> np.ndarray:
        return np.full((4, 6, 3), self._t, dtype=np.uint8)


class TagWrapper(BaseParallelWrapper):
    """A do-nothing PettingZoo wrapper, to check ``env_is_wrapped``."""


def _run(venv: VecEnv, n_steps: int, seed: int = 0) -> tuple[list, list, list, list]:
    rng = np.random.default_rng(seed)
    out: tuple[list, list, list, list] = ([], [], [], [])
    for _ in range(n_steps):
        obs, rewards, dones, infos = venv.step(rng.integers(0, venv.action_space.n, size=venv.num_envs))
        for store, item in zip(out, (obs, rewards, dones, infos), strict=True):
            store.append(item)
    return out


def _reference_episode(seed: int, actions: np.ndarray, **overrides: object) -> dict:
    """Final observations of one UAVSearchEnv episode with per-step action rows ``(T, n_uavs)``."""
    env = parallel_env("2v3", **overrides)
    obs, _ = env.reset(seed=seed)
    for row in actions:
        obs, *_ = env.step({a: int(x) for a, x in zip(env.possible_agents, row, strict=True)})
    return obs


# ------------------------------------------------------------------ construction and validation
@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"n_envs": 0}, ValueError, "n_envs"),
        ({"n_envs": 1.5}, TypeError, "n_envs"),
        ({"n_envs": True}, TypeError, "n_envs"),
        ({"num_cpus": 0}, ValueError, "num_cpus"),
        ({"n_envs": 2, "num_cpus": 3, "backend": "supersuit"}, ValueError, r"num_cpus must be in \[1, n_envs=2\]"),
        ({"n_envs": 2, "num_cpus": 2, "backend": "batched"}, ValueError, r"num_cpus must be 1 for backend='batched'"),
        ({"num_cpus": "2"}, TypeError, "num_cpus"),
        ({"seed": -1}, ValueError, "seed"),
        ({"seed": 2**32}, ValueError, "seed"),
        ({"seed": "0"}, TypeError, "seed"),
        ({"no_such_field": 1}, TypeError, "no_such_field"),
    ],
)
@pytest.mark.parametrize("backend", ["batched", "supersuit"])
def test_make_vec_env_validates_arguments(kwargs: dict, error: type, match: str, backend: str) -> None:
    kwargs = {"backend": backend, **kwargs}
    with pytest.raises(error, match=match):
        make_vec_env("2v3", **kwargs)


def test_pettingzoo_to_vec_env_validates_env_fn() -> None:
    with pytest.raises(TypeError, match="env_fn must be a callable"):
        pettingzoo_to_vec_env(42)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="ParallelEnv"):
        pettingzoo_to_vec_env(lambda: gymnasium.make("CartPole-v1"))  # type: ignore[arg-type,return-value]
    for backend in ("batched", "supersuit"):
        venv = make_vec_env("2v3", n_envs=1, backend=backend)
        with pytest.raises(ValueError, match="seed"):
            venv.seed(-3)
        venv.close()


@BACKENDS
def test_layout_attributes(backend: str, num_cpus: int) -> None:
    venv = make_vec_env("2v3", n_envs=3, backend=backend, num_cpus=num_cpus, max_steps=7)
    assert isinstance(venv, VecEnv)
    assert isinstance(venv, UAVSearchVecEnv if backend == "batched" else PettingZooVecEnv)
    assert (venv.n_agents, venv.n_copies, venv.num_envs, venv.num_cpus) == (2, 3, 6, num_cpus)
    assert venv.possible_agents == ["uav_0", "uav_1"]
    assert isinstance(venv.config, SearchConfig) and venv.config.max_steps == 7 and venv.config.n_uavs == 2
    assert venv.action_space == Discrete(5) and set(venv.observation_space.spaces) == {"local", "state"}
    assert [venv.copy_index(k) for k in range(6)] == [0, 0, 1, 1, 2, 2]
    obs = venv.reset()
    assert obs["local"].shape == (6, *venv.observation_space["local"].shape)
    assert len(venv.reset_infos) == 6 and len({id(i) for i in venv.reset_infos}) == 6
    venv.close()
    venv.close()  # idempotent
    assert pettingzoo_to_vec_env(BufferEnv, n_envs=2).config is None


# ------------------------------------------------------------------ 1. seeding
@BACKENDS
def test_seed_gives_copy_i_seed_plus_i(backend: str, num_cpus: int) -> None:
    venv = make_vec_env("2v3", n_envs=3, backend=backend, num_cpus=num_cpus)
    assert venv.seed(11) == [11, 11, 12, 12, 13, 13]
    obs = venv.reset()
    for c in range(3):
        ref, _ = parallel_env("2v3").reset(seed=11 + c)
        for i, agent in enumerate(venv.possible_agents):
            np.testing.assert_array_equal(obs["local"][2 * c + i], ref[agent]["local"])
            np.testing.assert_array_equal(obs["state"][2 * c + i], ref[agent]["state"])
    assert not np.array_equal(obs["state"][0], obs["state"][2])
    assert not np.array_equal(obs["state"][2], obs["state"][4])
    _run(venv, 3)
    venv.seed(11)  # re-seeding restarts the same episodes
    np.testing.assert_array_equal(venv.reset()["state"], obs["state"])
    venv.close()
    seeded = make_vec_env("2v3", n_envs=3, backend=backend, num_cpus=num_cpus, seed=11)
    np.testing.assert_array_equal(seeded.reset()["state"], obs["state"])
    seeded.close()


@BACKENDS
def test_unseeded_copies_differ(backend: str, num_cpus: int) -> None:
    # SuperSuit's copies are clones of one env: unseeded, SuperSuit starts them all in the same world
    venv = make_vec_env("2v3", n_envs=3, backend=backend, num_cpus=num_cpus)
    states = venv.reset()["state"]
    assert len({states[2 * c].tobytes() for c in range(3)}) == 3
    venv.close()


def test_same_seed_same_rollout_for_either_backend_and_any_num_cpus() -> None:
    runs = []
    for backend, num_cpus in (("batched", 1), ("supersuit", 1), ("supersuit", 2)):
        venv = make_vec_env("2v3", n_envs=3, backend=backend, num_cpus=num_cpus, seed=5, max_steps=5)
        first = venv.reset()
        obs, rewards, dones, _ = _run(venv, 12)  # two auto-resets: the copies' own generators go on
        runs.append((first["state"], [o["state"] for o in obs], rewards, dones))
        venv.close()
    (f1, o1, r1, d1) = runs[0]
    for f2, o2, r2, d2 in runs[1:]:
        np.testing.assert_array_equal(f1, f2)
        np.testing.assert_array_equal(np.stack(o1), np.stack(o2))
        np.testing.assert_array_equal(np.stack(r1), np.stack(r2))
        np.testing.assert_array_equal(np.stack(d1), np.stack(d2))


def test_sb3_set_random_seed_reproduces_rollouts_across_backends_and_num_cpus() -> None:
    buffers = []
    for backend, num_cpus in (("batched", 1), ("supersuit", 1), ("supersuit", 2)):
        venv = make_vec_env("2v3", n_envs=2, backend=backend, num_cpus=num_cpus, max_steps=5)
        model = PPO("MultiInputPolicy", venv, n_steps=8, batch_size=16, n_epochs=1, seed=3, device="cpu")
        model.learn(8 * venv.num_envs)  # SB3: env.seed(3) in set_random_seed, then env.reset()
        buffer = model.rollout_buffer
        buffers.append((buffer.observations["state"].copy(), buffer.rewards.copy()))
        venv.close()
    for states, rewards in buffers[1:]:
        np.testing.assert_array_equal(buffers[0][0], states)
        np.testing.assert_array_equal(buffers[0][1], rewards)


# ------------------------------------------------------------------ 2-4. truncation, dones, infos
@BACKENDS
def test_truncation_flags_terminal_observation_and_dtypes(backend: str, num_cpus: int) -> None:
    venv = make_vec_env("2v3", n_envs=2, backend=backend, num_cpus=num_cpus, seed=7, max_steps=5)
    venv.reset()
    rng = np.random.default_rng(1)
    actions = rng.integers(0, 5, size=(5, venv.num_envs))
    for t in range(5):
        obs, rewards, dones, infos = venv.step(actions[t])
        assert dones.dtype == np.bool_ and dones.shape == (4,)
        assert rewards.dtype == np.float32
        assert len({id(info) for info in infos}) == len(infos) == 4
        if t < 4:
            assert not dones.any() and not any(infos)
    assert dones.all()
    for c in range(2):
        ref = _reference_episode(7 + c, actions[:, 2 * c : 2 * c + 2], max_steps=5)
        for i, agent in enumerate(venv.possible_agents):
            info = infos[2 * c + i]
            assert info["TimeLimit.truncated"] is True
            final = info["terminal_observation"]
            assert isinstance(final, dict) and set(final) == {"local", "state"}
            np.testing.assert_array_equal(final["local"], ref[agent]["local"])
            np.testing.assert_array_equal(final["state"], ref[agent]["state"])
            assert not np.array_equal(final["state"], obs["state"][2 * c + i])  # obs is the reset's
    infos[1]["mine"] = 1
    assert all("mine" not in info for k, info in enumerate(infos) if k != 1)
    venv.close()


@BACKENDS
def test_termination_is_not_truncation(backend: str, num_cpus: int) -> None:
    venv = make_vec_env("2v3", n_envs=2, backend=backend, num_cpus=num_cpus, seed=0, **TERMINATING)
    venv.reset()
    _, _, dones, infos = _run(venv, 12)
    n_ends = 0
    for done, info in zip(dones, infos, strict=True):
        for k in np.flatnonzero(done):
            n_ends += 1
            assert info[k]["TimeLimit.truncated"] is False
            assert set(info[k]["terminal_observation"]) == {"local", "state"}
            if k % 2 == 0:
                search = info[k]["search"]
                assert search["n_found"] + search["n_escaped"] == 1 and search["episode_length"] < 50
    assert n_ends >= 8
    venv.close()


@CPUS
def test_guard_keeps_each_agents_final_observation(num_cpus: int) -> None:
    # BufferEnv shares one info dict between agents and overwrites its observation buffers in reset:
    # SuperSuit alone would report the last agent's post-reset buffer as every slot's final observation
    for terminate in (False, True):
        env_fn = functools.partial(BufferEnv, 3, terminate=terminate)
        venv = pettingzoo_to_vec_env(env_fn, n_envs=2, num_cpus=num_cpus)
        venv.reset()
        _, rewards, dones, infos = _run(venv, 3)
        assert dones[-1].all() and not np.stack(dones[:-1]).any()
        for k, info in enumerate(infos[-1]):
            np.testing.assert_array_equal(info["terminal_observation"], [k % 2, 3])
            assert info["TimeLimit.truncated"] is (not terminate)
        assert [info.get("episode", {}).get("r") for info in infos[-1]] == [9.0, None, 9.0, None]
        venv.close()


@BACKENDS
def test_truncation_reaches_sb3_as_bootstraps(backend: str, num_cpus: int) -> None:
    """SB3 bootstraps (``predict_values`` on one terminal obs) on every truncated slot, and only there."""
    for overrides, n_expected in (({"max_steps": 5}, 2 * 4), (TERMINATING, 0)):
        venv = make_vec_env("2v3", n_envs=2, backend=backend, num_cpus=num_cpus, seed=0, **overrides)
        model = PPO("MultiInputPolicy", venv, n_steps=10, batch_size=20, n_epochs=1, seed=0, device="cpu")
        batch_sizes: list[int] = []
        predict_values = model.policy.predict_values

        def counting(obs: dict, _inner=predict_values, _log=batch_sizes) -> torch.Tensor:
            _log.append(int(obs["state"].shape[0]))
            return _inner(obs)

        model.policy.predict_values = counting  # type: ignore[method-assign]
        model.learn(10 * venv.num_envs)
        assert batch_sizes.count(1) == n_expected  # the last-values call has batch num_envs
        if overrides["max_steps"] == 5:  # 2 copies x 2 episodes: one record per episode, not per slot
            assert len(model.ep_info_buffer) == 4
            assert all(ep["l"] == 5 for ep in model.ep_info_buffer)
        else:
            assert len(model.ep_info_buffer) >= 4
        venv.close()


def test_missing_final_observation_warns_once() -> None:
    venv = pettingzoo_to_vec_env(lambda: BufferEnv(2, drop_final_obs=True), n_envs=2)
    venv.reset()
    with pytest.warns(UserWarning, match="terminal_observation") as record:
        _, _, dones, infos = _run(venv, 4)
    assert len(record) == 1 and dones[1].all() and dones[3].all()
    assert all("terminal_observation" not in info and info["TimeLimit.truncated"] for info in infos[1])
    venv.close()


# ------------------------------------------------------------------ 5. attributes, methods, rendering
@pytest.mark.parametrize("backend", ["batched", "supersuit"])
def test_get_set_attr_and_env_method_one_process(backend: str) -> None:
    venv = make_vec_env("2v3", n_envs=2, seed=0, max_steps=9, backend=backend)
    obs = venv.reset()
    _run(venv, 2)
    assert venv.get_attr("config") == [venv.config] * 4
    assert venv.get_attr("num_steps", indices=[0, 3]) == [2, 2]
    assert venv.get_attr("render_mode") == [None] * 4 and venv.render_mode is None
    venv.set_attr("marker", 5, indices=3)
    assert venv.get_attr("marker", indices=[2, 3]) == [5, 5]
    with pytest.raises(AttributeError):
        venv.get_attr("marker", indices=[0])
    assert venv.has_attr("config") and not venv.has_attr("no_such_attribute")
    venv.env_method("reset", seed=0, indices=[0, 1])  # called once for copy 0, not once per slot
    states = venv.env_method("state", indices=[0, 1, 2])
    assert len(states) == 3 and states[0] is states[1]
    np.testing.assert_array_equal(states[0], obs["state"][0][: states[0].size])  # the global part
    assert venv.get_attr("num_steps") == [0, 0, 2, 2]
    with pytest.raises(IndexError):
        venv.get_attr("config", indices=[4])
    assert [type(env).__name__ for env in venv.env_copies] == ["UAVSearchEnv"] * 2
    venv.close()


def test_two_processes_raise_not_implemented_naming_the_attribute() -> None:
    venv = make_vec_env("2v3", n_envs=2, num_cpus=2, render_mode="rgb_array", backend="supersuit")
    assert venv.get_attr("render_mode") == ["rgb_array"] * 4 and venv.render_mode == "rgb_array"
    assert venv.has_attr("config") and not venv.has_attr("no_such_attribute")
    with pytest.raises(NotImplementedError, match="'config'.*num_cpus=1"):
        venv.get_attr("config")
    with pytest.raises(NotImplementedError, match="'marker'"):
        venv.set_attr("marker", 1)
    with pytest.raises(NotImplementedError, match="'state'"):
        venv.env_method("state")
    with pytest.raises(NotImplementedError, match="get_images"):
        venv.get_images()
    with pytest.raises(NotImplementedError, match="env_copies"):
        _ = venv.env_copies
    venv.close()


@CPUS
def test_env_is_wrapped_and_render_mode(num_cpus: int) -> None:
    venv = pettingzoo_to_vec_env(lambda: TagWrapper(BufferEnv()), n_envs=2, num_cpus=num_cpus)
    assert venv.env_is_wrapped(TagWrapper) == [True] * 4
    with pytest.warns(UserWarning, match="count every slot of this VecEnv as an episode of its own"):
        assert venv.env_is_wrapped(Monitor) == [False] * 4
    assert venv.env_is_wrapped(TagWrapper, indices=[1]) == [True]
    venv.close()
    for backend in ("batched", "supersuit") if num_cpus == 1 else ("supersuit",):
        venv = make_vec_env("2v3", n_envs=2, backend=backend, num_cpus=num_cpus, render_mode="rgb_array")
        assert venv.render_mode == "rgb_array" and venv.metadata["render_modes"] == ["human", "rgb_array"]
        with pytest.warns(UserWarning, match="count every slot of this VecEnv as an episode of its own"):
            assert venv.env_is_wrapped(Monitor) == [False] * 4
        venv.close()


def test_get_images_one_frame_per_copy() -> None:
    venv = pettingzoo_to_vec_env(lambda: BufferEnv(render_mode="rgb_array"), n_envs=3)
    venv.reset()
    _run(venv, 1)
    frames = venv.get_images()
    assert len(frames) == 3 and all(f.shape == (4, 6, 3) and (f == 1).all() for f in frames)
    assert venv.render().shape == (8, 12, 3)  # SB3 tiles the three frames 2 x 2
    venv.close()
    venv = pettingzoo_to_vec_env(BufferEnv, n_envs=2)
    with pytest.warns(UserWarning, match="render_mode"):
        assert venv.get_images() == [None, None]
    venv.close()


# ------------------------------------------------------------------ 6. per-team episode statistics
@BACKENDS
def test_episode_statistics_once_per_team(backend: str, num_cpus: int) -> None:
    venv = make_vec_env("2v3", n_envs=3, backend=backend, num_cpus=num_cpus, seed=2, max_steps=5)
    venv.reset()
    _, rewards, dones, infos = _run(venv, 5)
    team_rewards = np.stack(rewards).sum(axis=0, dtype=np.float64).reshape(3, 2).sum(axis=1)
    final = infos[-1]
    assert [("episode" in i, "search" in i) for i in final] == [(True, True), (False, False)] * 3
    for c in range(3):
        episode, search = final[2 * c]["episode"], final[2 * c]["search"]
        assert episode["r"] == search["global_return"]
        assert episode["r"] == pytest.approx(team_rewards[c], rel=1e-5)
        assert episode["l"] == 5 and search["episode_length"] == 5 and episode["t"] >= 0.0
    venv.close()


# ------------------------------------------------------------------ SB3 and a generic PettingZoo env
@BACKENDS
def test_ppo_learns_on_it(backend: str, num_cpus: int) -> None:
    venv = make_vec_env("2v3", n_envs=2, backend=backend, num_cpus=num_cpus, seed=0, max_steps=20)
    model = PPO("MultiInputPolicy", venv, n_steps=16, batch_size=32, n_epochs=2, device="cpu")
    model.learn(64)
    assert model.num_timesteps == 64
    venv.close()


@CPUS
def test_mpe2_simple_spread_truncation(num_cpus: int) -> None:
    venv = pettingzoo_to_vec_env(
        lambda: simple_spread_v4.parallel_env(max_cycles=5), n_envs=2, num_cpus=num_cpus, seed=4
    )
    assert (venv.n_agents, venv.num_envs, venv.config) == (3, 6, None)
    venv.reset()
    obs, rewards, dones, infos = _run(venv, 5)
    assert not np.stack(dones[:-1]).any() and dones[-1].all() and dones[-1].dtype == np.bool_
    team = np.stack(rewards).sum(axis=0, dtype=np.float64).reshape(2, 3).sum(axis=1)
    for k, info in enumerate(infos[-1]):
        assert info["TimeLimit.truncated"] is True
        final = info["terminal_observation"]
        assert isinstance(final, np.ndarray) and final.shape == venv.observation_space.shape
        assert not np.array_equal(final, obs[-1][k])
        if k % 3 == 0:
            assert info["episode"]["l"] == 5 and info["episode"]["r"] == pytest.approx(team[k // 3], rel=1e-5)
        else:
            assert "episode" not in info
    venv.close()
