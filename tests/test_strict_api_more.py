"""More of the Python API as strict as the command line (issue 28).

- ``policy_kwargs`` sub-objects are checked, not only their types: ``optimizer_kwargs`` (no ``lr``: that is
  ``learning_rate``; Adam's keys and ranges), ``features_extractor_kwargs`` (the extractor's keys), ``prior_block``
  (inside the actor's entry, one score per action), by ``MPRSPPO``, ``RunSpec`` and ``sb3-mprs train --algo``
  alike, before anything is built or written;
- ``learn(log_interval=...)``, ``predict`` of a dict with other keys, and learning-rate / clip-range schedules
  that return a bad value later in training are refused with a ``ValueError`` naming the argument.
"""

from __future__ import annotations

import inspect
import re

import numpy as np
import pytest
import torch as th

from sb3_mprs import MPRSPPO, make_vec_env
from sb3_mprs.cli import main
from sb3_mprs.experiments.spec import RunSpec
from sb3_mprs.mprs_ppo.arguments import ADAM_CHECKS, EXTRACTOR_KWARGS
from sb3_mprs.torch_layers import FEATURES_EXTRACTORS

th.set_num_threads(1)

TINY = dict(n_steps=16, batch_size=32, n_epochs=1)
WORLD = dict(grid_size=6, max_steps=20)
PRIOR = [19, 24]  # the lookahead's second row in 2v3 on a 6x6 grid (the block MPRSPPO fills itself)


def tiny_env(n_envs: int = 1):
    return make_vec_env("2v3", n_envs=n_envs, seed=0, **WORLD)


def tiny_model(**kwargs) -> MPRSPPO:
    return MPRSPPO("MlpPolicy", tiny_env(), shaping="none", seed=0, device="cpu", **{**TINY, **kwargs})


# ------------------------------------------------------------------------------ policy_kwargs (Q2)
BAD_POLICY_KWARGS = [
    ({"optimizer_kwargs": {"lr": -1}}, ValueError, r"\['optimizer_kwargs'\]\['lr'\].*learning_rate"),
    ({"optimizer_kwargs": {"bogus": 1}}, ValueError, r"unknown key\(s\) \['bogus'\] of Adam; allowed: \['amsgrad'"),
    ({"optimizer_kwargs": {"betas": [0.9, 1.5]}}, ValueError, r"\['betas'\]\[1\] must be a finite number in \[0.0"),
    ({"optimizer_kwargs": {"eps": -1.0}}, ValueError, r"\['eps'\] must be a finite number in \[0.0, inf\)"),
    (
        {"features_extractor_kwargs": {"bogus": 1}},
        ValueError,
        r"\['features_extractor_kwargs'\]: unknown key\(s\) \['bogus'\].*allowed: \['key', 'normalize', 'prior_",
    ),
    ({"prior_block": [40, 2], "action_prior": 2.0}, ValueError, r"0 <= start < stop <= .*got \[40, 2\]"),
    ({"prior_block": [0, 100000], "action_prior": 2.0}, ValueError, r"stop <= 62 and stop - start = 5.*100000"),
    ({"prior_block": [0, 3], "action_prior": 2.0}, ValueError, r"stop - start = 5 \(one score per action\)"),
    ({"prior_block": [0, "a"]}, TypeError, r"two ints"),
]


@pytest.mark.parametrize(("policy_kwargs", "error", "match"), BAD_POLICY_KWARGS)
def test_mprs_ppo_refuses_policy_kwargs_the_policy_cannot_build(policy_kwargs, error, match):
    with pytest.raises(error, match=r"policy_kwargs\[?.*" + match):
        tiny_model(policy_kwargs=policy_kwargs)


@pytest.mark.parametrize(("policy_kwargs", "error", "match"), BAD_POLICY_KWARGS)
def test_run_spec_refuses_the_same_policy_kwargs(policy_kwargs, error, match):
    with pytest.raises(error, match=r"RunSpec.algo_overrides\['policy_kwargs'\].*" + match):
        RunSpec("none", "2v3", 0, 1000, 0, 1, env_overrides=WORLD, algo_overrides={"policy_kwargs": policy_kwargs})


def test_the_map_extractor_refuses_a_key_it_does_not_take():
    with pytest.raises(ValueError, match=r"of the features extractor MapEncoderExtractor; allowed: \['channels'"):
        tiny_model(features_extractor="map", policy_kwargs={"features_extractor_kwargs": {"bogus": 1}})
    with pytest.raises(ValueError, match=r"features extractor map; allowed: \['channels'"):
        RunSpec(
            "none",
            "2v3",
            0,
            1000,
            0,
            1,
            env_overrides=WORLD,
            algo_overrides={"features_extractor": "map", "policy_kwargs": {"features_extractor_kwargs": {"x": 1}}},
        )


def test_good_policy_kwargs_still_build():
    model = tiny_model(policy_kwargs={"prior_block": PRIOR, "action_prior": 2.0, "optimizer_kwargs": {"eps": 1e-5}})
    assert model.policy.prior_block == tuple(PRIOR)
    assert model.policy.optimizer.defaults["eps"] == 1e-5
    sgd = tiny_model(policy_kwargs={"optimizer_class": th.optim.SGD, "optimizer_kwargs": {"momentum": 0.9}})
    assert isinstance(sgd.policy.optimizer, th.optim.SGD)
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['betas'\] of SGD; allowed: \["):
        tiny_model(policy_kwargs={"optimizer_class": th.optim.SGD, "optimizer_kwargs": {"betas": [0.9, 0.99]}})
    RunSpec("none", "2v3", 0, 1000, 0, 1, env_overrides=WORLD, algo_overrides={"policy_kwargs": {"prior_block": PRIOR}})


def test_the_torch_free_tables_are_the_signatures_of_adam_and_the_extractors():
    assert set(ADAM_CHECKS) == set(inspect.signature(th.optim.Adam).parameters) - {"params", "lr"}
    assert set(EXTRACTOR_KWARGS) == set(FEATURES_EXTRACTORS)
    for name, cls in FEATURES_EXTRACTORS.items():
        assert set(EXTRACTOR_KWARGS[name]) == set(inspect.signature(cls.__init__).parameters) - {
            "self",
            "observation_space",
        }


@pytest.mark.parametrize(
    ("policy_kwargs", "match"),
    [
        ('{"prior_block": [40, 2], "action_prior": 2}', "--algo policy_kwargs.*prior_block.*got \\[40, 2\\]"),
        ('{"prior_block": [0, 100000], "action_prior": 2}', "--algo policy_kwargs.*prior_block.*<= 62"),
        ('{"optimizer_kwargs": {"lr": -1}}', "--algo policy_kwargs\\['optimizer_kwargs'\\]\\['lr'\\].*learning_rate"),
        ('{"features_extractor_kwargs": {"bogus": 1}}', "--algo policy_kwargs.*unknown key\\(s\\) \\['bogus'\\]"),
    ],
)
def test_train_refuses_them_as_a_usage_error_before_writing(policy_kwargs, match, tmp_path, capsys):
    out = tmp_path / "o"
    argv = ["train", "--method", "none", "--scenario", "2v3", "--env", "grid_size=6", "--n-envs", "1"]
    argv += ["--budget", "128", "--no-progress", "--algo", "n_steps=64", "batch_size=64"]
    argv += [f"policy_kwargs={policy_kwargs}", "--out-dir", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert re.search(match, err), err
    assert "--debug" not in err
    assert not out.exists()


# ------------------------------------------------------------------------------ learn / predict / schedules (Q15)
def test_learn_checks_log_interval():
    model = tiny_model()
    for bad, error in ((0, ValueError), (-1, ValueError), (1.5, TypeError), (True, TypeError)):
        with pytest.raises(error, match=r"log_interval must be None or an int in \[1, inf\)"):
            model.learn(64, log_interval=bad)  # 0 was a bare ZeroDivisionError
    assert model.num_timesteps == 0
    assert model.learn(64, log_interval=None).num_timesteps == 64


def test_predict_names_keys_the_policy_does_not_read():
    model = tiny_model()
    obs = tiny_env().reset()
    with pytest.raises(ValueError, match=r"keys \['local', 'state'\] of the observation space.*unexpected: \['extra"):
        model.predict({**obs, "extra": np.zeros(3)}, deterministic=True)  # was a bare KeyError: 'extra'
    with pytest.raises(ValueError, match=r"missing: \['local'\]"):
        model.predict({"state": obs["state"]}, deterministic=True)  # the actor's own input
    # acting never reads the critic's state (decentralised execution): without it, the same actions
    actions = model.predict(obs, deterministic=True)[0]
    assert actions.shape == (2,)
    np.testing.assert_array_equal(model.predict({"local": obs["local"]}, deterministic=True)[0], actions)


@pytest.mark.parametrize(
    ("argument", "schedule"),
    [
        ("learning_rate", lambda p: 3e-4 if p >= 1 else float("nan")),
        ("learning_rate", lambda p: 3e-4 if p >= 1 else -1e-3),
        ("clip_range", lambda p: 0.2 if p >= 1 else float("inf")),
        ("clip_range_vf", lambda p: 0.2 if p >= 1 else 0.0),
    ],
)
def test_a_schedule_is_checked_each_time_it_is_applied(argument, schedule):
    # issue 28: checked at progress 1 only, a NaN learning rate later turned every weight NaN
    model = tiny_model(**{argument: schedule})
    before = [p.detach().clone() for p in model.policy.parameters()]
    with pytest.raises(ValueError, match=rf"{argument}: the schedule returned .* at progress_remaining=0.5 "):
        model.learn(64)
    for old, new in zip(before, model.policy.parameters(), strict=True):
        assert th.isfinite(new).all()
        assert th.equal(old, new)  # refused before the update that would have used it
    good = tiny_model(learning_rate=lambda p: 1e-3 * p + 1e-5, clip_range=lambda p: 0.1 + 0.1 * p)
    assert good.learn(64).num_timesteps == 64


def test_a_key_no_policy_takes_is_refused_but_a_subclass_keeps_its_own():
    from sb3_mprs.policies import CentralisedCriticPolicy

    class WiderPolicy(CentralisedCriticPolicy):
        def __init__(self, *args, extra_width: int = 3, **kwargs):
            self.extra_width = extra_width
            super().__init__(*args, **kwargs)

    with pytest.raises(ValueError, match=r"policy_kwargs: unknown key\(s\) \['bogus'\] of CentralisedCriticPolicy"):
        tiny_model(policy_kwargs={"bogus": 1})  # was SB3's TypeError from the policy's constructor
    env = tiny_env()
    model = MPRSPPO(WiderPolicy, env, shaping="none", seed=0, device="cpu", policy_kwargs={"extra_width": 5}, **TINY)
    assert model.policy.extra_width == 5
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['bogus'\] of WiderPolicy; allowed: \[.*'extra_width'"):
        MPRSPPO(WiderPolicy, env, shaping="none", seed=0, device="cpu", policy_kwargs={"bogus": 1}, **TINY)


def test_shaping_overrides_that_change_nothing_are_refused_by_a_run_and_dropped_by_a_grid():
    """MAPPO's and IPPO's shaping is off: an ``eta`` or a ``scale`` only changed their run ids (runs retrained for
    nothing).  A RunSpec refuses them; a grid hands them only to the runs they act on; turning shaping on acts."""
    from sb3_mprs.experiments import ExperimentSpec, RunSpec
    from sb3_mprs.shaping.config import shaping_takes_effect

    with pytest.raises(ValueError, match=r"RunSpec.shaping_overrides \{'eta': 0.9\} have no effect on method 'none'"):
        RunSpec("none", "2v3", 0, 128, 0, 1, shaping_overrides={"eta": 0.9})
    with pytest.raises(ValueError, match=r"no effect on method 'ippo'"):
        RunSpec("ippo", "2v3", 0, 128, 0, 1, shaping_overrides={"scale": 3.0})
    turned_on = RunSpec("none", "2v3", 0, 128, 0, 1, shaping_overrides={"fields": ["edge"]})
    assert turned_on.shaping_config()[0].enabled
    assert RunSpec("mprs", "2v3", 0, 128, 0, 1, shaping_overrides={"scale": 0.0}).shaping_config()[0].scale == 0.0
    assert shaping_takes_effect("mprs", {"eta": 0.9}) and not shaping_takes_effect("none", {"eta": 0.9})
    assert not shaping_takes_effect("mprs", {}) and not shaping_takes_effect("scanline", {"eta": 0.9})
    grid = {"name": "g", "scenarios": ("2v3",), "seeds": (0,), "budget": 128, "eval_every": 0, "eval_episodes": 1}
    plain = {r.method: r for r in ExperimentSpec(methods=("mprs", "none"), **grid).runs()}
    eta = ExperimentSpec(methods=("mprs", "none"), shaping_overrides={"eta": 0.9}, **grid)
    tuned = {r.method: r for r in eta.runs()}
    assert tuned["none"].run_id == plain["none"].run_id and tuned["none"].shaping_overrides == {}
    assert tuned["mprs"].run_id != plain["mprs"].run_id and tuned["mprs"].shaping_config()[0].eta == 0.9
