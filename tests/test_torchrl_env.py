"""The batched TorchRL env of the BenchMARL bridge (:class:`SearchTorchEnv`) against the PettingZoo env, step for step.

For the same per-copy seeds, copy ``k`` of a ``SearchTorchEnv`` must give the observations, rewards,
terminations, truncations and states of a :class:`~sb3_mprs.envs.UAVSearchEnv` reset with copy ``k``'s seed,
over whole episodes with TorchRL's auto-reset (``step_and_maybe_reset``), for several worlds, one copy and
several; and the same tensors, key for key, as the one-copy ``PettingZooWrapper`` path it replaces. Then its
reset masks, its critic inputs as BenchMARL's MASAC critic reads them, and its refusals. Needs the optional
``benchmarl`` extra (skipped without it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from sb3_mprs.baselines import benchmarl_bridge as bb
from sb3_mprs.envs import SCENARIOS, SearchConfig, UAVSearchEnv, make_config

torch.set_num_threads(1)
pytestmark = pytest.mark.skipif(not bb.benchmarl_available(), reason="BenchMARL extra not installed")

# an odd grid, a footprint clipped at the edges, targets found and escaping within a few dozen steps
CUSTOM = SearchConfig(
    grid_size=7, n_uavs=3, n_targets=4, outward_bias=0.0, sensor_lambda=1.0, eta_exist=0.2, max_steps=30
)
WORLDS = [
    pytest.param(SCENARIOS["2v3"].replace(max_steps=40), 100, id="2v3"),
    pytest.param(SCENARIOS["4v6"].replace(max_steps=40), 90, id="4v6"),
    pytest.param(CUSTOM, 100, id="custom"),
    pytest.param(CUSTOM.replace(local_obs="paper", shared_reward=True), 70, id="custom-paper-shared"),
]


def _torchrl_env(*args: object, **kwargs: object) -> object:
    from sb3_mprs.baselines.benchmarl_bridge.torchrl_env import SearchTorchEnv

    return SearchTorchEnv(*args, **kwargs)  # type: ignore[arg-type]


def _team(obs: dict, agents: list[str]) -> np.ndarray:
    return np.stack([obs[a]["local"] for a in agents])


@pytest.mark.parametrize("n_copies", [1, 3])
@pytest.mark.parametrize(("config", "n_steps"), WORLDS)
def test_copies_play_the_pettingzoo_env_step_for_step(config: SearchConfig, n_steps: int, n_copies: int) -> None:
    env = _torchrl_env(config, n_copies, seed=7, reward_scale=0.5)
    assert env.batch_size == (n_copies,)
    refs = [UAVSearchEnv(config) for _ in range(n_copies)]
    agents = refs[0].possible_agents
    ref_obs = [r.reset(seed=s)[0] for r, s in zip(refs, bb.env_seeds(7, n_copies), strict=True)]
    td = env.reset()
    rng = np.random.default_rng(n_copies)
    ends = {"terminated": 0, "truncated": 0}
    for t in range(n_steps):
        for k, ref in enumerate(refs):
            np.testing.assert_array_equal(td["agents", "observation"][k].numpy(), _team(ref_obs[k], agents), f"{t}")
            np.testing.assert_array_equal(td["state"][k].numpy(), ref.state(), f"step {t} copy {k}")
            assert not td["done"][k] and not td["agents", "done"][k].any()
        actions = rng.integers(0, 5, size=(n_copies, config.n_uavs))
        td["agents", "action"] = torch.from_numpy(actions)
        out, td = env.step_and_maybe_reset(td)
        nxt = out["next"]
        for k, ref in enumerate(refs):
            obs, rewards, terms, truncs, _ = ref.step({a: int(actions[k, i]) for i, a in enumerate(agents)})
            want = np.array([rewards[a] * 0.5 for a in agents], dtype=np.float32)[:, None]
            np.testing.assert_array_equal(nxt["agents", "reward"][k].numpy(), want, f"step {t} copy {k}")
            np.testing.assert_array_equal(nxt["agents", "observation"][k].numpy(), _team(obs, agents))  # final obs
            np.testing.assert_array_equal(nxt["state"][k].numpy(), ref.state())
            term, trunc = terms[agents[0]], truncs[agents[0]]
            assert (bool(nxt["terminated"][k]), bool(nxt["truncated"][k]), bool(nxt["done"][k])) == (
                term,
                trunc,
                term or trunc,
            )
            assert nxt["agents", "terminated"][k].eq(term).all() and nxt["agents", "truncated"][k].eq(trunc).all()
            if term or trunc:
                ends["terminated" if term else "truncated"] += 1
                obs, _ = ref.reset()  # auto-reset: the copy's generator goes on
            ref_obs[k] = obs
    assert ends["terminated"] + ends["truncated"] >= 2 * n_copies  # whole episodes were compared


@pytest.mark.parametrize("n_copies", [1, 2])
def test_same_tensors_as_the_one_copy_pettingzoo_path(n_copies: int) -> None:
    """Key for key, the batched env's copy ``k`` is the PettingZoo path's env copy ``k`` (seeded alike).

    The ``PettingZooWrapper`` resets its env once when it is built (with the seed); the batched env is reset
    once more here to stand at the same episode of each copy's generator.
    """
    config = CUSTOM
    from sb3_mprs.baselines.benchmarl_bridge.torchrl_env import build_pettingzoo_env

    batched = _torchrl_env(config, n_copies, seed=3)
    batched.reset()
    td = batched.reset()
    singles = [build_pettingzoo_env(config, seed=s) for s in bb.env_seeds(3, n_copies)]
    tds = [e.reset() for e in singles]
    assert set(td.keys(True, True)) == set(tds[0].keys(True, True))
    rng = np.random.default_rng(0)
    for _ in range(70):
        for k, single in enumerate(tds):
            # not the last action: TorchRL's partial reset pads it with 0 in the reset copies, the full one keeps it
            for key in single.exclude(("agents", "action")).keys(True, True):
                assert torch.equal(td[k][key], single[key]), key
        actions = torch.from_numpy(rng.integers(0, 5, size=(n_copies, config.n_uavs)))
        td["agents", "action"] = actions
        out, td = batched.step_and_maybe_reset(td)
        for k, e in enumerate(singles):
            tds[k]["agents", "action"] = actions[k]
            out_k, tds[k] = e.step_and_maybe_reset(tds[k])
            for key in out_k["next"].keys(True, True):
                assert torch.equal(out["next"][k][key], out_k["next"][key]), key


def test_partial_reset_starts_only_the_masked_copies() -> None:
    env = _torchrl_env(CUSTOM, 3, seed=0)
    td = env.reset()
    for _ in range(3):
        td = env.rand_step(td)["next"]
    before = env.engine.local_observations()
    np.testing.assert_array_equal(td["agents", "observation"].numpy(), before)
    td.set("_reset", torch.tensor([[False], [True], [False]]))  # as step_and_maybe_reset writes it
    td = env.reset(td)
    assert env.engine.steps.tolist() == [3, 0, 3] and env.engine.running.all()
    np.testing.assert_array_equal(td["agents", "observation"][[0, 2]].numpy(), before[[0, 2]])  # as they were
    np.testing.assert_array_equal(td["agents", "observation"].numpy(), env.engine.local_observations())
    # without a mask every copy starts again
    env.reset()
    assert env.engine.steps.tolist() == [0, 0, 0]


def test_a_reset_copy_continues_its_own_generator() -> None:
    env = _torchrl_env(CUSTOM, 3, seed=0)
    env.reset()
    td = env.reset(TensorDict({"_reset": torch.tensor([[False], [True], [False]])}, batch_size=[3]))
    ref = UAVSearchEnv(CUSTOM)
    ref.reset(seed=bb.env_seeds(0, 3)[1])
    second, _ = ref.reset()  # copy 1 starts its generator's second episode
    np.testing.assert_array_equal(td["agents", "observation"][1].numpy(), _team(second, ref.possible_agents))
    assert not td["agents", "observation"][[0, 2]].any()  # TorchRL pads the copies not reset (no input for them)


def test_a_finished_copy_must_be_reset_before_it_steps() -> None:
    env = _torchrl_env(CUSTOM.replace(max_steps=2), 2, seed=0)
    td = env.reset()
    for _ in range(2):
        td["agents", "action"] = torch.zeros(2, 3, dtype=torch.int64)
        td = env.step(td)["next"]
    # a time limit ends the episode without terminating it (a TD target bootstraps through it)
    assert bool(td["truncated"].all()) and bool(td["done"].all()) and not bool(td["terminated"].any())
    assert bool(td["agents", "truncated"].all()) and not bool(td["agents", "terminated"].any())
    td["agents", "action"] = torch.zeros(2, 3, dtype=torch.int64)
    with pytest.raises(RuntimeError, match=r"copies \[0, 1\] finished their episode and were not reset"):
        env.step(td)
    td["agents", "action"] = torch.full((2, 3), 5)
    start = env.reset()
    for key in ("done", "terminated", "truncated"):  # separate tensors: writing one leaves the others
        assert not bool(start[key].any())
    assert start["terminated"].data_ptr() != start["truncated"].data_ptr()
    with pytest.raises(ValueError, match=r"actions must be in \[0, 4\]"):
        env.step(td)


@pytest.mark.parametrize("critic_input", ["state", "observations", "augmented"])
def test_specs_and_critic_inputs(critic_input: str) -> None:
    from torchrl.envs.utils import check_env_specs

    config = make_config("2v3", grid_size=7, max_steps=20)
    env = _torchrl_env(config, 4, seed=0, critic_input=critic_input)
    check_env_specs(env, seed=0)
    td = env.reset()
    ref = UAVSearchEnv(config)
    n, local, state = config.n_uavs, ref.observation_space("uav_0")["local"].shape[0], ref.state_space.shape[0]
    assert env.full_action_spec_unbatched["agents", "action"].space.n == 5
    assert env.observation_spec["agents", "observation"].shape == (4, n, local)
    if critic_input == "observations":
        assert "state" not in td.keys() and "state" not in env.observation_spec.keys()
        return
    size = state + (n * local if critic_input == "augmented" else 0)
    assert td["state"].shape == (4, size) and env.observation_spec["state"].shape == (4, size)
    np.testing.assert_array_equal(td["state"][:, :state].numpy(), env.engine.states())
    if critic_input == "augmented":  # then each UAV's local observation, in index order
        np.testing.assert_array_equal(td["state"][:, state:].numpy(), env.engine.local_observations().reshape(4, -1))
    # the PettingZoo path reports the same state
    from sb3_mprs.baselines.benchmarl_bridge.torchrl_env import build_pettingzoo_env

    single = build_pettingzoo_env(config, seed=bb.env_seeds(0, 4)[0], critic_input=critic_input)
    assert single.observation_spec["state"].shape == (size,)


@pytest.mark.parametrize(
    ("critic_input", "width"),
    [("state", "S"), ("observations", "N * L"), ("augmented", "S + N * L")],
)
def test_masac_critic_reads_the_chosen_input(critic_input: str, width: str, tmp_path: Path) -> None:
    """BenchMARL's discrete MASAC critic takes what the task reports: the state, or every agent's observation."""
    import benchmarl.algorithms
    from benchmarl.experiment import Experiment
    from benchmarl.models.mlp import MlpConfig

    from sb3_mprs.baselines.benchmarl_bridge import backend

    config = make_config("2v3", grid_size=7, max_steps=20)
    exp, _ = backend.experiment_config(config, 400, False, None, {"off_policy_n_envs_per_worker": 2})
    exp.save_folder = str(tmp_path)  # BenchMARL makes its experiment folder there, not in the working directory
    task = bb.task_for(config, critic_input=critic_input)
    experiment = Experiment(
        task=task,
        algorithm_config=benchmarl.algorithms.MasacConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=exp,
    )
    try:
        critic = experiment.losses["agents"].qvalue_network
        first = next(m for m in critic.modules() if isinstance(m, torch.nn.Linear))
        ref = UAVSearchEnv(config)
        sizes = {
            "S": ref.state_space.shape[0],
            "N": config.n_uavs,
            "L": ref.observation_space("uav_0")["local"].shape[0],
        }
        assert sizes["S"] != sizes["N"] * sizes["L"]  # the three inputs are told apart by their width
        assert first.in_features == eval(width, {}, sizes)
        assert experiment.test_env.batch_size == (exp.evaluation_episodes,)  # the batched env, used as it is
    finally:
        experiment.close()


def test_bad_input_is_refused_with_the_field_named() -> None:
    with pytest.raises(ValueError, match=r"SearchTorchEnv.n_copies must be an int in \[1, inf\), got 0"):
        _torchrl_env("2v3", 0)
    with pytest.raises(TypeError, match="config must be the search world's SearchConfig or a scenario name, got"):
        _torchrl_env(UAVSearchEnv("2v3"), 2)
    with pytest.raises(ValueError, match="critic_input must be one of"):
        _torchrl_env("2v3", 2, critic_input="global")
    with pytest.raises(ValueError, match=r"n_copies must be 1 with env_backend='pettingzoo'"):
        bb.make_torchrl_env(make_config("2v3"), n_copies=2)
    with pytest.raises(TypeError, match="config must be the search world's SearchConfig, got str"):
        bb.make_torchrl_env("2v3")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="env must be the search world"):
        bb.LocalObservationEnv(object())  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"off_policy_n_envs_per_worker.*must be an int in \[1, inf\), got 0"):
        bb.train_benchmarl("masac", "2v3", 100, experiment_overrides={"off_policy_n_envs_per_worker": 0})
    with pytest.raises(ValueError, match="env_backend must be one of"):
        bb.train_benchmarl("qmix", "2v3", 100, env_backend="vmas")
    with pytest.raises(ValueError, match="unknown QmixConfig field"):
        bb.train_benchmarl("qmix", "2v3", 100, algorithm_overrides={"alpha_init": 0.1})
