"""MPRSPPO: presets, the centralised critic, shaping through the callback, save/load, logging."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecEnvWrapper

from sb3_mprs import MPRSPPO, PRESETS, CentralisedCriticPolicy, ShapingConfig, make_vec_env
from sb3_mprs.envs.state import StateLayout
from sb3_mprs.mprs_ppo.defaults import LEGACY
from sb3_mprs.shaping.fusion import dirichlet_mean, fused_potential, fusion_update, shaping_reward
from sb3_mprs.shaping.potentials import compute_potentials

th.set_num_threads(1)

TINY = dict(n_steps=16, batch_size=64, n_epochs=2)


def tiny_env(n_envs: int = 2, seed: int = 0, **overrides):
    overrides.setdefault("grid_size", 8)
    overrides.setdefault("max_steps", 30)
    return make_vec_env("2v3", n_envs=n_envs, seed=seed, **overrides)


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_learn_smoke_every_preset(preset):
    model = MPRSPPO("MlpPolicy", tiny_env(), shaping=preset, seed=0, **TINY)
    model.learn(128)
    weights = model.fusion_weights()
    assert set(weights) == {"edge", "pmax", "pcov"}
    assert sum(weights.values()) == pytest.approx(1.0 if model.shaping.fields else 0.0)
    assert model.fusion_state.rollouts == 128 // (16 * model.n_envs) + (128 % (16 * model.n_envs) > 0)


def test_ippo_preset_uses_local_critic_and_mappo_state_critic():
    ippo = MPRSPPO("MlpPolicy", tiny_env(), shaping="ippo", **TINY)
    mappo = MPRSPPO("MlpPolicy", tiny_env(), shaping="none", **TINY)
    assert ippo.policy.critic_key == "local" and mappo.policy.critic_key == "state"
    assert ippo.shaping == mappo.shaping  # one algorithm: only the critic differs


def test_unknown_preset_and_bad_env_rejected():
    with pytest.raises(ValueError, match="unknown shaping preset 'fancy'"):
        MPRSPPO("MlpPolicy", tiny_env(), shaping="fancy")
    with pytest.raises(TypeError, match="shaping must be a preset name or a ShapingConfig"):
        MPRSPPO("MlpPolicy", tiny_env(), shaping=3)
    with pytest.raises(ValueError, match=r"ShapingConfig.warmup_rollouts must be an int in \[0, inf\), got -1"):
        ShapingConfig(warmup_rollouts=-1)
    with pytest.raises(TypeError, match="ShapingConfig.warmup_rollouts must be an int"):
        ShapingConfig(warmup_rollouts=2.0)
    with pytest.raises(TypeError, match="ShapingConfig.adaptive must be a bool, got 1"):
        ShapingConfig(adaptive=1)
    with pytest.raises(ValueError, match=r"ShapingConfig.eta must be a finite number in \[0.0, inf\), got nan"):
        ShapingConfig(eta=float("nan"))
    with pytest.raises(ValueError, match=r"ShapingConfig.support_threshold must be a finite number in \(0.0, 1.0\]"):
        ShapingConfig(support_threshold=0.0)
    with pytest.raises(ValueError, match=r"ShapingConfig.advantage must be one of \['base', 'shaped'\]"):
        ShapingConfig(advantage="raw")
    with pytest.raises(TypeError, match="centralised_critic must be a bool"):
        MPRSPPO("MlpPolicy", tiny_env(), centralised_critic=1)
    with pytest.raises(TypeError, match="value_norm must be a bool"):
        MPRSPPO("MlpPolicy", tiny_env(), value_norm="yes")


def test_string_scenario_builds_env():
    model = MPRSPPO("MlpPolicy", "2v3", seed=1, **TINY)
    assert model.n_envs == 8 * 2


@pytest.mark.parametrize("critic_state", ["global", "agent_id", "agent_local"])
def test_decentralised_execution_state_never_changes_actions(critic_state):
    env = tiny_env(critic_state=critic_state)
    model = MPRSPPO("MlpPolicy", env, seed=0, **TINY)
    obs = env.reset()
    obs_t, _ = model.policy.obs_to_tensor(obs)
    probs = model.policy.get_distribution(obs_t).distribution.probs
    scrambled = {"local": obs_t["local"], "state": th.rand_like(obs_t["state"]) * 5}
    probs2 = model.policy.get_distribution(scrambled).distribution.probs
    assert th.equal(probs, probs2)
    # ...while the critic does read the state
    assert not th.allclose(model.policy.predict_values(obs_t), model.policy.predict_values(scrambled))
    # the actor's parameters never see the state: its extractor reads only "local"
    assert model.policy.pi_features_extractor.key == "local"
    assert model.policy.vf_features_extractor.key == "state"


def test_none_preset_reproduces_plain_ppo():
    kwargs = dict(seed=3, **TINY, learning_rate=5e-4, ent_coef=0.01)
    # PopArt, the input statistics and the prior off: what MPRSPPO adds to SB3's PPO
    ours = MPRSPPO("MlpPolicy", tiny_env(seed=3), shaping="none", value_norm=False, **LEGACY, **kwargs)
    ours.learn(96)
    plain = PPO(CentralisedCriticPolicy, tiny_env(seed=3), **kwargs)
    plain.learn(96)
    for (name, a), (_, b) in zip(ours.policy.state_dict().items(), plain.policy.state_dict().items(), strict=True):
        assert th.equal(a, b), name


class Recorder(BaseCallback):
    """Records what reaches the rollout buffer (it runs after the shaping callback)."""

    def __init__(self):
        super().__init__()
        self.steps = []

    def _on_training_start(self):
        self.first_states = np.array(self.model._last_obs["state"])

    def _on_step(self):
        infos = self.locals["infos"]
        self.steps.append(
            dict(
                rewards=np.array(self.locals["rewards"]),
                dones=np.array(self.locals["dones"]),
                states=np.array(self.locals["new_obs"]["state"]),
                truncated=[i.get("TimeLimit.truncated", False) for i in infos],
                terminal=[i["terminal_observation"]["state"] if "terminal_observation" in i else None for i in infos],
            )
        )
        return True


@pytest.mark.parametrize("max_steps", [6, 200])
def test_pbrs_telescoping_over_whole_episodes(max_steps):
    """With a zero base reward, an episode's discounted shaped return is gamma^T Phi(s_T) - Phi(s_0).

    Phi(s_T) = 0 on termination and the potential of the terminal observation on truncation.
    """
    # grid 5 with 1 target and a 1-cell search: episodes end by termination (finds/escapes) or truncation
    env = make_vec_env(
        "2v3", n_envs=3, seed=5, grid_size=5, n_targets=2, max_steps=max_steps, find_reward=0.0, prior_reward_scale=0.0
    )
    shaping = ShapingConfig(warmup_rollouts=0, adaptive=False, scale=3.0)
    model = MPRSPPO("MlpPolicy", env, shaping=shaping, gamma=0.9, seed=0, **TINY)
    rec = Recorder()
    model.learn(16 * 6 * 3, callback=rec)
    layout = StateLayout.from_config(env.config)
    n = env.n_agents
    w = model.fusion_state.weights

    def phi(state):
        d = layout.decode(state)
        p = compute_potentials(d.uav_positions, d.beliefs, c0=1.0, steepness=10.0, centre=0.3, support_threshold=0.005)
        return float(shaping.scale * p[0] @ w)  # the scaled fused potential k * sum_f w_f phi_f

    gamma, checked = 0.9, {"terminated": 0, "truncated": 0}
    for c in range(env.n_copies):
        slot = c * n
        start_state, ret, t = rec.first_states[slot], 0.0, 0
        for step in rec.steps:
            ret += gamma**t * step["rewards"][slot]
            assert step["rewards"][slot] == step["rewards"][slot + 1]  # one team, one shaping term
            t += 1
            if step["dones"][slot]:
                if step["truncated"][slot]:
                    end, kind = phi(step["terminal"][slot]), "truncated"
                else:
                    end, kind = 0.0, "terminated"
                assert ret == pytest.approx(gamma**t * end - phi(start_state), abs=1e-4)
                checked[kind] += 1
                start_state, ret, t = step["states"][slot], 0.0, 0
    assert checked["terminated"] + checked["truncated"] >= 3
    if max_steps == 6:
        assert checked["truncated"] >= 1


def test_shaping_terms_are_the_same_with_agent_specific_critic_states():
    """The potentials read the global part of ``obs["state"]``: with the same actor and the same action draws,
    a shaped rollout's rewards are identical, bit for bit, whatever ``critic_state`` appends."""
    shaping = ShapingConfig(warmup_rollouts=0, adaptive=False, scale=5.0)
    runs = {}
    for critic_state in ("global", "agent_id", "agent_local"):
        env = BaseRewards(
            make_vec_env("2v3", n_envs=2, seed=5, grid_size=6, n_targets=2, max_steps=8, critic_state=critic_state)
        )
        model = MPRSPPO("MlpPolicy", env, shaping=shaping, seed=0, **TINY)
        if runs:  # the same actor in every run (the critics differ in input size, hence in initialisation)
            reference = runs["global"][0].policy
            for name in ("mlp_extractor.policy_net", "action_net"):
                model.policy.get_submodule(name).load_state_dict(reference.get_submodule(name).state_dict())
        rec = Recorder()
        th.manual_seed(1)  # the same action draws
        model.learn(16 * 2 * 2, callback=rec)  # one rollout: the actor is not yet trained apart
        runs[critic_state] = (model, rec, env.rewards)
    base = runs["global"][1]
    assert any(step["dones"].any() for step in base.steps)  # resets and final observations are in it
    for critic_state, (_, rec, _) in runs.items():
        assert len(rec.steps) == len(base.steps) == 16
        for t, (step, ref) in enumerate(zip(rec.steps, base.steps, strict=True)):
            np.testing.assert_array_equal(step["rewards"], ref["rewards"], err_msg=f"{critic_state} step {t}")
            np.testing.assert_array_equal(step["states"][:, : ref["states"].shape[1]], ref["states"])
    shaped, env_rewards = np.array([s["rewards"] for s in base.steps]), np.array(runs["global"][2])
    assert np.abs(shaped - env_rewards).max() > 1e-3  # the rollout was shaped


def test_weights_frozen_during_warmup_then_move():
    shaping = ShapingConfig(warmup_rollouts=2, eta=1.0)
    model = MPRSPPO("MlpPolicy", tiny_env(), shaping=shaping, seed=0, **TINY)
    model.learn(16 * 4 * 2)  # 2 warm-up rollouts
    assert model.fusion_state.updates == 0
    assert np.allclose(model.fusion_state.alpha, 1.0)
    model.learn(16 * 4 * 8, reset_num_timesteps=False)
    assert model.fusion_state.rollouts == 10
    # base-reward advantages (the default reading) give some positive correlation: the weights move
    assert model.fusion_state.updates >= 1
    assert not np.allclose(model.fusion_state.weights, 1 / 3)
    assert model.fusion_state.alpha.sum() == pytest.approx(3.0 + model.fusion_state.updates * 1.0)
    assert sum(model.fusion_weights().values()) == pytest.approx(1.0)


def _gae(rewards, values, episode_starts, last_values, dones, gamma, lam):
    """GAE written out (the recursion of Schulman et al. 2016), independent of SB3's buffer."""
    adv = np.zeros_like(rewards)
    running = np.zeros(rewards.shape[1])
    for t in reversed(range(len(rewards))):
        if t == len(rewards) - 1:
            nonterminal, next_values = 1.0 - dones, last_values
        else:
            nonterminal, next_values = 1.0 - episode_starts[t + 1], values[t + 1]
        delta = rewards[t] + gamma * next_values * nonterminal - values[t]
        running = delta + gamma * lam * nonterminal * running
        adv[t] = running
    return adv


def test_shaped_reading_uses_buffer_advantages_and_base_reading_removes_shaping():
    """The two readings of "advantage": shaped = the buffer's; base = GAE of (buffer rewards - shaping terms)."""
    from sb3_mprs.shaping.callback import FusionShapingCallback

    seen = {}

    class Spy(FusionShapingCallback):
        def _advantages(self, buffer):
            before = (buffer.advantages.copy(), buffer.returns.copy())
            adv = super()._advantages(buffer)
            seen[self.shaping.advantage] = dict(
                adv=adv.copy(),
                buffer=buffer,
                before=before,
                shaping=np.repeat(np.asarray(self._rollout_shaping), self.n_agents, axis=1),
                last_values=self.locals["values"].cpu().numpy().ravel(),
                dones=np.asarray(self.locals["dones"], dtype=np.float32),
            )
            return adv

    for reading in ("shaped", "base"):
        model = MPRSPPO(
            "MlpPolicy", tiny_env(), shaping=ShapingConfig(warmup_rollouts=0, advantage=reading), seed=0, **TINY
        )
        model.learn(16 * 4)  # set the model up (and move the critic away from its initial values)
        layout = StateLayout.from_config(model.env.config)
        spy = Spy(model.shaping, model.fusion_state, gamma=model.gamma, layout=layout, n_agents=model.env.n_agents)
        spy.init_callback(model)
        spy.on_training_start(locals(), globals())
        model.collect_rollouts(model.env, spy, model.rollout_buffer, n_rollout_steps=16)
        info = seen[reading]
        buf = info["buffer"]
        # reading either way leaves the buffer PPO trains on untouched
        assert np.array_equal(buf.advantages, info["before"][0]) and np.array_equal(buf.returns, info["before"][1])
        if reading == "shaped":
            assert np.array_equal(info["adv"], buf.advantages)
        else:
            expected = _gae(
                buf.rewards - info["shaping"],
                buf.values,
                buf.episode_starts,
                info["last_values"],
                info["dones"],
                model.gamma,
                model.gae_lambda,
            )
            np.testing.assert_allclose(info["adv"], expected, rtol=1e-4, atol=1e-4)
            assert not np.allclose(info["adv"], buf.advantages)  # shaping was active, so it mattered


def test_shaping_needs_search_env():
    import gymnasium
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env

    env = sb3_make_vec_env(
        lambda: gymnasium.wrappers.TransformObservation(
            gymnasium.make("CartPole-v1"),
            lambda o: {"local": o, "state": o},
            gymnasium.spaces.Dict(
                {
                    "local": gymnasium.make("CartPole-v1").observation_space,
                    "state": gymnasium.make("CartPole-v1").observation_space,
                }
            ),
        ),
        n_envs=1,
    )
    with pytest.raises(ValueError, match="make_vec_env"):
        MPRSPPO("MlpPolicy", env, shaping="mprs", **TINY)
    MPRSPPO("MlpPolicy", env, shaping="none", **TINY).learn(32)  # no shaping: any Dict env works


def test_save_load_keeps_fusion_state_and_skips_warmup(tmp_path):
    shaping = ShapingConfig(warmup_rollouts=2, advantage="base", eta=1.0)
    model = MPRSPPO("MlpPolicy", tiny_env(n_envs=2), shaping=shaping, seed=0, **TINY)
    model.learn(16 * 4 * 5)
    model.fusion_state.alpha = model.fusion_state.alpha + np.array([0.5, 0.0, 0.25])  # make it distinctive
    before = model.fusion_weights()
    model.save(tmp_path / "m.zip")
    loaded = MPRSPPO.load(tmp_path / "m.zip", env=tiny_env(n_envs=3))  # another n_envs
    assert loaded.fusion_weights() == before
    assert loaded.fusion_state.rollouts == 5 and loaded.shaping == shaping
    assert loaded.n_envs == 6 and loaded.policy.critic_key == "state"
    loaded.learn(16 * 6, reset_num_timesteps=False)  # one rollout: shaping active at once (no new warm-up)
    assert loaded.fusion_state.rollouts == 6


def test_logged_metrics_reach_csv(tmp_path):
    model = MPRSPPO("MlpPolicy", tiny_env(max_steps=10), shaping="no_warmup", seed=0, **TINY)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(16 * 4 * 3)
    with open(tmp_path / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    keys = set(rows[-1])
    for key in (
        "search/detection_rate",
        "search/global_return",
        "search/episode_length",
        "shaping/reward_mean",
        "shaping/weight_edge",
        "shaping/alpha_pmax",
        "shaping/rho_pcov",
        "rollout/ep_rew_mean",
    ):
        assert key in keys, key
    assert all(float(r["search/episode_length"]) <= 10 for r in rows if r["search/episode_length"])


def test_popart_preserves_outputs_and_normalises_the_value_loss(tmp_path):
    from sb3_mprs.policies import PopArtValueHead

    model = MPRSPPO("MlpPolicy", tiny_env(), shaping="none", value_norm=True, seed=0, **TINY)
    head = model.policy.value_net
    assert isinstance(head, PopArtValueHead)
    x = th.randn(10, head.linear.in_features)
    before = head(x)
    head.update(th.randn(500) * 50 + 200)
    assert th.allclose(head(x), before, atol=1e-3)  # outputs preserved
    assert head.mu.item() == pytest.approx(200, abs=15) and head.sigma.item() == pytest.approx(50, abs=10)
    # SB3's value loss is computed on normalised targets: same run without value_norm logs a loss ~sigma^2 larger
    losses = {}
    for value_norm in (False, True):
        m = MPRSPPO("MlpPolicy", tiny_env(), shaping="none", value_norm=value_norm, seed=0, **TINY)
        m.set_logger(configure(str(tmp_path / str(value_norm)), ["csv"]))
        m.learn(16 * 4 * 4)
        with open(tmp_path / str(value_norm) / "progress.csv") as f:
            losses[value_norm] = [float(r["train/value_loss"]) for r in csv.DictReader(f) if r["train/value_loss"]]
    assert np.mean(losses[True]) < np.mean(losses[False]) / 5, losses
    assert not m.policy.value_net.normalized_output  # restored after train()


def test_load_no_shaping_model_onto_generic_env(tmp_path):
    from sb3_mprs.envs import parallel_env
    from sb3_mprs.vec_env import pettingzoo_to_vec_env

    model = MPRSPPO("MlpPolicy", tiny_env(), shaping="none", seed=0, **TINY)
    model.save(tmp_path / "m.zip")
    generic = pettingzoo_to_vec_env(lambda: parallel_env("2v3", grid_size=8, max_steps=30), n_envs=1)
    loaded = MPRSPPO.load(tmp_path / "m.zip", env=generic)
    assert not loaded.shaping.enabled
    loaded.learn(32)


def test_continued_learn_keeps_cached_potential_of_the_current_state():
    """Dynamic PBRS across learn() calls: the current state's potential is the one cached with the old weights."""
    env = make_vec_env("2v3", n_envs=2, seed=1, grid_size=6, max_steps=200, find_reward=0.0, prior_reward_scale=0.0)
    shaping = ShapingConfig(warmup_rollouts=0, adaptive=False, scale=2.0)
    model = MPRSPPO("MlpPolicy", env, shaping=shaping, gamma=0.9, seed=0, **TINY)
    model.learn(16 * 4)
    cache = model._shaping_cache
    assert cache is not None and cache.obs is model._last_obs
    cached_obs, cached = cache.obs, cache.fused
    model.fusion_state.alpha = np.array([5.0, 1.0, 1.0])  # new weights from now on
    rec = Recorder()
    model.learn(16 * 4, callback=rec, reset_num_timesteps=False)
    assert rec.first_states is not None and np.array_equal(rec.first_states, cached_obs["state"])
    layout = StateLayout.from_config(env.config)
    d = layout.decode(rec.steps[0]["states"][:: env.n_agents])
    phi = compute_potentials(d.uav_positions, d.beliefs, c0=1.0, steepness=10.0, centre=0.3, support_threshold=0.005)
    w_new = model.fusion_state.weights
    first = rec.steps[0]
    for c in range(env.n_copies):
        if first["dones"][c * env.n_agents]:
            continue
        expected = 2.0 * (0.9 * phi[c] @ w_new - cached[c])  # old state's potential: the cached one
        assert first["rewards"][c * env.n_agents] == pytest.approx(expected, abs=1e-5)


class BaseRewards(VecEnvWrapper):
    """Keeps the env's own (base) rewards of every step, before any callback sees them."""

    def __init__(self, venv):
        super().__init__(venv)
        self.rewards = []

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.rewards.append(rewards.copy())
        return obs, rewards, dones, infos


class RolloutRecorder(Recorder):
    """Also records each step's start states, each rollout's weights, buffer and fusion state."""

    def __init__(self):
        super().__init__()
        self.rollouts = []

    def _on_rollout_start(self):
        state = self.model.fusion_state
        self.rollouts.append(
            dict(
                steps_from=len(self.steps),
                alpha_before=state.alpha.copy(),
                active=state.warmup_done(self.model.shaping),
            )
        )

    def _on_step(self):
        super()._on_step()
        self.steps[-1]["start_states"] = np.array(self.model._last_obs["state"])  # s (the obs the step acted on)
        return True

    def _on_rollout_end(self):
        buf, state = self.model.rollout_buffer, self.model.fusion_state
        self.rollouts[-1].update(
            rewards=buf.rewards.copy(),
            values=buf.values.copy(),
            episode_starts=buf.episode_starts.copy(),
            advantages=buf.advantages.copy(),
            alpha_after=state.alpha.copy(),
            last_values=self.locals["values"].cpu().numpy().ravel(),
            dones=np.asarray(self.locals["dones"], dtype=np.float32),
        )


@pytest.mark.parametrize("numba_flag", ["1", "0"], ids=["compiled-potentials", "numpy-potentials"])
def test_shaping_terms_and_weights_match_an_independent_recomputation(numba_flag, monkeypatch):
    """Pins the callback's results: rewards and weights recomputed from the potentials, the fusion functions and GAE.

    A seeded run (2v3, 2 copies, warm-up of 1 rollout, 4 rollouts, then 2 more in a second ``learn()``) with
    terminations and truncations.  Each step's buffer reward must be, bit for bit, the env's base reward plus
    ``k (gamma Phi(s') - Phi(s))`` with ``Phi(s')`` fused with the rollout's weights and ``Phi(s)`` the value
    fused when ``s`` was reached (0 in the warm-up), carried across rollouts and across the two ``learn()`` calls;
    ``Phi(s') = 0`` on termination and the terminal observation's on truncation.  The Dirichlet parameters must
    follow Algorithm 1 on the fields of the start states and the base-reward GAE (written out in ``_gae``).
    The reference decodes the states and calls ``compute_potentials``; the callback does so too with
    ``SB3_MPRS_NUMBA=0``, and otherwise reads them with its compiled kernel (where numba is installed).
    """
    monkeypatch.setenv("SB3_MPRS_NUMBA", numba_flag)
    env = BaseRewards(make_vec_env("2v3", n_envs=2, seed=5, grid_size=5, n_targets=2, max_steps=8))
    shaping = PRESETS["mprs"][0].replace(warmup_rollouts=1)
    model = MPRSPPO("MlpPolicy", env, shaping=shaping, seed=0, **TINY)
    rec = RolloutRecorder()
    model.learn(16 * 4 * 4, callback=rec)
    model.learn(16 * 4 * 2, callback=rec, reset_num_timesteps=False)
    assert len(rec.rollouts) == 6 and len(env.rewards) == len(rec.steps) == 6 * 16

    layout, n, k, gamma = StateLayout.from_config(env.config), env.n_agents, shaping.scale, model.gamma

    def fields(states):
        d = layout.decode(states)
        return compute_potentials(
            d.uav_positions,
            d.beliefs,
            c0=shaping.c0,
            steepness=shaping.steepness,
            centre=shaping.centre,
            support_threshold=shaping.support_threshold,
        )

    fused_prev = np.zeros(env.n_copies)  # Phi of each copy's current state: 0 for states reached in the warm-up
    kinds = {"terminated": 0, "truncated": 0}
    alpha = np.full(3, shaping.alpha_init)
    for r, roll in enumerate(rec.rollouts):
        np.testing.assert_array_equal(roll["alpha_before"], alpha)
        weights = dirichlet_mean(alpha)
        steps = rec.steps[roll["steps_from"] : roll["steps_from"] + 16]
        assert roll["active"] == (r >= 1)
        terms, phis = [], []
        for t, step in enumerate(steps):
            base = env.rewards[roll["steps_from"] + t]
            if not roll["active"]:
                np.testing.assert_array_equal(step["rewards"], base)
                continue
            phis.append(fields(step["start_states"][::n]))
            phi_next = fields(step["states"][::n])
            phi_target = phi_next.copy()
            for c in np.flatnonzero(step["dones"][::n]):
                truncated = step["truncated"][c * n]
                kinds["truncated" if truncated else "terminated"] += 1
                phi_target[c] = fields(step["terminal"][c * n][None])[0] if truncated else 0.0
            term = shaping_reward(fused_prev, fused_potential(phi_target, weights), None, gamma=gamma, scale=k)
            # the same number as the shaping term written out over the fields
            np.testing.assert_allclose(term, k * (gamma * phi_target @ weights - fused_prev), rtol=0, atol=1e-12)
            np.testing.assert_array_equal(step["rewards"], base + np.repeat(term, n).astype(np.float32))
            terms.append(term)
            fused_prev = fused_potential(phi_next, weights)
        if roll["active"]:  # Algorithm 1 on the base-reward advantages (the default reading)
            shaping_terms = np.repeat(np.asarray(terms), n, axis=1).astype(np.float32)
            advantages = _gae(
                roll["rewards"] - shaping_terms,
                roll["values"],
                roll["episode_starts"],
                roll["last_values"],
                roll["dones"],
                gamma,
                model.gae_lambda,
            )
            alpha, _ = fusion_update(
                alpha, np.repeat(np.asarray(phis), n, axis=1).reshape(-1, 3), advantages.reshape(-1), shaping.eta
            )
        np.testing.assert_allclose(roll["alpha_after"], alpha, rtol=1e-6)
        alpha = roll["alpha_after"]  # carry the callback's own alpha: the comparison is per update
    assert kinds["terminated"] >= 1 and kinds["truncated"] >= 1, kinds
    assert model.fusion_state.updates >= 1  # the weights moved, so Phi(s) and Phi(s') used different weights


def test_learn_accepts_a_plain_function_callback():
    """SB3 takes ``callback=f(locals, globals) -> bool``; learn() wraps it beside the shaping callback."""
    calls = []

    def count(locals_, globals_):
        calls.append(locals_["n_steps"])
        return len(calls) < 20  # False stops training, as with SB3

    model = MPRSPPO("MlpPolicy", tiny_env(), shaping="no_warmup", seed=0, **TINY)
    model.learn(16 * 4 * 3, callback=count)
    assert len(calls) == 20 and model.num_timesteps == 20 * 4


def test_shaping_callback_needs_an_mprsppo_model():
    from sb3_mprs.shaping.callback import FusionShapingCallback, FusionState

    env = tiny_env()
    model = PPO(CentralisedCriticPolicy, env, **TINY)
    shaping = ShapingConfig()
    callback = FusionShapingCallback(
        shaping, FusionState.initial(shaping), gamma=model.gamma, layout=StateLayout.from_config(env.config)
    )
    with pytest.raises(TypeError, match="FusionShapingCallback shapes the rewards of an MPRSPPO model.*got PPO"):
        model.learn(64, callback=callback)


def test_shaping_package_never_imports_the_algorithm():
    """The shaping callback gets its collaborators in ``__init__``: no module of sb3_mprs.shaping imports
    sb3_mprs.mprs_ppo, not even inside a function or under TYPE_CHECKING (no import cycle)."""
    import ast
    from pathlib import Path

    import sb3_mprs.shaping

    for path in Path(sb3_mprs.shaping.__file__).parent.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            assert not any(n == "sb3_mprs.mprs_ppo" or n.startswith("sb3_mprs.mprs_ppo.") for n in names), path


def test_potential_cache_is_set_between_learn_calls_only():
    model = MPRSPPO("MlpPolicy", tiny_env(), shaping="no_warmup", seed=0, **TINY)
    assert model.potential_cache() is None  # before the first learn()
    seen = []

    class Inside(BaseCallback):  # at a rollout boundary, as the checkpoints read them
        def _on_rollout_start(self):
            seen.append((model.potential_cache(), model._last_obs))
            with pytest.raises(RuntimeError, match="inside learn"):
                model.set_potential_cache(None)

        def _on_step(self):
            return True

    model.learn(64, callback=Inside())
    assert seen and all(cache is not None and cache.obs is obs for cache, obs in seen)
    cache = model.potential_cache()
    assert cache is not None and cache.obs is model._last_obs
    model.set_potential_cache(None)
    assert model.potential_cache() is None
