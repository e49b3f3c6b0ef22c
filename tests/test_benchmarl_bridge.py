"""Tests of :mod:`sb3_mprs.baselines.benchmarl_bridge`: QMIX, MASAC and MAPPO from BenchMARL on our env.

The pure parts (budget arithmetic, argument checks, the local-observation view, the ImportError,
what ``import`` pulls in) run everywhere, the missing extra simulated in a subprocess; the rest
needs the optional extra (``pip install "sb3_mprs[benchmarl]"``) and is skipped without it.
Trainings are tiny (2v3 on a 7x7 grid, 2000 agent-steps, a few optimiser steps): they check that
each algorithm runs end to end and is scored by our ``evaluate``, not that it learns.
"""

from __future__ import annotations

import math
import os
import pickle
import random
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from pettingzoo.test import parallel_api_test

from sb3_mprs.baselines import benchmarl_bridge as bb
from sb3_mprs.baselines.benchmarl_bridge import availability, options
from sb3_mprs.envs import make_config, parallel_env
from sb3_mprs.envs.engine import SearchEngine
from sb3_mprs.envs.uav_search import UAVSearchEnv
from sb3_mprs.evaluation import evaluate
from sb3_mprs.rollout import acts_on_teams

# one thread for the whole session: the networks are tiny, and switching the count back and forth
# slows small ops down (see train_benchmarl's note)
torch.set_num_threads(1)

requires_benchmarl = pytest.mark.skipif(
    not bb.benchmarl_available(),
    reason='BenchMARL extra not installed (pip install "sb3_mprs[benchmarl]"; see benchmarl_bridge.INSTALL_HINT)',
)

ROOT = Path(__file__).resolve().parents[1]
EXTRA = ("benchmarl", "torchrl", "tensordict")
# prepended to a subprocess's script: an import hook that makes the extra's packages unimportable,
# as on a machine without it (no second venv needed)
BLOCK_EXTRA = textwrap.dedent(
    f"""
    import sys

    class _NoExtra:
        def find_spec(self, name, path=None, target=None):
            if name.partition(".")[0] in {EXTRA!r}:
                raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
            return None

    sys.meta_path.insert(0, _NoExtra())
    """
)


def run_python(script: str, block_extra: bool = False) -> subprocess.CompletedProcess:
    """Run ``script`` in a fresh interpreter (the repository on its path), optionally without the extra."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    code = (BLOCK_EXTRA if block_extra else "") + textwrap.dedent(script)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return proc


WORLD = {"grid_size": 7, "max_steps": 50}
TINY = {
    "experiment_overrides": {"off_policy_n_optimizer_steps": 20, "on_policy_n_minibatch_iters": 2},
    "model_overrides": {"num_cells": [64, 64]},
}
AGENT_STEPS = 2000


# --------------------------------------------------------------------------- budget
@pytest.mark.parametrize(
    ("agent_steps", "n_agents", "max_batch", "n_envs", "frames_per_batch", "n_iters"),
    [
        (50_000, 2, 6000, 10, 5000, 5),  # divides exactly: 25000 frames in 5 batches
        (100_000, 4, 6000, 10, 5000, 5),
        (2000, 2, 6000, 10, 1000, 1),  # smaller than one batch
        (2000, 3, 6000, 10, 670, 1),  # 667 frames, rounded up to a multiple of n_envs
        (1, 6, 6000, 10, 10, 1),  # the smallest budget still steps every env copy once
        (12_001, 1, 6000, 10, 4010, 3),
    ],
)
def test_frame_budget(
    agent_steps: int, n_agents: int, max_batch: int, n_envs: int, frames_per_batch: int, n_iters: int
) -> None:
    budget = bb.frame_budget(agent_steps, n_agents, max_batch, n_envs)
    assert (budget.frames_per_batch, budget.n_iters) == (frames_per_batch, n_iters)
    assert budget.frames_per_batch % n_envs == 0 and budget.frames_per_batch <= max(max_batch, n_envs)
    assert budget.frames == n_iters * frames_per_batch
    assert budget.agent_steps == budget.frames * n_agents
    # never less than asked, and at most one env-step per copy per batch more (rounding up)
    frames_needed = math.ceil(agent_steps / n_agents)
    assert frames_needed <= budget.frames < frames_needed + n_iters * n_envs


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"agent_steps": 0}, ValueError, r"agent_steps must be an int in \[1, inf\), got 0"),
        ({"agent_steps": 1.5}, TypeError, r"agent_steps must be an int in \[1, inf\), got 1.5 \(float\)"),
        ({"agent_steps": True}, TypeError, r"agent_steps must be an int .*got True \(bool\)"),
        ({"n_agents": 0}, ValueError, "n_agents must be an int"),
        ({"n_envs": -1}, ValueError, r"n_envs must be an int in \[1, inf\), got -1"),
        ({"max_frames_per_batch": 5, "n_envs": 10}, ValueError, r"max_frames_per_batch \(5\) must be >= n_envs \(10\)"),
    ],
)
def test_frame_budget_rejects(kwargs: dict, error: type[Exception], match: str) -> None:
    args = {"agent_steps": 100, "n_agents": 2, "max_frames_per_batch": 60, "n_envs": 10} | kwargs
    with pytest.raises(error, match=match):
        bb.frame_budget(**args)
    assert bb.frame_budget(np.int64(100), 2, 60, 10).agent_steps == 100  # numpy ints are ints


# --------------------------------------------------------------------------- the replay buffer's memory
def test_replay_frame_bytes() -> None:
    # 4v6: 4 UAVs x 257 local numbers + the 1,397-number state, float32, now and next
    assert bb.budget.replay_frame_bytes(4, 257, 1397) == 8 * (4 * 257 + 1397) == 19_400
    assert bb.budget.replay_frame_bytes(2, 10, 0) == 160  # no state
    with pytest.raises(ValueError, match="n_agents"):
        bb.budget.replay_frame_bytes(0, 10, 5)
    with pytest.raises(TypeError, match="observation_size"):
        bb.budget.replay_frame_bytes(2, 10.0, 5)


def test_check_replay_memory_refuses_a_buffer_that_would_not_fit() -> None:
    gib = 2**30
    # 1M frames of 4v6 are 18.1 GiB: refused on 24 GiB (18 GiB allowed), fine on 128 GiB
    with pytest.raises(ValueError, match=r"off_policy_memory_size=1000000 frames .* 18\.1 GiB") as err:
        bb.budget.check_replay_memory(1_000_000, 19_400, 24 * gib)
    fits = int(0.75 * 24 * gib // 19_400)
    assert f"off_policy_memory_size <= {fits}" in str(err.value) and "of this machine's 24.0 GiB" in str(err.value)
    bb.budget.check_replay_memory(fits, 19_400, 24 * gib)  # the suggested size passes
    bb.budget.check_replay_memory(1_000_000, 19_400, 128 * gib)
    bb.budget.check_replay_memory(10**9, 19_400, None)  # memory unknown: not checked
    with pytest.raises(ValueError, match="off_policy_memory_size"):
        bb.budget.check_replay_memory(1_000_000, 19_400, 24 * gib, share=0.5)
    bb.budget.check_replay_memory(1_000_000, 19_400, 24 * gib, share=1.0)
    with pytest.raises(ValueError, match="share"):
        bb.budget.check_replay_memory(10, 10, gib, share=0.0)
    with pytest.raises(ValueError, match="off_policy_memory_size"):
        bb.budget.check_replay_memory(0, 10, gib)


def test_physical_memory_bytes(monkeypatch: pytest.MonkeyPatch) -> None:
    total = bb.budget.physical_memory_bytes()
    assert total is None or total > 2**26  # more than 64 MiB wherever the OS says
    monkeypatch.setattr(bb.budget.os, "sysconf", lambda name: {"SC_PHYS_PAGES": 1000, "SC_PAGE_SIZE": 4096}[name])
    assert bb.budget.physical_memory_bytes() == 4_096_000
    monkeypatch.setattr(bb.budget.os, "sysconf", lambda name: -1)  # the OS does not know
    assert bb.budget.physical_memory_bytes() is None

    def unknown(name: str) -> int:
        raise ValueError(f"unrecognized configuration name {name!r}")

    monkeypatch.setattr(bb.budget.os, "sysconf", unknown)
    assert bb.budget.physical_memory_bytes() is None


@requires_benchmarl
def test_experiment_config_refuses_a_buffer_too_large_for_the_machine(monkeypatch: pytest.MonkeyPatch) -> None:
    from sb3_mprs.baselines.benchmarl_bridge import backend

    config = make_config("4v6")
    monkeypatch.setattr(bb.budget, "physical_memory_bytes", lambda: 24 * 2**30)
    # 5M agent-steps: 1.25M frames, BenchMARL's default buffer of 10^6 frames: 18.1 GiB of 4v6 frames
    with pytest.raises(ValueError, match=r"off_policy_memory_size=1000000 .*--benchmarl off_policy_memory_size="):
        backend.experiment_config(config, 5_000_000, on_policy=False, save_dir=None)
    exp, _ = backend.experiment_config(
        config, 5_000_000, on_policy=False, save_dir=None, overrides={"off_policy_memory_size": 250_000}
    )
    assert exp.off_policy_memory_size == 250_000
    backend.experiment_config(config, 5_000_000, on_policy=True, save_dir=None)  # on-policy: no replay buffer
    # a buffer on disk (a memory-mapped file) is not held against the RAM
    exp, _ = backend.experiment_config(
        config, 5_000_000, on_policy=False, save_dir=None, overrides={"buffer_device": "disk"}
    )
    assert exp.off_policy_memory_size == 1_000_000
    monkeypatch.setattr(bb.budget, "physical_memory_bytes", lambda: 128 * 2**30)
    exp, _ = backend.experiment_config(config, 5_000_000, on_policy=False, save_dir=None)
    assert exp.off_policy_memory_size == 1_000_000


# --------------------------------------------------------------------------- arguments
@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"algorithm": "vdn"}, ValueError, r"algorithm must be one of \['mappo', 'masac', 'qmix'\], got 'vdn'"),
        ({"agent_steps": 0}, ValueError, r"agent_steps must be an int in \[1, inf\), got 0"),
        ({"agent_steps": 10.0}, TypeError, r"agent_steps must be an int in \[1, inf\), got 10.0 \(float\)"),
        ({"seed": -1}, ValueError, r"seed must be an int in \[0, inf\), got -1"),
        ({"seed": "0"}, TypeError, r"seed must be an int in \[0, inf\), got '0' \(str\)"),
        ({"num_threads": 0}, ValueError, r"num_threads must be None or an int in \[1, inf\), got 0"),
        ({"num_threads": True}, TypeError, r"num_threads must be None or an int .*got True \(bool\)"),
        ({"eval_every": 1.5}, TypeError, r"eval_every must be an int in \[0, inf\), got 1.5 \(float\)"),
        ({"experiment_overrides": {"max_n_frames": 10}}, ValueError, r"may not set \['max_n_frames'\]"),
        ({"reward_scale": 0.0}, ValueError, r"reward_scale must be a finite number in \(0, inf\), got 0.0"),
        ({"reward_scale": True}, TypeError, r"reward_scale must be a finite number in \(0, inf\), got True \(bool\)"),
        ({"scenario_or_config": "9v9"}, ValueError, "unknown scenario '9v9'"),
    ],
)
def test_train_rejects_arguments(kwargs: dict, error: type[Exception], match: str) -> None:
    args = {"algorithm": "qmix", "scenario_or_config": "2v3", "agent_steps": 100} | kwargs
    with pytest.raises(error, match=match):
        bb.train_benchmarl(**args)


def test_check_experiment_overrides() -> None:
    assert bb.check_experiment_overrides(None) == {}
    with pytest.raises(ValueError, match=r"may not set \['max_n_iters'\]"):
        bb.check_experiment_overrides({"max_n_iters": 3, "lr": 1e-3})


@requires_benchmarl
def test_check_experiment_overrides_names_unknown_fields() -> None:
    assert bb.check_experiment_overrides({"lr": 3e-4, "gamma": 0.95}) == {"lr": 3e-4, "gamma": 0.95}
    with pytest.raises(ValueError, match=r"unknown ExperimentConfig field\(s\) \['lrr'\]; allowed: .*'lr'"):
        bb.check_experiment_overrides({"lrr": 3e-4})


def test_check_experiment_overrides_without_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    # nothing to check the keys against: they pass, and the runs that need them are skipped later
    monkeypatch.setattr(availability, "_import_error", lambda: "ModuleNotFoundError: No module named 'benchmarl'")
    assert bb.check_experiment_overrides({"lrr": 1}) == {"lrr": 1}


def test_missing_extra_raises_import_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(availability, "_import_error", lambda: "ModuleNotFoundError: No module named 'benchmarl'")
    assert not bb.benchmarl_available()
    hint = r"optional extra 'benchmarl'.*pip install \"sb3_mprs\[benchmarl\]\".*torch==2\.13\.0.*benchmarl==1\.5\.2"
    for call in (
        lambda: bb.train_benchmarl("qmix", "2v3", 100),
        lambda: bb.load_benchmarl("nowhere"),
        lambda: bb.task_for("2v3"),
        lambda: bb.make_torchrl_env(make_config("2v3")),
    ):
        with pytest.raises(ImportError, match=hint):
            call()


BRIDGE_LAYERS = (
    "availability", "budget", "options", "env", "policy", "torchrl_env", "resume", "backend", "reload", "api",
)  # fmt: skip
"""The bridge's modules, bottom to top: each may import only those before it."""


def test_bridge_modules_import_only_the_layers_below() -> None:
    """No two modules of the bridge import each other, not even in a function or under ``TYPE_CHECKING``.

    The backend builds every ``BenchMARLPolicy`` and hands it the function that runs BenchMARL's module,
    and the option checks read BenchMARL's config classes from BenchMARL itself: neither reaches up to
    the backend.
    """
    import ast

    folder = Path(bb.__file__).parent
    assert sorted(p.stem for p in folder.glob("*.py") if p.stem != "__init__") == sorted(BRIDGE_LAYERS)
    prefix = "sb3_mprs.baselines.benchmarl_bridge"
    for level, name in enumerate(BRIDGE_LAYERS):
        for node in ast.walk(ast.parse((folder / f"{name}.py").read_text())):
            if isinstance(node, ast.ImportFrom) and node.module == prefix:
                imported = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith(prefix + "."):
                imported = [node.module.removeprefix(prefix + ".").partition(".")[0]]
            elif isinstance(node, ast.Import):
                imported = [a.name.removeprefix(prefix + ".") for a in node.names if a.name.startswith(prefix + ".")]
            else:
                continue
            for module in imported:
                assert module in BRIDGE_LAYERS[:level], f"{name} imports {module} (line {node.lineno}): not below it"


def test_import_does_not_import_the_extra() -> None:
    """``import sb3_mprs.baselines.benchmarl_bridge`` (and ``sb3_mprs``) imports neither the backend nor BenchMARL."""
    proc = run_python(
        """
        import sys
        import sb3_mprs, sb3_mprs.baselines.benchmarl_bridge as bb
        bb.frame_budget(100, 2), bb.check_experiment_overrides(None), bb.LocalObservationEnv
        loaded = sorted(m for m in sys.modules
                        if m.partition(".")[0] in ("benchmarl", "torchrl", "tensordict")
                        or m.endswith((".backend", ".torchrl_env")))
        print(loaded)
        """
    )
    assert proc.stdout.strip() == "[]"


def test_without_the_extra() -> None:
    """With BenchMARL, TorchRL and TensorDict unimportable: the pure parts work, the rest says how to install."""
    proc = run_python(
        """
        import pytest
        import sb3_mprs.baselines.benchmarl_bridge as bb

        assert not bb.benchmarl_available()
        assert bb.frame_budget(2000, 2).frames == 1000
        assert bb.check_experiment_overrides({"lrr": 1}) == {"lrr": 1}  # nothing to check names against
        with pytest.raises(ValueError, match="may not set"):  # the budget fields are refused everywhere
            bb.check_experiment_overrides({"max_n_frames": 1})
        with pytest.raises(ValueError, match="algorithm must be one of"):  # arguments first
            bb.train_benchmarl("vdn", "2v3", 100)
        with pytest.raises(ValueError, match="env_backend must be one of"):  # the task's choices too
            bb.train_benchmarl("qmix", "2v3", 100, env_backend="vmas")
        with pytest.raises(ValueError, match="critic_input must be one of"):
            bb.task_for("2v3", critic_input="global")
        with pytest.raises(ValueError, match="off_policy_n_envs_per_worker.*got 0"):
            bb.train_benchmarl("masac", "2v3", 100, experiment_overrides={"off_policy_n_envs_per_worker": 0})
        with pytest.raises(ImportError, match=r'optional extra .benchmarl. \\(ModuleNotFoundError: No module named'):
            bb.train_benchmarl("qmix", "2v3", 100)
        with pytest.raises(ImportError, match=r'pip install "sb3_mprs\\[benchmarl\\]"'):
            import sb3_mprs.baselines.benchmarl_bridge.torchrl_env  # noqa: F401
        with pytest.raises(ImportError, match=r'pip install "sb3_mprs\\[benchmarl\\]"') as info:
            import sb3_mprs.baselines.benchmarl_bridge.backend  # noqa: F401
        assert isinstance(info.value.__cause__, ModuleNotFoundError)
        print("ok")
        """,
        block_extra=True,
    )
    assert proc.stdout.strip() == "ok"


@pytest.mark.parametrize("critic_input", bb.CRITIC_INPUTS)
def test_critic_state_of_the_views(critic_input: str) -> None:
    """The state a critic input reports: the global state, or it followed by each UAV's local observation."""
    from sb3_mprs.baselines.benchmarl_bridge.env import critic_state_of, critic_state_size

    env = parallel_env("2v3", **WORLD)
    obs, _ = env.reset(seed=0)
    local = np.stack([obs[a]["local"] for a in env.possible_agents])
    view = bb.LocalObservationEnv(parallel_env("2v3", **WORLD), critic_input=critic_input)
    view.reset(seed=0)
    state, n, size = env.state(), len(env.possible_agents), local.shape[1]
    want = np.concatenate([state, local.ravel()]) if critic_input == "augmented" else state
    np.testing.assert_array_equal(view.state(), want)
    np.testing.assert_array_equal(critic_state_of(critic_input, state, local), want)
    assert view.state_space.shape == want.shape and view.state_space.contains(view.state())
    assert critic_state_size(critic_input, state.size, n, size) == (0 if critic_input == "observations" else want.size)
    batch = critic_state_of(critic_input, np.stack([state, state]), np.stack([local, local]))  # (B, ...) too
    np.testing.assert_array_equal(batch, np.stack([want, want]))


def test_env_seeds_distinct_and_reproducible() -> None:
    seeds = bb.env_seeds(0, 10)
    assert len(set(seeds)) == 10 and seeds == bb.env_seeds(0, 10) and seeds[:3] == bb.env_seeds(0, 3)
    assert set(seeds).isdisjoint(bb.env_seeds(1, 10))


# --------------------------------------------------------------------------- env view
@pytest.mark.parametrize("reward_scale", [1.0, 0.25])
def test_local_observation_env_api(reward_scale: float) -> None:
    env = bb.LocalObservationEnv(parallel_env("2v3", **WORLD), reward_scale=reward_scale)
    parallel_api_test(env, num_cycles=100)


def test_local_observation_env_matches_dict_env() -> None:
    full, local = parallel_env("2v3", **WORLD), bb.LocalObservationEnv(parallel_env("2v3", **WORLD))
    obs_full, _ = full.reset(seed=3)
    obs_local, _ = local.reset(seed=3)
    assert local.observation_space("uav_0") == full.observation_space("uav_0")["local"]
    rng = np.random.default_rng(0)
    while full.agents:
        for a in full.possible_agents:
            np.testing.assert_array_equal(obs_local[a], obs_full[a]["local"])
        np.testing.assert_array_equal(local.state(), full.state())
        actions = {a: int(rng.integers(5)) for a in full.agents}
        obs_full, r_full, *_ = full.step(actions)
        obs_local, r_local, *_ = local.step(actions)
        assert r_full == r_local
    assert local.agents == []


@pytest.mark.parametrize("reward_scale", [0.25, 3, 1e-3])
def test_reward_scale_multiplies_the_rewards_only(reward_scale: float) -> None:
    """Same seed, same actions: every reward is the world's times the scale; observations, state, dones, infos
    are the world's."""
    plain = bb.LocalObservationEnv(parallel_env("2v3", **WORLD))
    scaled = bb.LocalObservationEnv(parallel_env("2v3", **WORLD), reward_scale=reward_scale)
    assert scaled.reward_scale == float(reward_scale) and isinstance(scaled.reward_scale, float)
    obs_plain, _ = plain.reset(seed=4)
    obs_scaled, _ = scaled.reset(seed=4)
    rng = np.random.default_rng(1)
    nonzero = 0
    while plain.agents:
        for a in plain.possible_agents:
            np.testing.assert_array_equal(obs_scaled[a], obs_plain[a])
        np.testing.assert_array_equal(scaled.state(), plain.state())
        actions = {a: int(rng.integers(5)) for a in plain.agents}
        obs_plain, r_plain, term_plain, trunc_plain, info_plain = plain.step(actions)
        obs_scaled, r_scaled, term_scaled, trunc_scaled, info_scaled = scaled.step(actions)
        assert r_scaled.keys() == r_plain.keys()
        for a in r_plain:
            assert r_scaled[a] == pytest.approx(r_plain[a] * reward_scale, rel=1e-12, abs=0.0)
        nonzero += sum(r != 0.0 for r in r_plain.values())
        assert (term_scaled, trunc_scaled, info_scaled) == (term_plain, trunc_plain, info_plain)  # infos unscaled
    assert nonzero > 0 and scaled.agents == []  # the episode had rewards to scale, and ended in both


@pytest.mark.parametrize(
    ("value", "error", "match"),
    [
        (0, ValueError, r"reward_scale must be a finite number in \(0, inf\), got 0$"),
        (-1.5, ValueError, r"reward_scale must be a finite number in \(0, inf\), got -1.5"),
        (math.inf, ValueError, r"reward_scale must be a finite number in \(0, inf\), got inf"),
        (math.nan, ValueError, r"reward_scale must be a finite number in \(0, inf\), got nan"),
        (True, TypeError, r"reward_scale must be a finite number in \(0, inf\), got True \(bool\)"),
        ("2", TypeError, r"reward_scale must be a finite number in \(0, inf\), got '2' \(str\)"),
        (None, TypeError, r"reward_scale must be a finite number in \(0, inf\), got None \(NoneType\)"),
    ],
)
def test_reward_scale_rejects(value: object, error: type[Exception], match: str) -> None:
    with pytest.raises(error, match=match):
        bb.LocalObservationEnv(parallel_env("2v3", **WORLD), reward_scale=value)  # type: ignore[arg-type]
    with pytest.raises(error, match=match):  # the same check, before anything imports BenchMARL
        bb.train_benchmarl("qmix", "2v3", 100, reward_scale=value)  # type: ignore[arg-type]
    with pytest.raises(error, match=match.replace("reward_scale", "RunSpec.benchmarl_reward_scale")):
        bb.check_reward_scale(value, "RunSpec.benchmarl_reward_scale")


def test_check_reward_scale_accepts_real_numbers() -> None:
    for value in (1, 1.0, np.float32(0.5), np.int64(2), 1e-6):
        checked = bb.check_reward_scale(value)
        assert type(checked) is float and checked == float(value)


@requires_benchmarl
def test_torchrl_env_specs() -> None:
    from torchrl.envs.utils import check_env_specs

    env = bb.make_torchrl_env(make_config("2v3", **WORLD), seed=0)
    check_env_specs(env, seed=0)
    obs = env.observation_spec
    assert obs["agents", "observation"].shape == (2, env.observation_spec["agents", "observation"].shape[-1])
    assert obs["state"].shape == parallel_env("2v3", **WORLD).state_space.shape
    assert env.full_action_spec["agents", "action"].space.n == 5


@requires_benchmarl
def test_task_env_copies_get_distinct_seeds() -> None:
    """BenchMARL builds every env copy from one seed; ours must not all face the same target starts."""
    task = bb.task_for("2v3", env_backend="pettingzoo", **WORLD)
    make = task.get_env_fun(num_envs=3, continuous_actions=False, seed=0, device="cpu")
    states = [make().reset()["state"] for _ in range(3)]
    assert not any(bool((states[0] == s).all()) for s in states[1:])
    again = task.get_env_fun(num_envs=3, continuous_actions=False, seed=0, device="cpu")
    assert bool((again().reset()["state"] == states[0]).all())  # reproducible
    assert task.max_steps(None) == 50 and task.has_state() and not task.supports_continuous_actions()
    # the batched task: one env of num_envs copies, seeded as the PettingZoo path's copies
    batched = bb.task_for("2v3", **WORLD).get_env_fun(num_envs=3, continuous_actions=False, seed=0, device="cpu")()
    assert batched.batch_size == (3,)
    first = batched.reset()["state"]
    assert not any(bool((first[0] == s).all()) for s in first[1:])
    for k, seed in enumerate(bb.env_seeds(0, 3)):
        env = UAVSearchEnv(make_config("2v3", **WORLD))
        env.reset(seed=seed)
        assert bool((first[k] == torch.from_numpy(env.state())).all())


def _task_rewards(task: Any, n_copies: int, n_steps: int) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """Step each of ``n_copies`` env copies of ``task`` with the same fixed actions: their rewards and observations.

    Copy by copy, each until its episode ends; with the batched backend the copies are one env's, stepped
    together (every copy the same actions) and read one by one.
    """
    make = task.get_env_fun(num_envs=n_copies, continuous_actions=False, seed=0, device="cpu")
    actions = torch.from_numpy(np.random.default_rng(2).integers(5, size=(n_steps, 2)))
    rewards: list[list[torch.Tensor]] = [[] for _ in range(n_copies)]
    observations: list[list[torch.Tensor]] = [[] for _ in range(n_copies)]
    envs = [make()] if task.env_backend == "batched" else [make() for _ in range(n_copies)]
    for e, env in enumerate(envs):
        copies = range(n_copies) if len(envs) == 1 else [e]
        td = env.reset()
        running = set(copies)
        for t in range(n_steps):
            td.set(("agents", "action"), actions[t].expand(*env.batch_size, 2).clone())
            out, td = env.step_and_maybe_reset(td)
            nxt = out["next"]
            for k in sorted(running):
                at = (k,) if len(envs) == 1 else ()
                rewards[k].append(nxt["agents", "reward"][at].clone())
                observations[k].append(nxt["agents", "observation"][at].clone())
                if bool(nxt["done"][at].any()):  # the episode ended (every target found, or max_steps)
                    running.discard(k)
            if not running:
                break
        env.close()
    return [r for rs in rewards for r in rs], [o for os_ in observations for o in os_]


@requires_benchmarl
def test_task_env_copies_carry_the_reward_scale() -> None:
    """Every env copy BenchMARL builds from the task trains on the scaled rewards, and sees the same world."""
    from sb3_mprs.baselines.benchmarl_bridge import backend

    scaled_task = bb.task_for("2v3", reward_scale=0.25, **WORLD)
    assert scaled_task.config["reward_scale"] == 0.25 and scaled_task.reward_scale == 0.25
    assert pickle.loads(pickle.dumps(scaled_task)).reward_scale == 0.25  # as in BenchMARL's config.pkl
    plain_r, plain_obs = _task_rewards(bb.task_for("2v3", **WORLD), 2, 25)
    scaled_r, scaled_obs = _task_rewards(scaled_task, 2, 25)
    assert any(bool((r != 0).any()) for r in plain_r)
    for p, q in zip(plain_r, scaled_r, strict=True):
        assert bool((q == p * 0.25).all())  # a power of two: exact in float32
    for p, q in zip(plain_obs, scaled_obs, strict=True):
        assert bool((p == q).all())
    # a task saved before the scale existed (no "reward_scale" in its config.pkl) builds unscaled copies
    old = backend.UAVSearchTask(name=scaled_task.name, config={"search": scaled_task.config["search"]})
    assert old.reward_scale == 1.0
    old_r, _ = _task_rewards(old, 2, 25)
    assert old.env_backend == "pettingzoo" and old.critic_input == "state"  # what that run had
    pettingzoo_r, _ = _task_rewards(bb.task_for("2v3", env_backend="pettingzoo", **WORLD), 2, 25)
    for p, q in zip(pettingzoo_r, old_r, strict=True):
        assert bool((p == q).all())
    env = bb.make_torchrl_env(make_config("2v3", **WORLD), seed=0, reward_scale=2.0)
    assert env._env.reward_scale == 2.0  # the PettingZoo env TorchRL wraps
    assert (
        bb.make_torchrl_env(
            make_config("2v3", **WORLD), env_backend="batched", n_copies=2, reward_scale=2.0
        ).reward_scale
        == 2.0
    )
    with pytest.raises(ValueError, match=r"reward_scale must be a finite number in \(0, inf\), got -1"):
        bb.task_for("2v3", reward_scale=-1)


# --------------------------------------------------------------------------- training
@pytest.fixture(scope="module", params=bb.BENCHMARL_ALGORITHMS)
def trained(request: pytest.FixtureRequest) -> tuple[bb.BenchMARLPolicy, int]:
    """One tiny training per algorithm (the default, batched env), and the env steps it took (counted in the engine)."""
    if not bb.benchmarl_available():
        pytest.skip("BenchMARL extra not installed (pip install sb3_mprs[benchmarl])")
    return _train_counting(request.param)


def _train_counting(algorithm: str, **kwargs: Any) -> tuple[bb.BenchMARLPolicy, int]:
    """``train_benchmarl`` on the tiny world, and how many world copies were stepped (one per copy per call)."""
    calls = {"steps": 0}
    original = SearchEngine.step

    def counting_step(self: SearchEngine, actions: np.ndarray) -> Any:
        calls["steps"] += self.n_copies
        return original(self, actions)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(SearchEngine, "step", counting_step)
        policy = bb.train_benchmarl(algorithm, "2v3", agent_steps=AGENT_STEPS, seed=0, **WORLD, **TINY, **kwargs)
    return policy, calls["steps"]


@requires_benchmarl
def test_the_pettingzoo_path_stays_selectable() -> None:
    """``env_backend="pettingzoo"`` trains on one-copy envs in BenchMARL's SerialEnv, with the same budget."""
    batched, batched_steps = _train_counting("qmix")
    policy, steps = _train_counting("qmix", env_backend="pettingzoo")
    assert steps == batched_steps == policy.budget.frames and policy.agent_steps == batched.agent_steps
    assert evaluate(policy, "2v3", n_episodes=2, seed=0, **WORLD).summary["detection_rate"]["n"] == 2


@requires_benchmarl
def test_trains_and_is_scored_by_evaluate(trained: tuple[bb.BenchMARLPolicy, int]) -> None:
    policy, _ = trained
    assert policy.algorithm in bb.BENCHMARL_ALGORITHMS and policy.train_seconds > 0
    result = evaluate(policy, "2v3", n_episodes=5, seed=0, **WORLD)
    for metric in ("detection_rate", "global_return", "episode_length"):
        s = result.summary[metric]
        assert s["n"] == 5 and all(math.isfinite(s[k]) for k in ("mean", "ci_low", "ci_high"))
    assert 0.0 <= result.summary["detection_rate"]["mean"] <= 1.0
    # greedy actions are deterministic: the same episodes score the same
    again = evaluate(policy, "2v3", n_episodes=5, seed=0, **WORLD)
    assert again.episodes == result.episodes
    # it acts on teams, so evaluate played the five together: the rows of one episode at a time
    assert acts_on_teams(policy) and evaluate(policy, "2v3", n_episodes=5, seed=0, n_envs=1, **WORLD).episodes == (
        result.episodes
    )


@requires_benchmarl
def test_budget_in_agent_steps(trained: tuple[bb.BenchMARLPolicy, int]) -> None:
    """One BenchMARL frame is one env step carrying every UAV: agent-steps = env steps * n_uavs."""
    policy, env_steps = trained
    assert env_steps == policy.budget.frames == AGENT_STEPS // 2
    assert policy.agent_steps == env_steps * policy.n_agents == AGENT_STEPS


@requires_benchmarl
def test_predict_forms(trained: tuple[bb.BenchMARLPolicy, int]) -> None:
    policy, _ = trained
    env = parallel_env("2v3", **WORLD)
    obs, _ = env.reset(seed=0)
    local = np.stack([obs[a]["local"] for a in env.possible_agents])
    actions, state = policy.predict({"local": local, "state": np.zeros((2, 9))})
    assert state is None and actions.shape == (2,) and actions.dtype == np.int64
    assert set(actions.tolist()) <= set(range(5))
    np.testing.assert_array_equal(policy.predict(local)[0], actions)
    assert not callable(policy)  # one calling convention: SB3's predict
    # two teams at once, each in agent order
    np.testing.assert_array_equal(policy.predict(np.concatenate([local, local]))[0], np.concatenate([actions] * 2))
    sampled, _ = policy.predict(local, deterministic=False)
    assert sampled.shape == (2,)
    with pytest.raises(ValueError, match="multiple of n_uavs=2"):
        policy.predict(local[:1])


@requires_benchmarl
def test_qmix_acts_greedily(trained: tuple[bb.BenchMARLPolicy, int]) -> None:
    policy, _ = trained
    if policy.algorithm != "qmix":
        pytest.skip("QMIX only")
    import torch
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    rng = np.random.default_rng(0)
    env = parallel_env("2v3", **WORLD)
    local = rng.random((16, 2, env.observation_space("uav_0")["local"].shape[0]), dtype=np.float32)
    td = TensorDict({"agents": TensorDict({"observation": torch.from_numpy(local)}, batch_size=(16, 2))}, [16])
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        out = policy.module(td)
    greedy = out["agents", "action_value"].argmax(-1).reshape(-1).numpy()
    np.testing.assert_array_equal(policy.predict(local.reshape(32, -1))[0], greedy)


@requires_benchmarl
def test_unknown_override_fields() -> None:
    with pytest.raises(ValueError, match=r"unknown ExperimentConfig field\(s\) \['learning_rate'\]"):
        bb.train_benchmarl("mappo", "2v3", 100, experiment_overrides={"learning_rate": 1e-3})
    with pytest.raises(ValueError, match=r"unknown QmixConfig field\(s\) \['mixer'\]"):
        bb.train_benchmarl("qmix", "2v3", 100, algorithm_overrides={"mixer": "vdn"})


@requires_benchmarl
def test_algorithm_and_model_overrides_are_checked_before_training() -> None:
    # each algorithm's own config: a MASAC field is no QMIX field
    with pytest.raises(ValueError, match=r"algorithm_overrides: unknown QmixConfig field\(s\) \['alpha_init'\]"):
        bb.train_benchmarl("qmix", "2v3", 100, algorithm_overrides={"alpha_init": 0.1})
    with pytest.raises(TypeError, match=r"MasacConfig.alpha_init must be a float, got '1' \(str\)"):
        bb.train_benchmarl("masac", "2v3", 100, algorithm_overrides={"alpha_init": "1"})
    with pytest.raises(ValueError, match=r"model_overrides: unknown MlpConfig field\(s\) \['cells'\]"):
        bb.train_benchmarl("masac", "2v3", 100, model_overrides={"cells": [8]})
    with pytest.raises(TypeError, match=r"MlpConfig.num_feature_dims must be an int, got 1.5 \(float\)"):
        bb.check_model_overrides({"num_feature_dims": 1.5})
    assert bb.check_algorithm_overrides(
        "masac", {"alpha_init": 1, "discrete_target_entropy_weight": 0.5, "coupled_discrete_values": False}
    ) == {"alpha_init": 1, "discrete_target_entropy_weight": 0.5, "coupled_discrete_values": False}
    assert bb.check_algorithm_overrides("qmix", None) == {}
    with pytest.raises(ValueError, match=r"unknown algorithm 'vdn'; choose one of \['qmix', 'masac', 'mappo'\]"):
        bb.check_algorithm_overrides("vdn", {})


def test_model_class_fields_take_a_torch_nn_name(monkeypatch: pytest.MonkeyPatch) -> None:
    resolved = options.resolve_model_overrides({"activation_class": "ReLU", "norm_class": None, "num_cells": [8]})
    assert resolved == {"activation_class": torch.nn.ReLU, "norm_class": None, "num_cells": [8]}
    assert options.resolve_model_overrides({"layer_class": torch.nn.Linear}) == {"layer_class": torch.nn.Linear}
    for bad in ("Relu", "functional", "init"):  # not a name, a module, a function
        with pytest.raises(ValueError, match=rf"\['activation_class'\] must name a torch.nn module class.*got '{bad}'"):
            bb.check_model_overrides({"activation_class": bad}, "--benchmarl-model")
    # without the extra nothing is known of the keys, but a class name is still checked
    monkeypatch.setattr(availability, "_import_error", lambda: "ModuleNotFoundError: No module named 'benchmarl'")
    assert bb.check_algorithm_overrides("masac", {"alpah": 1}) == {"alpah": 1}
    assert bb.check_model_overrides({"cells": 1}) == {"cells": 1}
    with pytest.raises(ValueError, match="must name a torch.nn module class"):
        bb.check_model_overrides({"activation_class": "Relu"})


@pytest.mark.parametrize(
    ("num_cells", "error", "match"),
    [
        ([64, "a"], TypeError, r"\['num_cells'\] must be a list of layer sizes, ints >= 1.*\[64, 'a'\] \(element 1"),
        ([64, 0], ValueError, r"\['num_cells'\] must be a list of layer sizes, ints >= 1.*\(element 1: 0\)"),
        ([64, True], TypeError, r".*element 1: True, bool"),
        (64, TypeError, r"\['num_cells'\] must be a list of layer sizes.*got 64 \(int\)"),
    ],
)
def test_model_layer_sizes_are_checked_one_by_one(num_cells: Any, error: type, match: str, monkeypatch) -> None:
    # issue 28: [64, "a"] passed the up-front checks, and the run failed in torch ('empty(): argument size')
    with pytest.raises(error, match=r"--benchmarl-model" + match):
        bb.check_model_overrides({"num_cells": num_cells}, "--benchmarl-model")
    from sb3_mprs.experiments.spec import RunSpec

    with pytest.raises(error, match=r"RunSpec.benchmarl_model_overrides\['num_cells'\] must be a list of layer"):
        RunSpec("qmix", "2v3", 0, 1000, 0, 1, benchmarl_model_overrides={"num_cells": num_cells})
    with pytest.raises(TypeError, match=r"\['norm_kwargs'\] must be None or an object"):
        bb.check_model_overrides({"norm_kwargs": [1]})
    good = {"num_cells": [8, 8], "norm_kwargs": None}
    assert bb.check_model_overrides(good) == good
    monkeypatch.setattr(availability, "_import_error", lambda: "ModuleNotFoundError: No module named 'benchmarl'")
    with pytest.raises(error):  # without the extra too
        bb.check_model_overrides({"num_cells": num_cells})


def test_reproduce_refuses_a_bad_layer_size_before_anything_runs(tmp_path: Path, capsys) -> None:
    from sb3_mprs.cli import main

    argv = ["reproduce", "table3", "--methods", "qmix", "--seeds", "0", "--budget", "2048", "--env", "grid_size=6"]
    argv += ["--workers", "0", "--no-progress", "--benchmarl-model", 'num_cells=[64,"a"]']
    argv += ["--out-dir", str(tmp_path / "exp"), "--report-dir", str(tmp_path / "rep")]
    assert main(argv) == 2
    assert "--benchmarl-model['num_cells'] must be a list of layer sizes" in capsys.readouterr().err
    assert not (tmp_path / "exp").exists()


@requires_benchmarl
def test_overrides_reach_benchmarl_configs(monkeypatch: pytest.MonkeyPatch) -> None:
    """What the bridge hands BenchMARL's ``Experiment``: the three configs with the overrides set (no training)."""
    from sb3_mprs.baselines.benchmarl_bridge import backend

    seen: dict = {}

    class Built(Exception):
        pass

    def experiment(**kwargs):
        seen.update(kwargs)
        raise Built

    monkeypatch.setattr(backend, "Experiment", experiment)
    with pytest.raises(Built):
        bb.train_benchmarl(
            "masac",
            "2v3",
            100,
            experiment_overrides={"off_policy_n_optimizer_steps": 7, "off_policy_memory_size": 50, "lr": 1e-4},
            algorithm_overrides={
                "discrete_target_entropy_weight": 0.5,
                "alpha_init": 0.1,
                "coupled_discrete_values": False,
            },
            model_overrides={"num_cells": [32], "activation_class": "ReLU"},
        )
    algorithm, model, exp = seen["algorithm_config"], seen["model_config"], seen["config"]
    assert (algorithm.discrete_target_entropy_weight, algorithm.alpha_init, algorithm.coupled_discrete_values) == (
        0.5,
        0.1,
        False,
    )
    assert algorithm.num_qvalue_nets == 2  # the rest stays BenchMARL's default
    assert model.num_cells == [32] and model.activation_class is torch.nn.ReLU
    assert (exp.off_policy_n_optimizer_steps, exp.off_policy_memory_size, exp.lr) == (7, 50, 1e-4)


@requires_benchmarl
def test_same_seed_same_policy(tmp_path: Path) -> None:
    kwargs = {"agent_steps": 400, "seed": 5, **WORLD, **TINY}
    first = bb.train_benchmarl("masac", "2v3", **kwargs)
    second = bb.train_benchmarl("masac", "2v3", save_dir=tmp_path, **kwargs)
    for (name, p), (_, q) in zip(first.module.named_parameters(), second.module.named_parameters(), strict=True):
        assert bool((p == q).all()), name
    # save_dir keeps BenchMARL's experiment folder: CSV logs and the final checkpoint
    assert second.save_dir is not None and second.save_dir.parent == tmp_path
    assert list(second.save_dir.glob("checkpoints/checkpoint_*.pt"))
    assert list(second.save_dir.rglob("*.csv"))
    assert first.save_dir is None


@requires_benchmarl
def test_periodic_evaluation_schedule_and_no_effect_on_training(tmp_path: Path) -> None:
    """``on_eval`` sees the policy in training on the run's schedule; scoring it changes nothing in training."""
    # 1000 frames in 4 iterations of 250 (500 agent-steps each)
    kwargs = {
        "agent_steps": AGENT_STEPS,
        "seed": 3,
        **WORLD,
        "model_overrides": TINY["model_overrides"],
        "experiment_overrides": {"off_policy_n_optimizer_steps": 5, "off_policy_collected_frames_per_batch": 250},
    }
    seen: list[tuple[int, float]] = []

    def on_eval(policy: bb.BenchMARLPolicy, agent_steps: int) -> None:
        assert isinstance(policy, bb.BenchMARLPolicy) and policy.algorithm == "qmix"
        result = evaluate(policy, "2v3", n_episodes=2, seed=0, **WORLD)
        seen.append((agent_steps, result.summary["global_return"]["mean"]))

    with_eval = bb.train_benchmarl("qmix", "2v3", on_eval=on_eval, eval_every=1200, save_dir=tmp_path, **kwargs)
    # before training, after the first iteration at or past 1200 (1500), and at the end (2000)
    assert [step for step, _ in seen] == [0, 1500, 2000]
    assert all(math.isfinite(value) for _, value in seen)
    # the last evaluation scored the trained policy
    final = evaluate(with_eval, "2v3", n_episodes=2, seed=0, **WORLD)
    assert final.summary["global_return"]["mean"] == seen[-1][1]
    without = bb.train_benchmarl("qmix", "2v3", **kwargs)
    for (name, p), (_, q) in zip(with_eval.module.named_parameters(), without.module.named_parameters(), strict=True):
        assert bool((p == q).all()), name
    # BenchMARL pickled the callback into its config.pkl without the experiment or the function
    assert with_eval.save_dir is not None
    with open(with_eval.save_dir / "config.pkl", "rb") as f:
        for _ in range(7):  # task, task config, algorithm, model, seed, experiment, critic model
            pickle.load(f)
        (callback,) = pickle.load(f)
    from sb3_mprs.baselines.benchmarl_bridge import backend

    assert type(callback) is backend.PeriodicEvaluation
    assert callback.on_eval is None and callback.experiment is None and callback.eval_every == 1200

    seen.clear()
    bb.train_benchmarl("qmix", "2v3", on_eval=on_eval, eval_every=0, **kwargs)
    assert [step for step, _ in seen] == [0, 2000]


if bb.benchmarl_available():  # at module level: BenchMARL pickles its callbacks into config.pkl
    from benchmarl.experiment.callback import Callback as _Callback

    class FirstBatchRewards(_Callback):
        """A BenchMARL callback keeping the rewards of the first collected batch: what the learner trains on."""

        def __init__(self) -> None:
            super().__init__()
            self.rewards: torch.Tensor | None = None

        def on_batch_collected(self, batch: Any) -> None:
            if self.rewards is None:
                self.rewards = batch["next", "agents", "reward"].clone()


@requires_benchmarl
def test_reward_scale_reaches_training_not_evaluation() -> None:
    """A run with ``reward_scale`` trains on the scaled rewards; ``on_eval`` scores in the world's units."""
    kwargs = {"agent_steps": 400, "seed": 2, **WORLD, **TINY}
    runs = {}
    for scale in (1.0, 0.25):  # a power of two: the scaled float32 rewards are exact
        seen: list[tuple[int, list]] = []
        first = FirstBatchRewards()

        def on_eval(policy: bb.BenchMARLPolicy, agent_steps: int, seen: list = seen) -> None:
            seen.append((agent_steps, evaluate(policy, "2v3", n_episodes=2, seed=0, **WORLD).episodes))

        policy = bb.train_benchmarl("qmix", "2v3", on_eval=on_eval, reward_scale=scale, callbacks=[first], **kwargs)
        runs[scale] = (policy, seen, first.rewards)
    (_, plain_eval, plain_rewards), (scaled, scaled_eval, scaled_rewards) = runs[1.0], runs[0.25]
    # the same first batch (same seed, no update yet), its rewards times the scale
    assert plain_rewards is not None and scaled_rewards is not None and bool((plain_rewards != 0).any())
    assert bool((scaled_rewards == plain_rewards * 0.25).all())
    # before any update both actors are the same: evaluated alike, so the evaluation is not scaled
    assert plain_eval[0][0] == scaled_eval[0][0] == 0
    assert plain_eval[0][1] == scaled_eval[0][1]
    # and the trained actor is scored in the same units by evaluate, as at the last on_eval
    assert scaled_eval[-1][1] == evaluate(scaled, "2v3", n_episodes=2, seed=0, **WORLD).episodes


def test_periodic_evaluation_arguments() -> None:
    with pytest.raises(ValueError, match=r"eval_every must be an int in \[0, inf\), got -1"):
        bb.train_benchmarl("qmix", "2v3", 100, on_eval=lambda p, s: None, eval_every=-1)
    with pytest.raises(TypeError, match="on_eval must be callable"):
        bb.train_benchmarl("qmix", "2v3", 100, on_eval=3)  # type: ignore[arg-type]


@requires_benchmarl
def test_load_benchmarl_reloads_the_trained_actor(tmp_path: Path) -> None:
    trained = bb.train_benchmarl("qmix", "2v3", agent_steps=400, seed=1, save_dir=tmp_path / "run", **WORLD, **TINY)
    assert trained.save_dir is not None
    # the checkpoint holds the networks, not the replay buffer
    (checkpoint,) = trained.save_dir.glob("checkpoints/checkpoint_*.pt")
    assert torch.load(checkpoint, weights_only=False)["buffer_agents"] is None
    before = {p.relative_to(trained.save_dir): p.stat().st_mtime_ns for p in trained.save_dir.rglob("*") if p.is_file()}
    # from the experiment folder, or from the save_dir holding it; also after moving it
    moved = tmp_path / "moved"
    (tmp_path / "run").rename(moved)
    for folder in (moved, moved / trained.save_dir.name):
        # BenchMARL's reload seeds torch, numpy and random globally: the caller's state comes back
        # (numpy's legacy global generator is the one BenchMARL's seed_everything reseeds)
        torch.manual_seed(123), np.random.seed(123), random.seed(123)  # noqa: NPY002
        expected = (torch.rand(1).item(), np.random.rand(), random.random())  # noqa: NPY002
        torch.manual_seed(123), np.random.seed(123), random.seed(123)  # noqa: NPY002
        loaded = bb.load_benchmarl(folder)
        assert (torch.rand(1).item(), np.random.rand(), random.random()) == expected  # noqa: NPY002

        assert loaded.algorithm == "qmix" and loaded.config == trained.config
        assert loaded.agent_steps == trained.agent_steps == 400
        for (name, p), (_, q) in zip(trained.module.named_parameters(), loaded.module.named_parameters(), strict=True):
            assert bool((p == q).all()), name
        again = evaluate(loaded, "2v3", n_episodes=3, seed=0, **WORLD)
        assert again.episodes == evaluate(trained, "2v3", n_episodes=3, seed=0, **WORLD).episodes
    # reloading wrote nothing into the run's folder
    reloaded_dir = moved / trained.save_dir.name
    after = {p.relative_to(reloaded_dir): p.stat().st_mtime_ns for p in reloaded_dir.rglob("*") if p.is_file()}
    assert after == before
    with pytest.raises(FileNotFoundError, match="not a BenchMARL experiment folder"):
        bb.load_benchmarl(tmp_path)

    # in a fresh interpreter, where nothing has imported the backend yet: unpickling config.pkl finds
    # the task class at its module path, and the reloaded actor acts as the trained one
    n_local = parallel_env("2v3", **WORLD).observation_space("uav_0")["local"].shape[0]
    np.save(tmp_path / "local.npy", np.random.default_rng(0).random((4, n_local), dtype=np.float32))
    proc = run_python(
        f"""
        import numpy as np
        from sb3_mprs.baselines.benchmarl_bridge import load_benchmarl

        policy = load_benchmarl({str(reloaded_dir)!r})
        print(policy.algorithm, policy.agent_steps, *policy.predict(np.load({str(tmp_path / "local.npy")!r}))[0])
        """
    )
    expected = trained.predict(np.load(tmp_path / "local.npy"))[0]
    assert proc.stdout.split() == ["qmix", "400", *map(str, expected)]


@requires_benchmarl
def test_load_benchmarl_reloads_a_run_saved_before_the_reward_scale(tmp_path: Path) -> None:
    """A ``config.pkl`` whose task config has no ``reward_scale`` (written before it existed) still reloads."""
    trained = bb.train_benchmarl(
        "qmix", "2v3", agent_steps=400, seed=1, save_dir=tmp_path, reward_scale=0.5, **WORLD, **TINY
    )
    assert trained.save_dir is not None
    path = trained.save_dir / "config.pkl"
    with open(path, "rb") as f:
        saved = [pickle.load(f) for _ in range(8)]  # task, task config, algorithm, model, seed, ...
    assert saved[1]["reward_scale"] == 0.5 and saved[0].config["reward_scale"] == 0.5
    for config in (saved[0].config, saved[1]):
        del config["reward_scale"]  # as before the scale existed: {"search": SearchConfig}
    with open(path, "wb") as f:
        for item in saved:
            pickle.dump(item, f)
    loaded = bb.load_benchmarl(trained.save_dir)
    assert loaded.algorithm == "qmix" and loaded.config == trained.config
    for (name, p), (_, q) in zip(trained.module.named_parameters(), loaded.module.named_parameters(), strict=True):
        assert bool((p == q).all()), name


@requires_benchmarl
def test_task_and_callback_are_module_level_classes() -> None:
    """BenchMARL pickles the task and the callbacks: they are ordinary classes at their real module path."""
    from sb3_mprs.baselines.benchmarl_bridge import backend

    for cls in (backend.UAVSearchTask, backend.PeriodicEvaluation):
        assert cls.__module__ == "sb3_mprs.baselines.benchmarl_bridge.backend" and "<" not in cls.__qualname__
        assert getattr(backend, cls.__qualname__) is cls
    task = bb.task_for("2v3", **WORLD)
    assert type(task) is backend.UAVSearchTask and task.name == "UAV_SEARCH_2V3"
    assert b"sb3_mprs.baselines.benchmarl_bridge.backend" in pickle.dumps(task)
    assert pickle.loads(pickle.dumps(task)).config == task.config
