"""The one policy protocol and the one episode loop (sb3_mprs.rollout), and torch-free top-level imports."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image, ImageSequence

from sb3_mprs.baselines import GreedyBeliefPolicy, MixedTeamPolicy, RandomPolicy, ScanlinePolicy
from sb3_mprs.envs import make_config, parallel_env
from sb3_mprs.envs.kinematics import N_ACTIONS
from sb3_mprs.evaluation import evaluate
from sb3_mprs.rollout import (
    LocalCallablePolicy,
    Policy,
    as_policy,
    policy_observation,
    predict_actions,
    record_episode,
    run_episode,
)

ROOT = Path(__file__).resolve().parents[1]
CFG = make_config("2v3", max_steps=12)


class Spy:
    """A Policy that records what it is called with and flies straight."""

    def __init__(self) -> None:
        self.calls: list[dict[str, Any]] = []

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        self.calls.append({"observation": observation, "state": state, "deterministic": deterministic})
        return np.zeros(len(observation["local"]), dtype=np.int64), state


# ------------------------------------------------------------------------------- protocol
@pytest.mark.parametrize(
    "build",
    [
        lambda: GreedyBeliefPolicy(CFG),
        lambda: ScanlinePolicy(CFG),
        lambda: RandomPolicy(CFG, seed=0),
        lambda: MixedTeamPolicy(GreedyBeliefPolicy(CFG), 1, CFG, seed=0),
        lambda: LocalCallablePolicy(lambda local: np.zeros(len(local), dtype=np.int64)),
    ],
    ids=["greedy", "scanline", "random", "mixed", "callable"],
)
def test_torch_free_policies_satisfy_the_protocol_and_fly_an_episode(build) -> None:
    policy = build()
    assert isinstance(policy, Policy) and as_policy(policy) is policy
    row = run_episode(parallel_env(CFG), policy, seed=0)
    assert 1 <= row["episode_length"] <= CFG.max_steps


def test_torch_policies_satisfy_the_protocol() -> None:
    """MPRSPPO, SB3's PPO, the cut-out actor and the BenchMARL wrapper all have SB3's predict."""
    import torch as th
    from stable_baselines3 import PPO

    from sb3_mprs import MPRSPPO, make_vec_env
    from sb3_mprs.baselines.benchmarl_bridge import BenchMARLPolicy
    from sb3_mprs.deploy import ExportedActor, LocalActor

    th.set_num_threads(1)
    venv = make_vec_env(CFG, n_envs=1, seed=0)
    mprs = MPRSPPO("MlpPolicy", venv, shaping="none", seed=0, n_steps=16, batch_size=16, device="cpu")
    ppo = PPO("MultiInputPolicy", venv, seed=0, n_steps=16, batch_size=16, device="cpu")
    for policy in (mprs, ppo, LocalActor.from_model(mprs)):
        assert isinstance(policy, Policy) and as_policy(policy) is policy
    assert issubclass(BenchMARLPolicy, Policy) and issubclass(ExportedActor, Policy)
    # the models act on the batch the loop builds (their Dict space needs the zeroed "state")
    env = parallel_env(CFG)
    obs, _ = env.reset(seed=1)
    local = np.stack([obs[a]["local"] for a in env.possible_agents])
    for policy in (mprs, ppo):
        actions = predict_actions(policy, local, env.observation_space(env.possible_agents[0])["state"].shape[0])
        assert actions.shape == (CFG.n_uavs,) and actions.dtype == np.int64
    row = run_episode(env, LocalActor.from_model(mprs), seed=1)
    assert row == evaluate(mprs, CFG, n_episodes=1, seed=1).episodes[0]  # the actor alone acts as the model does


def test_callables_are_adapted_and_other_objects_rejected() -> None:
    def straight(local: np.ndarray) -> np.ndarray:
        return np.zeros(len(local), dtype=np.int64)

    adapted = as_policy(straight)
    assert isinstance(adapted, LocalCallablePolicy) and adapted.function is straight
    local = np.ones((2, 5), dtype=np.float32)
    actions, state = adapted.predict({"local": local, "state": np.zeros((2, 3))}, state="kept")
    assert actions.tolist() == [0, 0] and state == "kept"
    assert adapted.predict(local)[0].tolist() == [0, 0]  # a bare local batch as well

    class NotCallablePredict:
        predict = 3

    for bad in (object(), "greedy", 42, None):
        with pytest.raises(TypeError, match=r"predict\(observation, state, episode_start, deterministic\)"):
            as_policy(bad)
    with pytest.raises(TypeError, match="an instance, got the class GreedyBeliefPolicy"):
        as_policy(GreedyBeliefPolicy)
    with pytest.raises(TypeError, match="policy.predict must be callable"):
        as_policy(NotCallablePredict())
    with pytest.raises(TypeError, match="predict"):
        evaluate(object(), CFG, n_episodes=1)
    with pytest.raises(TypeError, match="function must be callable"):
        LocalCallablePolicy(3)  # type: ignore[arg-type]


def test_policy_observation_is_local_plus_zero_state() -> None:
    local = np.arange(6, dtype=np.float64).reshape(2, 3)
    obs = policy_observation(local, 4)
    assert sorted(obs) == ["local", "state"]
    assert obs["local"].dtype == np.float32 and np.array_equal(obs["local"], local)
    assert obs["state"].shape == (2, 4) and obs["state"].dtype == np.float32 and not obs["state"].any()
    with pytest.raises(ValueError, match=r"\(N, L\), got shape \(3,\)"):
        policy_observation(np.zeros(3), 4)


@pytest.mark.parametrize(
    ("actions", "error", "match"),
    [
        (np.zeros(3, dtype=np.int64), ValueError, r"actions of shape \(3,\), expected \(2,\)"),
        (np.zeros(2), TypeError, "integer actions"),
        (np.array([0, N_ACTIONS]), ValueError, rf"actions must be in \[0, {N_ACTIONS - 1}\]"),
        (np.array([-1, 0]), ValueError, "actions must be in"),
    ],
)
def test_predict_actions_checks_what_the_policy_returns(actions: np.ndarray, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        predict_actions(as_policy(lambda local: actions), np.zeros((2, 5)), 3)


def test_predict_actions_accepts_shapes_that_hold_n_actions() -> None:
    out = predict_actions(as_policy(lambda local: [[1], [4]]), np.zeros((2, 5)), 3)
    assert out.tolist() == [1, 4] and out.dtype == np.int64


# ---------------------------------------------------------------------------------- loop
def test_run_episode_calls_the_policy_once_per_step_and_the_hook_after_each() -> None:
    env = parallel_env(CFG)
    spy, seen_steps = Spy(), []
    row = run_episode(env, spy, seed=5, deterministic=False, on_step=lambda e: seen_steps.append(int(e.num_steps)))
    assert seen_steps == list(range(row["episode_length"] + 1))  # after the reset, then after every step
    assert len(spy.calls) == row["episode_length"]
    state_size = env.observation_space(env.possible_agents[0])["state"].shape[0]  # critic input
    for call in spy.calls:
        obs = call["observation"]
        assert obs["local"].shape == (CFG.n_uavs, env.observation_space("uav_0")["local"].shape[0])
        assert obs["state"].shape == (CFG.n_uavs, state_size) and not obs["state"].any()
        assert call["deterministic"] is False and call["state"] is None
    assert row["seed"] == 5 and set(row) >= {"detection_rate", "global_return", "objective", "n_found"}


def test_evaluate_is_run_episode_over_consecutive_seeds() -> None:
    result = evaluate(GreedyBeliefPolicy(CFG), CFG, n_episodes=3, seed=7)
    env = parallel_env(CFG)
    policy = GreedyBeliefPolicy(CFG)
    assert result.episodes == [run_episode(env, policy, seed=s) for s in (7, 8, 9)]


# ------------------------------------------------------------------------------- recorder
def test_record_episode(tmp_path: Path) -> None:
    env = parallel_env("2v3", max_steps=8)  # render_mode None: record_episode renders anyway
    rng = np.random.default_rng(0)
    episode = record_episode(
        env,
        lambda local: rng.integers(N_ACTIONS, size=len(local)),
        path_gif=tmp_path / "ep.gif",
        path_png=tmp_path / "ep.png",
        seed=4,
    )
    metrics = episode.metrics
    assert metrics == env.episode_metrics()
    assert 1 <= metrics["episode_length"] <= 8
    assert episode.seed == 4 and len(episode.actions) == metrics["episode_length"]
    assert all(len(joint) == env.config.n_uavs for joint in episode.actions)
    with Image.open(tmp_path / "ep.gif") as im:
        assert sum(1 for _ in ImageSequence.Iterator(im)) == metrics["episode_length"] + 1  # reset + steps
        assert im.info["duration"] == 200  # the env's render_fps = 5
    assert (tmp_path / "ep.png").is_file()


def test_record_episode_is_the_evaluation_loop(tmp_path: Path) -> None:
    """record_episode runs evaluate's loop: the same policy and seed give the same episode and numbers."""
    cfg = make_config("2v3", max_steps=15)
    for seed in (0, 1):
        env = parallel_env(cfg)
        metrics = record_episode(env, GreedyBeliefPolicy(cfg), path_gif=tmp_path / f"ep{seed}.gif", seed=seed).metrics
        (row,) = evaluate(GreedyBeliefPolicy(cfg), cfg, n_episodes=1, seed=seed).episodes
        for key in ("detection_rate", "global_return", "episode_length", "false_confirmations", "n_found", "n_escaped"):
            assert metrics[key] == row[key], key
        with Image.open(tmp_path / f"ep{seed}.gif") as im:
            assert sum(1 for _ in ImageSequence.Iterator(im)) == metrics["episode_length"] + 1
    # a plain local -> actions callable goes through the same adapter as in evaluate
    straight = lambda local: np.zeros(len(local), dtype=np.int64)  # noqa: E731
    metrics = record_episode(parallel_env(cfg), straight, seed=2).metrics
    assert metrics["global_return"] == evaluate(straight, cfg, n_episodes=1, seed=2).episodes[0]["global_return"]


def test_record_episode_takes_the_protocol_only() -> None:
    """The legacy ``policy(obs_dict, env)`` form is gone: a callable is ``local -> actions``, nothing else."""
    env = parallel_env("2v3", max_steps=4)
    with pytest.raises(TypeError, match="predict"):
        record_episode(env, "greedy", seed=0)
    with pytest.raises(TypeError, match="missing 1 required positional argument"):
        record_episode(env, lambda obs, e: {a: 0 for a in e.possible_agents}, seed=0)


def test_trajectory_files_are_record_episode_s_actions() -> None:
    """One recorder: a run's trajectory.json holds the joint actions record_episode keeps, and replays."""
    from sb3_mprs.experiments import trajectory

    flown = trajectory.record(GreedyBeliefPolicy(CFG), CFG, 3)
    episode = record_episode(parallel_env(CFG), GreedyBeliefPolicy(CFG), seed=3)
    assert flown["actions"] == episode.actions and flown["episode_seed"] == episode.seed
    assert flown["metrics"]["n_found"] == episode.metrics["n_found"]
    assert trajectory.replay(flown) == flown["metrics"]


# --------------------------------------------------------------------------- lazy imports
def _child(code: str) -> dict[str, Any]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_import_sb3_mprs_loads_torch_only_when_a_torch_name_is_used() -> None:
    out = _child(
        "import json, sys\n"
        "import sb3_mprs\n"
        "import sb3_mprs.deploy, sb3_mprs.evaluation, sb3_mprs.rollout, sb3_mprs.baselines, sb3_mprs.envs.render\n"
        "before = 'torch' in sys.modules\n"
        "names = dir(sb3_mprs)\n"
        "config = sb3_mprs.SearchConfig; shaping = sb3_mprs.ShapingConfig; ev = sb3_mprs.evaluate\n"
        "middle = 'torch' in sys.modules\n"
        "algo = sb3_mprs.MPRSPPO\n"
        "print(json.dumps({'before': before, 'middle': middle, 'after': 'torch' in sys.modules,\n"
        "                  'names': names, 'all': sb3_mprs.__all__, 'algo': algo.__module__}))\n"
    )
    assert out["before"] is False and out["middle"] is False and out["after"] is True
    assert set(out["all"]) <= set(out["names"])
    assert out["algo"] == "sb3_mprs.mprs_ppo.mprs_ppo"


def test_public_names_resolve_and_unknown_names_raise() -> None:
    import sb3_mprs

    for name in sb3_mprs.__all__:
        assert getattr(sb3_mprs, name) is not None, name
    from sb3_mprs import MPRSPPO, evaluate, make_vec_env  # noqa: F401  (the star-free form users write)

    assert sb3_mprs.evaluate is evaluate
    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        sb3_mprs.nope  # noqa: B018
    import sb3_mprs.deploy as deploy

    assert deploy.export_actor.__module__ == "sb3_mprs.deploy.export"
    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        deploy.nope  # noqa: B018
