"""The learner's input readers: running feature normalisation, the map encoder, the residual action prior,
the warm start from a planner, and SB3's VecNormalize beside the shaping."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecNormalize

from sb3_mprs import MPRSPPO, make_vec_env
from sb3_mprs.baselines import GreedyBeliefPolicy
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.kinematics import N_ACTIONS
from sb3_mprs.envs.state import LocalLayout
from sb3_mprs.experiments import RunSpec
from sb3_mprs.mprs_ppo.defaults import DEFAULT_ACTION_PRIOR, LEGACY, learner_defaults
from sb3_mprs.mprs_ppo.warm_start import WarmStartConfig, behaviour_clone, collect_demonstrations
from sb3_mprs.torch_layers import MapEncoderExtractor, RunningNormalizer, prior_scores

th.set_num_threads(1)

ROOT = Path(__file__).resolve().parents[1]
TINY = dict(n_steps=16, batch_size=64, n_epochs=2)


def tiny_env(n_envs: int = 2, seed: int = 0, **overrides):
    overrides.setdefault("grid_size", 8)
    overrides.setdefault("max_steps", 30)
    return make_vec_env("2v3", n_envs=n_envs, seed=seed, **overrides)


# ------------------------------------------------------------------ RunningNormalizer
def test_running_normalizer_merges_batches_into_the_statistics_of_their_union():
    rng = np.random.default_rng(0)
    parts = [rng.normal(3.0, 2.0, size=(n, 4)) for n in (5, 17, 1, 40)]
    norm = RunningNormalizer(4)
    for part in parts:
        norm.update(th.as_tensor(part))
    union = np.concatenate(parts)
    np.testing.assert_allclose(norm.mean.numpy(), union.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(norm.var.numpy(), union.var(axis=0), rtol=1e-12)
    assert float(norm.count) == len(union)
    x = th.as_tensor(union[:3], dtype=th.float32)
    expected = (union[:3] - union.mean(0)) / np.sqrt(union.var(0) + 1e-8)
    np.testing.assert_allclose(norm(x).numpy(), expected, rtol=1e-5)


def test_running_normalizer_is_the_identity_before_any_update_and_clips():
    norm = RunningNormalizer(3, clip=2.0)
    x = th.tensor([[0.5, -1.0, 7.0]])
    assert th.allclose(norm(x), th.tensor([[0.5, -1.0, 2.0]]))


def test_running_normalizer_per_channel_root_mean_square_keeps_zero():
    norm = RunningNormalizer(2, center=False, channel_dim=1, clip=1e6)
    maps = th.zeros(3, 2, 4, 4)
    maps[:, 0] = 2.0  # channel 0: every pixel 2 -> rms 2
    maps[:, 1, 0, 0] = 4.0  # channel 1: one pixel in 16 is 4 -> rms 1
    norm.update(maps)
    out = norm(maps)
    assert th.allclose(out[:, 0], th.ones(3, 4, 4), atol=1e-6)
    assert th.allclose(out[:, 1, 0, 0], th.full((3,), 4.0), atol=1e-6)
    assert float(out[:, 1, 1, 1].abs().max()) == 0.0


INF = float("inf")


@pytest.mark.parametrize(
    "bad",
    [
        th.zeros(0, 3),
        th.zeros(4, 2),
        th.tensor([[0.0, float("nan"), 1.0]]),
        th.tensor([[0.0, 1.0, 1.0], [0.0, INF, 1.0]]),
        th.tensor([[-INF, 1.0, 1.0], [0.0, 2.0, 1.0]]),
        th.tensor([[INF, 1.0, 1.0], [-INF, 2.0, 1.0]]),  # a column whose mean is NaN
        th.tensor([[1e300, 0.0, 0.0], [-1e300, 0.0, 0.0]], dtype=th.float64),  # finite, but the variance overflows
    ],
)
def test_running_normalizer_rejects_empty_misshapen_and_non_finite_batches_and_keeps_its_statistics(bad):
    norm = RunningNormalizer(3)
    norm.update(th.tensor([[1.0, 2.0, 3.0], [3.0, 2.0, 1.0]]))
    before = {name: buffer.clone() for name, buffer in norm.named_buffers()}
    with pytest.raises(ValueError, match="RunningNormalizer"):
        norm.update(bad)
    for name, buffer in norm.named_buffers():
        assert th.equal(buffer, before[name]), name


# ------------------------------------------------------------------ feature_norm in MPRSPPO
def test_feature_norm_statistics_follow_every_rollout_and_survive_save_load(tmp_path):
    env = tiny_env()
    model = MPRSPPO("MlpPolicy", env, shaping="none", seed=0, feature_norm=True, **TINY)
    model.learn(3 * 16 * env.num_envs)
    actor_norm = model.policy.pi_features_extractor.normalizer
    critic_norm = model.policy.vf_features_extractor.normalizer
    assert float(actor_norm.count) == float(critic_norm.count) == 3 * 16 * env.num_envs
    # the actor's statistics are those of every local observation in the three rollouts: the last one's
    # observations are the buffer's, and their mean lies within the running mean's reach
    assert not th.allclose(actor_norm.var, th.ones_like(actor_norm.var))
    model.save(tmp_path / "m.zip")
    loaded = MPRSPPO.load(tmp_path / "m.zip", env=env)
    assert th.equal(loaded.policy.pi_features_extractor.normalizer.mean, actor_norm.mean)
    obs = env.reset()
    assert np.array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])


def test_feature_norm_off_builds_the_legacy_policy_exactly():
    env = tiny_env()
    model = MPRSPPO("MlpPolicy", env, shaping="none", seed=0, **LEGACY, **TINY)
    assert model.policy.pi_features_extractor.normalizer is None
    assert not any("normalizer" in k for k in model.policy.state_dict())


# ------------------------------------------------------------------ map encoder
def test_map_encoder_window_is_centred_on_the_uav_and_marks_the_grid():
    env = tiny_env()
    g = env.config.grid_size
    layout = LocalLayout.from_config(env.config)
    cov = layout.blocks["coverage"]
    extractor = MapEncoderExtractor(
        env.observation_space, map_block=(cov.start, cov.stop), grid_size=g, position=(0, 1), normalize=False
    )
    x = th.zeros(1, layout.size)
    uav, mass = (2, 5), (6, 1)
    x[0, 0], x[0, 1] = uav[0] / (g - 1), uav[1] / (g - 1)
    x[0, cov.start + mass[0] * g + mass[1]] = 1.0
    maps, _ = extractor._split(x)
    window = extractor._window(maps, x)[0]
    assert window.shape == (2, 2 * g - 1, 2 * g - 1)
    hot = th.nonzero(window[0])
    assert hot.tolist() == [[g - 1 + mass[0] - uav[0], g - 1 + mass[1] - uav[1]]]
    assert float(window[1].sum()) == g * g  # the inside-the-grid channel holds every cell once
    assert float(window[1, g - 1, g - 1]) == 1.0  # the UAV's own cell is the centre


def test_map_encoder_window_is_each_samples_slice_of_the_padded_maps():
    # the window against the definition, sample by sample: the maps and a channel of ones padded by G-1 zeros on
    # each side, sliced at the UAV's cell; every cell of the grid, random map values, bit for bit
    env = tiny_env(local_obs="paper")
    g = env.config.grid_size
    layout = LocalLayout.from_config(env.config)
    beliefs, position = layout.blocks["beliefs"], layout.blocks["position"].start
    extractor = MapEncoderExtractor(
        env.observation_space,
        map_block=(beliefs.start, beliefs.stop),
        grid_size=g,
        position=(position, position + 1),
        normalize=False,
    )
    cells = [(r, c) for r in range(g) for c in range(g)]
    x = th.rand(len(cells), layout.size, generator=th.Generator().manual_seed(0))
    x[:, position] = th.tensor([r for r, _ in cells]) / (g - 1)
    x[:, position + 1] = th.tensor([c for _, c in cells]) / (g - 1)
    maps, _ = extractor._split(x)
    window = extractor._window(maps, x)
    assert window.shape == (len(cells), maps.shape[1] + 1, 2 * g - 1, 2 * g - 1)
    assert window.is_contiguous(memory_format=th.channels_last)
    padded = th.nn.functional.pad(th.cat([maps, th.ones_like(maps[:, :1])], dim=1), (g - 1,) * 4)
    for i, (r, c) in enumerate(cells):
        assert th.equal(window[i], padded[i, :, r : r + 2 * g - 1, c : c + 2 * g - 1])


def test_map_encoder_reads_paper_observations_and_rejects_a_bad_layout():
    env = tiny_env(local_obs="paper")
    model = MPRSPPO("MlpPolicy", env, shaping="none", seed=0, feature_norm=True, features_extractor="map", **TINY)
    extractor = model.policy.pi_features_extractor
    assert isinstance(extractor, MapEncoderExtractor) and extractor.n_maps == env.config.n_targets
    model.learn(16 * env.num_envs)
    with pytest.raises(ValueError, match="whole maps"):
        MapEncoderExtractor(env.observation_space, map_block=(10, 20), grid_size=8)
    with pytest.raises(ValueError, match="map_block"):
        MapEncoderExtractor(env.observation_space)


def test_unknown_features_extractor_names_the_allowed_ones():
    with pytest.raises(ValueError, match=r"features_extractor must be one of \['flatten', 'map'\], got 'cnn'"):
        MPRSPPO("MlpPolicy", tiny_env(), shaping="none", features_extractor="cnn")


# ------------------------------------------------------------------ residual prior
def test_untrained_prior_policy_is_the_softmax_of_the_lookahead_z_scores():
    env = tiny_env()
    beta = 2.0
    model = MPRSPPO("MlpPolicy", env, shaping="none", seed=0, feature_norm=True, action_prior=beta, **TINY)
    obs = env.reset()
    look = LocalLayout.from_config(env.config).blocks["lookahead"]
    mass = look.start + N_ACTIONS  # the lookahead's second row: coverage mass around each action's next cell
    scores = th.as_tensor(obs["local"][:, mass : mass + N_ACTIONS])
    centred = scores - scores.mean(1, keepdim=True)
    z = centred / (centred.pow(2).mean(1, keepdim=True).sqrt() + 1e-6)
    with th.no_grad():
        dist = model.policy.get_distribution({k: th.as_tensor(v) for k, v in obs.items()})
    np.testing.assert_allclose(dist.distribution.probs.numpy(), th.softmax(beta * z, 1).numpy(), rtol=1e-5, atol=1e-6)
    # deterministic acting is the one-step rule: the action with the most mass around its next cell (first on ties)
    assert np.array_equal(model.predict(obs, deterministic=True)[0], scores.numpy().argmax(axis=1))
    model.learn(16 * env.num_envs)  # and PPO trains the residual
    assert float(model.policy.action_net.linear.weight.detach().abs().sum()) > 0


def test_prior_scores_of_a_constant_row_are_zero():
    x = th.tensor([[1.0, 1.0, 1.0, 0.0], [0.0, 1.0, 2.0, 0.0]])
    out = prior_scores(x, (0, 3))
    assert th.equal(out[0], th.zeros(3))
    assert th.allclose(out[1], th.tensor([-1.0, 0.0, 1.0]) * np.sqrt(1.5), atol=1e-4)


@pytest.mark.parametrize("value", [-1.0, float("nan")])
def test_prior_rejects_negative_or_nan_beta(value):
    with pytest.raises(ValueError, match="action_prior"):
        MPRSPPO("MlpPolicy", tiny_env(), shaping="none", action_prior=value)


def test_prior_on_the_paper_observation_is_refused():
    with pytest.raises(ValueError, match="action_prior=1.0 reads the lookahead block"):
        MPRSPPO("MlpPolicy", tiny_env(local_obs="paper"), shaping="none", action_prior=1.0)


# ------------------------------------------------------------------ export
@pytest.mark.parametrize("kwargs", [dict(action_prior=2.0), dict(features_extractor="map")])
def test_exported_actor_carries_normaliser_encoder_and_prior(tmp_path, kwargs):
    pytest.importorskip("onnxruntime")
    from sb3_mprs.deploy import export_actor, load_actor

    env = make_vec_env("4v6", n_envs=2, seed=0)
    model = MPRSPPO("MlpPolicy", env, shaping="none", seed=0, feature_norm=True, **{**TINY, **kwargs})
    model.learn(2 * 16 * env.num_envs)
    obs = env.reset()
    expected = model.predict(obs, deterministic=True)[0]
    for fmt in ("torchscript", "onnx"):
        actor = load_actor(export_actor(model, tmp_path / f"actor.{fmt}", format=fmt, config="4v6"))
        assert np.array_equal(actor.predict(obs["local"])[0], expected), fmt


# ------------------------------------------------------------------ warm start
def test_behaviour_cloning_fits_the_planner_and_counts_its_steps(tmp_path):
    env = tiny_env(n_envs=4)
    planner = GreedyBeliefPolicy(env.config)
    model = MPRSPPO(
        "MlpPolicy",
        env,
        shaping="none",
        seed=0,
        feature_norm=True,
        warm_start=planner,
        warm_start_kwargs=dict(steps=2000, epochs=20, critic_rollouts=1, decay_steps=10_000),
        **TINY,
    )
    model.set_logger(configure(str(tmp_path), ["csv"]))
    rollout = 16 * env.num_envs
    model.learn(2000 + 2 * rollout)
    assert model._warm_started and model._warm_start_end == 2000  # 2000 agent-steps = 250 VecEnv steps of 8 slots
    assert model.num_timesteps == 2000 + 2 * rollout  # the demonstrations counted in the budget
    # the clone agrees with the planner on fresh states far more often than chance (1/5)
    obs, actions, _ = collect_demonstrations(tiny_env(n_envs=4, seed=7), planner, 400)
    with th.no_grad():
        dist = model.policy.get_distribution({k: th.as_tensor(v) for k, v in obs.items()})
    agreement = float((dist.get_actions(deterministic=True).numpy() == actions).mean())
    assert agreement > 0.5


def test_critic_only_updates_leave_the_actor_unchanged():
    env = tiny_env(n_envs=2)
    model = MPRSPPO(
        "MlpPolicy",
        env,
        shaping="none",
        seed=0,
        warm_start=GreedyBeliefPolicy(env.config),
        warm_start_kwargs=dict(steps=64, epochs=1, critic_rollouts=2),
        **TINY,
    )
    rollout = 16 * env.num_envs
    state: dict[str, dict[str, th.Tensor]] = {}

    def actor_state():  # the actor's weights (its input statistics, buffers, follow the data as in any update)
        params = model.policy.named_parameters()
        return {k: v.detach().clone() for k, v in params if "value" not in k and "vf_" not in k}

    from stable_baselines3.common.callbacks import BaseCallback

    class AfterBC(BaseCallback):
        def _on_training_start(self):
            state["cloned"] = actor_state()

        def _on_step(self):
            return True

    model.learn(64 + 2 * rollout, callback=AfterBC())
    frozen = actor_state()
    for k, v in state["cloned"].items():
        assert th.equal(v, frozen[k]), k
    model.learn(rollout, reset_num_timesteps=False)  # the third update moves the actor
    assert any(not th.equal(v, actor_state()[k]) for k, v in frozen.items())


def test_warm_start_bad_inputs_are_named():
    env = tiny_env()
    with pytest.raises(ValueError, match="WarmStartConfig.steps"):
        WarmStartConfig.build({"steps": 0})
    with pytest.raises(ValueError, match="unknown key"):
        WarmStartConfig.build({"stepz": 10})
    short = MPRSPPO("MlpPolicy", env, shaping="none", warm_start=GreedyBeliefPolicy(env.config), **TINY)
    with pytest.raises(ValueError, match=r"warm_start_kwargs\['steps'\]=100000 agent-steps"):
        short.learn(5000)
    with pytest.raises(TypeError, match="warm_start must be None or a planner"):
        MPRSPPO("MlpPolicy", env, shaping="none", warm_start="greedy")
    paper = tiny_env(local_obs="paper")
    model = MPRSPPO(
        "MlpPolicy", paper, shaping="none", warm_start=GreedyBeliefPolicy(env.config), warm_start_kwargs={"steps": 8}
    )
    with pytest.raises(ValueError, match="cannot read this env's local observations"):
        model.learn(64)
    with pytest.raises(ValueError, match="warm_start"):
        RunSpec("none", "4v6", 0, 1000, 0, 1, algo_overrides={"warm_start": "oracle"})
    with pytest.raises(ValueError, match="local_obs='paper'"):
        RunSpec(
            "none", "4v6", 0, 1000, 0, 1, algo_overrides={"warm_start": "greedy"}, env_overrides={"local_obs": "paper"}
        )


def test_behaviour_clone_reports_accuracy_on_its_demonstrations():
    env = tiny_env(n_envs=4)
    planner = GreedyBeliefPolicy(env.config)
    obs, actions, steps = collect_demonstrations(env, planner, 1000)
    assert steps == len(actions) >= 1000 and steps % env.num_envs == 0
    model = MPRSPPO("MlpPolicy", env, shaping="none", seed=0, feature_norm=True, **TINY)
    stats = behaviour_clone(model.policy, obs, actions, WarmStartConfig(steps=steps, epochs=30), seed=0)
    assert stats["bc/accuracy"] > 0.6 and np.isfinite(stats["bc/loss"])
    assert float(model.policy.pi_features_extractor.normalizer.count) == steps


# ------------------------------------------------------------------ run ids
def test_the_legacy_learner_spelled_out_names_the_runs_made_before_the_new_defaults():
    folder = ROOT / "results" / "calibrated_3m" / "runs" / "none-4v6-s0-0a739ff3f0"  # a finished MAPPO run
    stored = json.loads((folder / "spec.json").read_text(encoding="utf-8"))
    stored.pop("resolved")
    assert RunSpec.from_dict(stored).run_id != folder.name  # today's defaults are another learner
    legacy = dict(LEGACY, features_extractor="flatten", warm_start=None)
    spec = RunSpec.from_dict({**stored, "algo_overrides": legacy})
    assert spec.run_id == folder.name
    assert RunSpec.from_dict(spec.to_dict()) == spec  # spec.json keeps what was asked


def test_defaults_follow_the_observation_and_are_recorded_in_the_spec():
    rich, paper = SearchConfig(), SearchConfig(local_obs="paper")
    assert learner_defaults(None, None, "flatten", rich) == (True, DEFAULT_ACTION_PRIOR)
    assert learner_defaults(None, None, "flatten", paper) == (False, 0.0)  # the flat MLP over maps: no norm
    assert learner_defaults(None, None, "map", paper) == (True, 0.0)
    assert learner_defaults(None, None, "flatten", None) == (True, 0.0)  # a foreign env: no lookahead to read
    assert learner_defaults(False, 0.5, "flatten", rich) == (False, 0.5)  # given values win
    with pytest.raises(TypeError, match="feature_norm"):
        learner_defaults(1, None, "flatten", rich)
    with pytest.raises(ValueError, match="action_prior"):
        learner_defaults(None, -1.0, "flatten", rich)
    algo = RunSpec("none", "4v6", 0, 1000, 0, 1).resolved()["algo_kwargs"]
    assert (algo["feature_norm"], algo["action_prior"]) == (True, DEFAULT_ACTION_PRIOR)
    paper_algo = RunSpec("none", "4v6", 0, 1000, 0, 1, env_overrides={"local_obs": "paper"}).resolved()["algo_kwargs"]
    assert "feature_norm" not in paper_algo and "action_prior" not in paper_algo  # the legacy values: not hashed


def test_default_model_is_the_normalised_prior_learner_and_a_custom_policy_keeps_the_options_off():
    model = MPRSPPO("MlpPolicy", tiny_env(), shaping="none", seed=0, **TINY)
    assert (model.feature_norm, model.action_prior) == (True, DEFAULT_ACTION_PRIOR)
    assert model.policy.pi_features_extractor.normalizer is not None
    assert model.policy.action_prior == DEFAULT_ACTION_PRIOR
    paper = MPRSPPO("MlpPolicy", tiny_env(local_obs="paper"), shaping="none", seed=0, **TINY)
    assert (paper.feature_norm, paper.action_prior) == (False, 0.0)
    assert paper.policy.pi_features_extractor.normalizer is None


# ------------------------------------------------------------------ VecNormalize
@pytest.mark.parametrize("keys", [["local"], None])
def test_shaping_reads_raw_states_under_vec_normalize(keys):
    """The shaping terms under VecNormalize are those of the raw states (before the fix, a normalised
    'state' failed with 'a UAV position in the states is off the grid')."""
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_mprs.envs.state import StateLayout
    from sb3_mprs.shaping.callback import state_potentials

    env = VecNormalize(tiny_env(), norm_obs_keys=keys, norm_reward=False)
    model = MPRSPPO("MlpPolicy", env, shaping="no_warmup", seed=0, **TINY)
    n, layout, checked = env.n_agents, StateLayout.from_config(env.config), []

    class Check(BaseCallback):  # runs after the shaping callback, within the first rollout (uniform weights)
        def _on_training_start(self):
            self.prev = np.array(env.get_original_obs()["state"][::n])

        def _on_step(self):
            now = np.array(env.get_original_obs()["state"][::n])
            term = self.model._shaping_callback._rollout_shaping[-1]
            phi = [state_potentials(s, layout, model.shaping).mean(axis=1) for s in (self.prev, now)]
            expected = model.shaping.scale * (model.gamma * phi[1] - phi[0])
            live = ~self.locals["dones"][::n]
            np.testing.assert_allclose(term[live], expected[live], rtol=1e-5, atol=1e-6)
            checked.append(int(live.sum()))
            self.prev = now
            return True

    model.learn(16 * env.num_envs, callback=Check())
    assert sum(checked) > 0


def test_extractor_names_of_the_spec_are_the_registry_s():
    from sb3_mprs.experiments.spec import FEATURES_EXTRACTOR_NAMES
    from sb3_mprs.torch_layers import FEATURES_EXTRACTORS

    assert tuple(FEATURES_EXTRACTORS) == FEATURES_EXTRACTOR_NAMES
    with pytest.raises(ValueError, match="features_extractor"):
        RunSpec("none", "4v6", 0, 1000, 0, 1, algo_overrides={"features_extractor": "cnn"})


@pytest.mark.parametrize(
    "algo, message",
    [
        ("feature_norm=1", "--algo feature_norm must be a bool"),
        ("action_prior=-1", "--algo action_prior must be"),
        ("features_extractor=cnn", "--algo features_extractor must be one of"),
        ("warm_start=oracle", "--algo warm_start must be one of"),
    ],
)
def test_cli_rejects_bad_learner_options(tmp_path, capsys, algo, message):
    from sb3_mprs.cli import main

    code = main(["train", "--method", "none", "--budget", "100", "--out-dir", str(tmp_path), "--algo", algo])
    assert code == 2
    assert message in capsys.readouterr().err
