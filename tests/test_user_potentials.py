"""Fusion shaping with user potentials: the Potential interface, its errors, and the shaping term on a foreign env."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecEnvWrapper, VecNormalize

pytest.importorskip("mpe2")

from mpe2 import simple_spread_v4  # noqa: E402

from sb3_mprs import MPRSPPO, Potential, ShapingConfig, make_vec_env  # noqa: E402
from sb3_mprs.shaping.fields import search_potentials  # noqa: E402

SPREAD = functools.partial(simple_spread_v4.parallel_env, max_cycles=25)


def first_entry(states: np.ndarray) -> np.ndarray:
    return np.tanh(states[:, 2])  # agent 0's x position, squashed


class Recorder(VecEnvWrapper):
    """Keeps the raw rewards and observations of every step (under the model's other wrappers)."""

    def reset(self):
        obs = self.venv.reset()
        self.obs, self.rewards = [obs], []
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.obs.append(obs)
        self.rewards.append(rewards.copy())
        return obs, rewards, dones, infos


def test_potential_checks_its_output_and_name() -> None:
    states = np.zeros((4, 3), dtype=np.float32)
    np.testing.assert_array_equal(Potential("zero", lambda s: np.zeros(len(s)))(states), np.zeros(4))
    with pytest.raises(ValueError, match=r"potential 'bad' returned shape \(4, 1\) for 4 states.*expected \(4,\)"):
        Potential("bad", lambda s: np.zeros((len(s), 1)))(states)
    with pytest.raises(ValueError, match=r"potential 'nan' returned nan for state 2 of the batch"):
        Potential("nan", lambda s: np.where(np.arange(len(s)) == 2, np.nan, 0.0))(states)
    with pytest.raises(ValueError, match=r"Potential.name must be a non-empty identifier"):
        Potential("my field", lambda s: s[:, 0])
    with pytest.raises(TypeError, match=r"Potential 'x': fn must be a callable"):
        Potential("x", 3)  # type: ignore[arg-type]


def test_shaping_config_with_potentials() -> None:
    p, q = Potential("p", first_entry), Potential("q", first_entry)
    assert ShapingConfig(potentials=(p,)).fields == () and ShapingConfig().fields == ("edge", "pmax", "pcov")
    assert ShapingConfig(fields=("edge",), potentials=(p, q)).names == ("edge", "p", "q")
    with pytest.raises(ValueError, match=r"distinct names, got \['p', 'p'\]"):
        ShapingConfig(potentials=(p, p))
    with pytest.raises(TypeError, match=r"must hold sb3_mprs.shaping.Potential objects"):
        ShapingConfig(potentials=(first_entry,))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"cannot be recorded as JSON"):
        ShapingConfig(potentials=(p,)).record()
    assert (
        ShapingConfig().record()["fields"] == ["edge", "pmax", "pcov"] and "potentials" not in ShapingConfig().record()
    )


def test_the_search_fields_are_potentials_of_one_shared_evaluation() -> None:
    from sb3_mprs.envs.state import StateLayout
    from sb3_mprs.shaping.fields import state_potentials

    venv = make_vec_env("2v3", n_envs=3, seed=0)
    layout, shaping = StateLayout.from_config(venv.config), ShapingConfig()
    states = venv.reset()["state"][::2]
    fields = search_potentials(layout, shaping)
    assert [p.name for p in fields] == ["edge", "pmax", "pcov"]
    np.testing.assert_array_equal(
        np.stack([p(states) for p in fields], axis=1), state_potentials(states, layout, shaping)
    )


def test_user_potential_shapes_rewards_with_the_raw_states() -> None:
    """With one fused potential (weight 1) the buffer holds r + k (gamma phi(s') - phi(s)) of the raw states."""
    recorder = Recorder(make_vec_env(SPREAD, n_envs=2, seed=0))
    shaping = ShapingConfig(potentials=(Potential("x", first_entry),), warmup_rollouts=0, scale=3.0)
    model = MPRSPPO("MultiInputPolicy", recorder, shaping=shaping, n_steps=20, batch_size=60, n_epochs=1, seed=0)
    model.learn(120)  # one rollout of 20 steps, no episode ends (max_cycles=25)
    states = np.stack([o["state"][::3] for o in recorder.obs[:21]])  # (21, copies, 54)
    phi = np.tanh(states[..., 2])
    expected = np.asarray(recorder.rewards[:20]) + np.repeat(3.0 * (model.gamma * phi[1:] - phi[:-1]), 3, axis=1)
    np.testing.assert_allclose(model.rollout_buffer.rewards, expected, rtol=1e-5, atol=1e-5)
    assert model.fusion_weights() == {"x": 1.0}


def test_user_potentials_under_vec_normalize_read_the_raw_states() -> None:
    seen: list[np.ndarray] = []

    def spy(states: np.ndarray) -> np.ndarray:
        seen.append(states.copy())
        return np.tanh(states[:, 2])

    recorder = Recorder(make_vec_env(SPREAD, n_envs=2, seed=0))
    venv = VecNormalize(recorder, norm_obs_keys=["local", "state"])
    shaping = ShapingConfig(potentials=(Potential("x", spy), Potential("y", first_entry)), warmup_rollouts=0)
    model = MPRSPPO("MultiInputPolicy", venv, shaping=shaping, n_steps=20, batch_size=60, n_epochs=1, seed=0)
    model.learn(120)
    raw = np.stack([o["state"][::3] for o in recorder.obs[:21]])
    # s0 at the start of training and again at the start of the rollout, then the 20 steps' next states
    np.testing.assert_allclose(np.stack(seen[:22]), np.concatenate([raw[:1], raw]), rtol=1e-5, atol=1e-5)
    assert model.fusion_state.updates == 1 and set(model.fusion_weights()) == {"x", "y"}


def test_search_shaping_on_a_foreign_env_names_the_way_out() -> None:
    venv = make_vec_env(SPREAD, n_envs=1, seed=0)
    with pytest.raises(ValueError, match=r"search fields \['edge', 'pmax', 'pcov'\].*ShapingConfig\(potentials="):
        MPRSPPO("MultiInputPolicy", venv)


def test_user_potentials_are_saved_and_loaded_with_the_model(tmp_path) -> None:
    venv = make_vec_env(SPREAD, n_envs=1, seed=0)
    shaping = ShapingConfig(potentials=(Potential("x", first_entry), Potential("y", np.linalg.norm)), warmup_rollouts=0)
    model = MPRSPPO("MultiInputPolicy", venv, shaping=shaping, n_steps=25, batch_size=75, n_epochs=1, seed=0)
    with pytest.raises(ValueError, match=r"potential 'y' returned shape \(\) for 1 states"):
        model.learn(75)  # np.linalg.norm of the whole batch: a scalar, not one value per state
    shaping = ShapingConfig(potentials=(Potential("x", first_entry),), warmup_rollouts=0)
    model = MPRSPPO("MultiInputPolicy", venv, shaping=shaping, n_steps=25, batch_size=75, n_epochs=1, seed=0)
    model.learn(150)
    model.save(tmp_path / "m.zip")
    loaded = MPRSPPO.load(tmp_path / "m.zip", env=venv)
    assert loaded.shaping.names == ("x",) and loaded.fusion_state.rollouts == 2
    loaded.learn(75, reset_num_timesteps=False)
    assert loaded.fusion_state.rollouts == 3


def test_correlate_shaping_term_reads_each_fields_own_term() -> None:
    """The correlations read phi_f(s_t) ("potential", the paper's) or gamma phi_f(s_t+1) - phi_f(s_t)."""
    from sb3_mprs.shaping import fusion

    def second_entry(states: np.ndarray) -> np.ndarray:
        return np.tanh(states[:, 3])

    rhos = {}
    for correlate in ("potential", "shaping_term"):
        recorder = Recorder(make_vec_env(SPREAD, n_envs=2, seed=0))
        shaping = ShapingConfig(
            potentials=(Potential("x", first_entry), Potential("y", second_entry)),
            warmup_rollouts=0,
            advantage="shaped",  # the buffer's own advantages, which it still holds after learn()
            correlate=correlate,
        )
        model = MPRSPPO("MultiInputPolicy", recorder, shaping=shaping, n_steps=20, batch_size=60, n_epochs=1, seed=0)
        model.learn(120)  # one rollout, no episode ends
        states = np.stack([o["state"][::3] for o in recorder.obs[:21]])
        phi = np.stack([np.tanh(states[..., 2]), np.tanh(states[..., 3])], axis=-1)  # (21, copies, 2)
        signal = phi[:-1] if correlate == "potential" else model.gamma * phi[1:] - phi[:-1]
        # after the PPO update the buffer holds its arrays env-major (SB3's swap_and_flatten): pair them so
        signal = np.repeat(signal, 3, axis=1).swapaxes(0, 1).reshape(-1, 2)
        advantages = model.rollout_buffer.advantages.reshape(-1)
        expected = [fusion.pearson(signal[:, f], advantages) for f in range(2)]
        np.testing.assert_allclose(model.fusion_state.last_rho, expected, rtol=1e-4, atol=1e-6)
        rhos[correlate] = model.fusion_state.last_rho
    assert not np.allclose(rhos["potential"], rhos["shaping_term"])
    assert ShapingConfig(correlate="shaping_term").record()["correlate"] == "shaping_term"
    assert "correlate" not in ShapingConfig().record()  # the default is not recorded: run ids unchanged
    with pytest.raises(ValueError, match=r"ShapingConfig.correlate must be one of"):
        ShapingConfig(correlate="advantage")
