"""The Python API is as strict as the command line, and model files cannot silently rot.

- model saves are atomic (a save that fails part-way leaves the previous file whole, and no temporary file);
- a zip of another algorithm (a plain SB3 ``PPO`` trained on the same world) or of another policy is refused
  on load, in one line, before anything is unpickled or scored;
- ``MPRSPPO``'s PPO arguments are checked by the table the specs and ``--algo`` use; ``learn`` needs a budget;
- ``make_vec_env`` refuses, before allocating, copies that would hold more than ``max_memory_bytes``.
"""

from __future__ import annotations

import errno
import io
import math
import os
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common import save_util
from stable_baselines3.common.policies import MultiInputActorCriticPolicy

from sb3_mprs import MPRSPPO, make_vec_env
from sb3_mprs.cli import main
from sb3_mprs.envs import make_config
from sb3_mprs.experiments import methods
from sb3_mprs.experiments.model_file import ModelFileError
from sb3_mprs.experiments.overrides import ALGO_CHECKS, check_algo_overrides
from sb3_mprs.experiments.spec import RunSpec
from sb3_mprs.mprs_ppo.arguments import PPO_CHECKS, check_ppo_arguments
from sb3_mprs.vec_env.memory import DEFAULT_MAX_MEMORY_BYTES, estimate_nbytes

th.set_num_threads(1)

TINY = dict(n_steps=16, batch_size=32, n_epochs=1)
WORLD = dict(grid_size=6, max_steps=20)


def tiny_env(n_envs: int = 1):
    return make_vec_env("2v3", n_envs=n_envs, seed=0, **WORLD)


def tiny_model(**kwargs) -> MPRSPPO:
    return MPRSPPO("MlpPolicy", tiny_env(), shaping="none", seed=0, device="cpu", **{**TINY, **kwargs})


@pytest.fixture(scope="module")
def zips(tmp_path_factory) -> dict[str, Path]:
    """A tiny MPRSPPO zip, a plain SB3 PPO zip trained on the same world, and an MPRSPPO zip of another policy."""
    root = tmp_path_factory.mktemp("zips")
    model = tiny_model()
    model.learn(32)
    model.save(root / "mprs.zip")
    ppo = PPO("MultiInputPolicy", tiny_env(), seed=0, device="cpu", **TINY)
    ppo.learn(32)
    ppo.save(root / "ppo.zip")
    other = MPRSPPO(MultiInputActorCriticPolicy, tiny_env(), shaping="none", seed=0, device="cpu", **TINY)
    other.save(root / "other_policy.zip")
    return {"mprs": root / "mprs.zip", "ppo": root / "ppo.zip", "other_policy": root / "other_policy.zip"}


# ------------------------------------------------------------------------------ atomic saves
def _fail_midway(monkeypatch, error: BaseException) -> None:
    """Make SB3's save write part of the zip, then fail (as a full disk or a kill does)."""

    def partial(obj, file, *args, **kwargs):
        file.write(b"\0" * 4096)
        raise error

    monkeypatch.setattr(save_util.th, "save", partial)


@pytest.mark.parametrize(
    "error", [OSError(errno.ENOSPC, "No space left on device"), KeyboardInterrupt()], ids=["disk-full", "interrupt"]
)
@pytest.mark.parametrize("name", ["model.zip", "model"])  # SB3 appends ".zip" to a name without a suffix
def test_a_failed_save_leaves_the_previous_model_whole(tmp_path, monkeypatch, error, name):
    model = tiny_model()
    model.save(tmp_path / name)
    target = tmp_path / "model.zip"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.zip"]
    before = target.read_bytes()
    model.learn(32)  # the model changes: a save that went through would write other bytes
    with monkeypatch.context() as patch:
        _fail_midway(patch, error)
        with pytest.raises(type(error)):
            model.save(tmp_path / name)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.zip"]  # no temporary file behind
    assert MPRSPPO.load(target, device="cpu").num_timesteps == 0  # the previous model, whole
    model.save(tmp_path / name)
    assert MPRSPPO.load(target, device="cpu").num_timesteps == model.num_timesteps


def test_a_save_is_fsynced_then_renamed_onto_its_name(tmp_path, monkeypatch):
    import sb3_mprs._files as files

    events: list[str] = []
    fsync, replace = os.fsync, os.replace
    monkeypatch.setattr(files.os, "fsync", lambda fd: (events.append("fsync"), fsync(fd))[1])
    monkeypatch.setattr(files.os, "replace", lambda a, b: (events.append(f"replace {Path(b).name}"), replace(a, b))[1])
    tiny_model().save(tmp_path / "deep" / "er" / "model")  # missing folders are created, as SB3 does
    assert events == ["fsync", "replace model.zip"]
    assert sorted(p.name for p in (tmp_path / "deep" / "er").iterdir()) == ["model.zip"]


def test_a_save_into_a_file_object_is_sb3s(tmp_path):
    """The checkpoints keep the model in memory (then write the checkpoint atomically): unchanged."""
    model = tiny_model()
    buffer = io.BytesIO()
    model.save(buffer)
    buffer.seek(0)
    assert MPRSPPO.load(buffer, device="cpu").n_steps == TINY["n_steps"]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_save_into_a_read_only_folder_leaves_the_old_file(tmp_path):
    model = tiny_model()
    model.save(tmp_path / "model.zip")
    before = (tmp_path / "model.zip").read_bytes()
    tmp_path.chmod(0o555)
    try:
        with pytest.raises(PermissionError):
            model.save(tmp_path / "model.zip")
    finally:
        tmp_path.chmod(0o755)
    assert (tmp_path / "model.zip").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.zip"]


def test_a_failed_export_leaves_the_previous_actor_whole(tmp_path, monkeypatch):
    from sb3_mprs.deploy import export, export_actor, load_actor

    model = tiny_model()
    path = export_actor(model, tmp_path / "actor.pt")
    before = path.read_bytes()

    def partial(module, file, **kwargs):
        Path(file).write_bytes(b"\0" * 4096)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(export.th.jit, "save", partial)
    with pytest.raises(OSError, match="No space"):
        export_actor(model, path)
    assert path.read_bytes() == before and load_actor(path).format == "torchscript"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["actor.pt"]


# ------------------------------------------------------------------------------ algorithm and policy on load
def test_mprsppo_load_refuses_a_plain_ppo_zip(zips):
    for given in (zips["ppo"], str(zips["ppo"]).removesuffix(".zip")):  # SB3 finds "<name>.zip" too
        with pytest.raises(ValueError) as caught:
            MPRSPPO.load(given, device="cpu")
        message = str(caught.value)
        assert "\n" not in message
        for piece in [str(zips["ppo"]), "was not saved by MPRSPPO", "PPO", "MultiInputActorCriticPolicy", "'shaping'"]:
            assert piece in message, (piece, message)
    with pytest.raises(ValueError, match="the BytesIO given was not saved by MPRSPPO"):
        MPRSPPO.load(io.BytesIO(zips["ppo"].read_bytes()), device="cpu")


def test_mprsppo_load_reads_its_own_zips_from_paths_and_file_objects(zips):
    assert MPRSPPO.load(zips["mprs"], device="cpu").num_timesteps == 32
    buffer = io.BytesIO(zips["mprs"].read_bytes())
    assert MPRSPPO.load(buffer, device="cpu").num_timesteps == 32  # the check leaves the buffer where it was
    # MPRSPPO takes any policy class: its own zip with another policy loads
    assert MPRSPPO.load(zips["other_policy"], device="cpu").policy_class is MultiInputActorCriticPolicy


def test_load_model_refuses_another_algorithm_or_policy_before_unpickling_the_model(zips, monkeypatch):
    def never(*args, **kwargs):
        raise AssertionError("MPRSPPO.load was called: the check came too late")

    monkeypatch.setattr(MPRSPPO, "load", never)
    config = make_config("2v3", **WORLD)
    with pytest.raises(ModelFileError) as caught:
        methods.load_model(zips["ppo"], config)
    message = str(caught.value)
    for piece in [str(zips["ppo"]), "is not an MPRSPPO model", "PPO", "MultiInputActorCriticPolicy", "expected"]:
        assert piece in message, (piece, message)
    with pytest.raises(ModelFileError) as caught:
        methods.load_model(zips["other_policy"], config)
    message = str(caught.value)
    for piece in ["policy MultiInputActorCriticPolicy", "not a CentralisedCriticPolicy", "MPRSPPO('MlpPolicy'"]:
        assert piece in message, (piece, message)


def test_evaluate_refuses_a_plain_ppo_zip_in_one_line(zips, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = main(["evaluate", str(zips["ppo"]), "--scenario", "2v3", "--env", "grid_size=6", "max_steps=20"])
    captured = capsys.readouterr()
    assert code == 2
    assert "Traceback" not in captured.err and "is not an MPRSPPO model" in captured.err
    assert len(captured.err.strip().splitlines()) == 1, captured.err
    assert "detection" not in captured.out  # nothing was scored


# ------------------------------------------------------------------------------ the algorithm's arguments
BAD_ARGUMENTS = [
    ({"gamma": 2.0}, ValueError, "gamma must be a finite number in (0, 1], got 2.0"),
    ({"gamma": 0.0}, ValueError, "gamma must be a finite number in (0, 1], got 0.0"),
    ({"gae_lambda": 1.5}, ValueError, "gae_lambda must be a finite number in [0, 1], got 1.5"),
    ({"clip_range": math.nan}, ValueError, "clip_range must be a finite number in (0, inf) or a schedule"),
    ({"clip_range": 0}, ValueError, "clip_range must be a finite number in (0, inf) or a schedule"),
    ({"clip_range_vf": -1.0}, ValueError, "clip_range_vf must be None, a finite number in (0, inf) or a schedule"),
    ({"ent_coef": math.nan}, ValueError, "ent_coef must be a finite number in [0, inf), got nan"),
    ({"ent_coef": -0.1}, ValueError, "ent_coef must be a finite number in [0, inf), got -0.1"),
    ({"vf_coef": math.inf}, ValueError, "vf_coef must be a finite number in [0, inf), got inf"),
    ({"learning_rate": 0.0}, ValueError, "learning_rate must be a finite number in (0, inf) or a schedule"),
    ({"learning_rate": "fast"}, TypeError, "learning_rate must be a finite number in (0, inf) or a schedule"),
    ({"n_steps": 0}, ValueError, "n_steps must be an int in [1, inf), got 0"),
    ({"batch_size": 1}, ValueError, "batch_size must be an int in [2, inf), got 1"),
    ({"n_epochs": 2.5}, TypeError, "n_epochs must be an int in [1, inf), got 2.5 (float)"),
    ({"max_grad_norm": 0.0}, ValueError, "max_grad_norm must be a finite number in (0, inf), got 0.0"),
    ({"target_kl": 0.0}, ValueError, "target_kl must be None or a finite number in (0, inf), got 0.0"),
    ({"normalize_advantage": 1}, TypeError, "normalize_advantage must be a bool, got 1 (int)"),
]


@pytest.mark.parametrize(("kwargs", "error", "message"), BAD_ARGUMENTS, ids=[str(k) for k, _, _ in BAD_ARGUMENTS])
def test_mprsppo_refuses_what_the_command_line_refuses(kwargs, error, message):
    with pytest.raises(error) as caught:
        MPRSPPO("MlpPolicy", tiny_env(), shaping="none", **kwargs)
    assert str(caught.value).startswith(message), str(caught.value)
    # the same check, in the same words, for a spec and for --algo
    (key, value), *_ = kwargs.items()
    if isinstance(value, float) and not math.isfinite(value):
        return  # a spec holds JSON, which has no NaN or infinity (refused by Overrides itself)
    with pytest.raises(error) as spec_error:
        RunSpec("none", "2v3", 0, 1000, 0, 1, algo_overrides=kwargs)
    assert str(spec_error.value) == f"RunSpec.algo_overrides[{key!r}] {str(caught.value).partition(' ')[2]}"


def test_the_arguments_are_checked_before_any_env_is_built(monkeypatch):
    import sb3_mprs.vec_env

    def never(*args, **kwargs):
        raise AssertionError("an env was built for a model that cannot be made")

    monkeypatch.setattr(sb3_mprs.vec_env, "make_vec_env", never)
    with pytest.raises(ValueError, match="gamma"):
        MPRSPPO("MlpPolicy", "2v3", gamma=2.0)


def test_one_table_for_the_api_the_specs_and_the_command_line():
    assert all(ALGO_CHECKS[key] is check for key, check in PPO_CHECKS.items())
    with pytest.raises(ValueError, match=r"^--algo clip_range must be a finite number in \(0, inf\)"):
        check_algo_overrides({"clip_range": -0.2}, "--algo {key}")


def test_schedules_and_the_range_ends_are_accepted():
    model = tiny_model(learning_rate=lambda progress: 1e-3 * progress, clip_range=lambda progress: 0.2, gamma=1.0)
    assert model.gamma == 1.0 and model.lr_schedule(1.0) == pytest.approx(1e-3)
    check_ppo_arguments({"gae_lambda": 0, "ent_coef": 0, "target_kl": None, "clip_range_vf": None, "seed": "other"})


@pytest.mark.parametrize(("total", "error"), [(0, ValueError), (-64, ValueError), (1e5, TypeError), (True, TypeError)])
def test_learn_needs_a_positive_int_budget(total, error):
    model = tiny_model()
    with pytest.raises(error, match=r"total_timesteps must be an int in \[1, inf\)"):
        model.learn(total)
    assert model.num_timesteps == 0


# ------------------------------------------------------------------------------ make_vec_env's memory
def test_make_vec_env_refuses_a_billion_copies_before_allocating():
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(ValueError) as caught:
            make_vec_env("4v6", n_envs=10**9)
        seconds = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert seconds < 5 and peak < 50 * 2**20  # no copy was made
    message = str(caught.value)
    for piece in ["n_envs=1000000000", "TiB", "a copy", f"max_memory_bytes={DEFAULT_MAX_MEMORY_BYTES}", "(4.0 GiB)"]:
        assert piece in message, (piece, message)
    with pytest.raises(ValueError, match="max_memory_bytes"):
        make_vec_env("4v6", n_envs=10**9, backend="supersuit")  # refused before SuperSuit makes a copy


def test_the_memory_limit_is_overridable():
    per_copy = estimate_nbytes(make_config("2v3", **WORLD), 1)
    with pytest.raises(ValueError, match=r"use at most 2 copies"):
        make_vec_env("2v3", n_envs=3, max_memory_bytes=2 * per_copy, **WORLD)
    assert make_vec_env("2v3", n_envs=2, max_memory_bytes=2 * per_copy, **WORLD).num_envs == 4
    assert make_vec_env("2v3", n_envs=3, max_memory_bytes=None, **WORLD).num_envs == 6
    with pytest.raises(TypeError, match="max_memory_bytes must be None or an int"):
        make_vec_env("2v3", n_envs=1, max_memory_bytes=4.0e9)


def test_the_estimate_is_what_the_copies_hold():
    """Per copy, what the VecEnv allocates once reset and stepped (measured) is the estimate, within 25%."""

    def held(n_envs: int) -> int:
        tracemalloc.start()
        try:
            venv = make_vec_env("4v6", n_envs=n_envs, seed=0)
            venv.reset()
            for _ in range(3):
                venv.step(np.zeros(venv.num_envs, dtype=np.int64))
            return tracemalloc.get_traced_memory()[0]
        finally:
            tracemalloc.stop()

    held(2)  # one-time allocations (caches, compiled kernels) out of the way
    measured = (held(40) - held(8)) / 32
    estimate = estimate_nbytes(make_config("4v6"), 1)
    assert 0.8 < measured / estimate < 1.25, (measured, estimate)


# ------------------------------------------------------------------------------ sweep 3 of issue 28
def test_evaluate_takes_seeds_in_trains_range_and_names_seed():
    from sb3_mprs import evaluate

    def still(local):
        return np.zeros(len(local), dtype=np.int64)

    # numpy's "Seed must be between 0 and 2**32 - 1" came from the second episode, though seed said [0, inf)
    for seed in (2**31, 2**40):
        with pytest.raises(ValueError, match=rf"^seed must be an int in \[0, 2147483647\], got {seed}$"):
            evaluate(still, "2v3", n_episodes=2, seed=seed, **WORLD)
    with pytest.raises(ValueError, match=r"^n_episodes must be an int in \[1, 2147483647\]"):
        evaluate(still, "2v3", n_episodes=2**31, **WORLD)
    last = evaluate(still, "2v3", n_episodes=2, seed=2**31 - 1, **WORLD)  # its episodes run to 2**31
    assert [row["seed"] for row in last.episodes] == [2**31 - 1, 2**31]


@pytest.mark.parametrize("env", ["4v7", "not an env", ""])
def test_mprsppo_names_the_scenarios_for_a_mistyped_one(env):
    # gymnasium's NameNotFound / "Malformed environment ID" named no scenario
    with pytest.raises(ValueError, match=rf"^env must be .* a scenario name in \['2v3', .*got {env!r}"):
        MPRSPPO("MlpPolicy", env, shaping="none")


def test_mprsppo_still_takes_a_registered_gymnasium_id():
    from stable_baselines3.common.policies import ActorCriticPolicy

    model = MPRSPPO(ActorCriticPolicy, "CartPole-v1", shaping="none", n_steps=16, batch_size=16, device="cpu")
    assert model.env.num_envs == 1


@pytest.mark.parametrize("observation", [[0.0] * 62, np.zeros(62, dtype=np.float32)])
def test_predict_on_a_flat_observation_says_a_dict_is_expected(observation):
    # SB3 raised a bare IndexError ("only integers, slices ... are valid indices")
    with pytest.raises(TypeError, match=r"^observation must be a dict observation with keys \['local', 'state'\]"):
        tiny_model().predict(observation)
