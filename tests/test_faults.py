"""Faults found by an independent sweep of bad inputs (issue 28): each ends in one clear error, nothing lost."""

from __future__ import annotations

import gzip
import sys
from pathlib import Path

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo import ParallelEnv

from sb3_mprs import MPRSPPO, make_vec_env
from sb3_mprs.experiments.overrides import parse_overrides
from sb3_mprs.experiments.storage import DamagedFileError, read_rows


@pytest.fixture(scope="module")
def model() -> MPRSPPO:
    return MPRSPPO("MlpPolicy", make_vec_env("2v3", n_envs=1, seed=0, grid_size=6), n_steps=16, batch_size=32)


def test_saving_onto_a_folder_is_an_error_not_a_save_elsewhere(model, tmp_path):
    (tmp_path / "model.zip").mkdir()
    with pytest.raises(IsADirectoryError, match=r"model.zip: it is a folder; give a file path"):
        model.save(tmp_path / "model.zip")
    assert not (tmp_path / "model.zip_2").exists()


def test_saving_to_an_empty_path_is_an_error_not_a_dotted_file(model, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=r"^cannot save the model to '': the path is empty"):
        model.save("")  # wrote '..zip' into the current folder
    with pytest.raises(IsADirectoryError, match=r"cannot save the model to '\.': it is a folder"):
        model.save(Path(""))
    assert list(tmp_path.iterdir()) == []


def test_loading_a_cut_zip_names_the_file(model, tmp_path):
    model.save(tmp_path / "m.zip")
    data = (tmp_path / "m.zip").read_bytes()
    (tmp_path / "half.zip").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"half.zip is not a complete (zip archive|SB3 model zip)"):
        MPRSPPO.load(tmp_path / "half.zip")


def test_learn_without_an_env_says_how_to_give_one(model, tmp_path):
    model.save(tmp_path / "m.zip")
    loaded = MPRSPPO.load(tmp_path / "m.zip")
    with pytest.raises(ValueError, match=r"MPRSPPO.learn needs an env: .*set_env\(env\)"):
        loaded.learn(32, reset_num_timesteps=False)


def test_a_cut_gzip_log_is_a_damaged_file(tmp_path):
    path = tmp_path / "progress.csv.gz"
    data = gzip.compress(b"a,b\n" + b"".join(f"{i},{i * i}\n".encode() for i in range(3000)))
    path.write_bytes(data[: len(data) // 2])  # a copy that stopped half-way
    with pytest.raises(DamagedFileError, match=r"progress.csv.gz: cannot be read to its end \(EOFError"):
        read_rows(path, {})


def test_a_key_given_twice_in_one_option_is_refused():
    with pytest.raises(ValueError, match=r"--env sets 'grid_size' twice \(grid_size=6 and 'grid_size=8'\)"):
        parse_overrides(["grid_size=6", "grid_size=8"], "--env")


class NaNs(ParallelEnv):
    """One agent whose observation turns NaN at step 2."""

    metadata = {"name": "nans_v0"}
    render_mode = None
    possible_agents = ["a"]

    def observation_space(self, agent):
        return spaces.Box(-1, 1, (2,), np.float32)

    def action_space(self, agent):
        return spaces.Discrete(2)

    def reset(self, seed=None, options=None):
        self.t, self.agents = 0, ["a"]
        return {"a": np.zeros(2, np.float32)}, {"a": {}}

    def step(self, actions):
        self.t += 1
        obs = np.full(2, np.nan if self.t == 2 else 0.0, np.float32)
        return {"a": obs}, {"a": 0.0}, {"a": False}, {"a": False}, {"a": {}}


def test_a_foreign_env_observing_nan_is_named_at_its_step():
    venv = make_vec_env(NaNs, n_envs=1, seed=0)
    venv.reset()
    venv.step(np.zeros(1, dtype=np.int64))
    with pytest.raises(ValueError, match=r"agent 'a' observes non-finite values at step 2"):
        venv.step(np.zeros(1, dtype=np.int64))


@pytest.mark.skipif(not sys.platform.startswith("linux") or not Path("/proc").is_dir(), reason="needs /proc")
def test_an_out_dir_that_cannot_be_created_is_a_usage_error_even_for_root(capsys):
    from sb3_mprs.cli import main

    code = main(["train", "--method", "none", "--scenario", "2v3", "--budget", "512", "--out-dir", "/proc/sb3x/run"])
    err = capsys.readouterr().err
    assert code == 2 and "--out-dir '/proc/sb3x/run' cannot be created in '/proc'" in err


def test_n_envs_that_would_not_fit_is_a_usage_error(capsys, tmp_path):
    from sb3_mprs.cli import main

    argv = ["train", "--scenario", "2v3", "--n-envs", "100000000", "--out-dir", str(tmp_path / "run")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--n-envs 100000000 copies of this world would hold about" in err and "give --n-envs" in err
    assert not (tmp_path / "run").exists()  # refused before anything is written


def test_a_spec_json_of_another_run_beside_a_model_is_not_taken_for_its_world(model, tmp_path, capsys):
    import json

    from sb3_mprs.cli import main

    folder = tmp_path / "m"
    model.save(folder / "model.zip")  # a 2v3 model on a 6 x 6 grid ...
    (folder / "spec.json").write_text(json.dumps({"scenario": "4v6", "env_overrides": {"grid_size": 6}}))
    argv = ["evaluate", str(folder / "model.zip"), "--scenario", "4v6", "--env", "grid_size=6", "--episodes", "1"]
    assert main(argv) == 2  # ... beside the spec of a 4v6 run: the advice must not be the command just refused
    err = capsys.readouterr().err
    assert "run it with --scenario 4v6" not in err and "does not record this model's world" in err


def test_memory_and_layout_mistakes_are_usage_errors(capsys, tmp_path):
    from sb3_mprs.cli import main

    assert main(["train", "--algo", "n_steps=1000000000000", "--out-dir", str(tmp_path / "a")]) == 2
    assert "rollout buffer of about" in capsys.readouterr().err and not (tmp_path / "a").exists()
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "runs").write_text("not a folder")
    assert main(["reproduce", "table3", "--out-dir", str(tmp_path / "b"), "--no-progress"]) == 2
    assert "holds a file named runs" in capsys.readouterr().err


def test_a_bad_net_arch_is_named(capsys):
    env = make_vec_env("2v3", n_envs=1, seed=0)
    with pytest.raises(TypeError, match=r"policy_kwargs\['net_arch'\] must be a list of layer sizes"):
        MPRSPPO("MlpPolicy", env, policy_kwargs={"net_arch": "x"})
    with pytest.raises(ValueError, match=r"n_steps=100000000000 x 2 env slots would make a rollout buffer"):
        MPRSPPO("MlpPolicy", env, n_steps=10**11)
    MPRSPPO("MlpPolicy", env, policy_kwargs={"net_arch": dict(pi=[32], vf=[32])})  # SB3's dict form is fine


def test_evaluating_a_model_on_another_world_names_both(model):
    from sb3_mprs import evaluate

    with pytest.raises(ValueError, match=r"the model observes \{'local': \(62,\).*this world \{'local': \(251,\)"):
        evaluate(model, "2v3", n_episodes=1)
    assert evaluate(model, "2v3", n_episodes=1, grid_size=6).summary["detection_rate"]["n"] == 1


@pytest.mark.skipif(not sys.platform.startswith("linux") or not Path("/proc").is_dir(), reason="needs /proc")
def test_an_out_file_that_cannot_be_written_is_refused_before_scoring(capsys):
    from sb3_mprs.cli import main

    assert main(["evaluate", "scanline", "--scenario", "2v3", "--episodes", "1", "--out", "/proc/x.csv"]) == 2
    assert "--out '/proc/x.csv' cannot be written" in capsys.readouterr().err


def test_a_spec_json_that_does_not_fit_the_model_is_not_advised(model, tmp_path, capsys):
    import json

    from sb3_mprs.cli import main

    folder = tmp_path / "m"
    model.save(folder / "model.zip")  # 2v3 on a 6 x 6 grid, beside a spec.json that claims 4v6 on 6 x 6
    (folder / "spec.json").write_text(json.dumps({"scenario": "4v6", "env_overrides": {"grid_size": 6}}))
    assert main(["evaluate", str(folder / "model.zip"), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "--scenario 4v6" not in err and "--scenario 2v3" in err


def test_a_foreign_env_without_render_mode_and_an_env_instead_of_a_factory(tmp_path):
    class Bare(NaNs):
        pass

    del NaNs.render_mode  # PettingZoo's API has it; an env without one used to fail inside SuperSuit
    try:
        venv = make_vec_env(Bare, n_envs=1, seed=0)
        assert venv.reset()["local"].shape == (1, 2)
    finally:
        NaNs.render_mode = None
    with pytest.raises(TypeError, match=r"pass a zero-argument callable that makes one .*not the env itself \(NaNs\)"):
        make_vec_env(NaNs(), n_envs=1)


def test_team_eval_callback_refuses_an_eval_env_of_another_world_before_training(model):
    from sb3_mprs import TeamEvalCallback

    callback = TeamEvalCallback(make_vec_env("2v3", n_envs=1, seed=1), eval_freq=10)  # a 15 x 15 world
    with pytest.raises(ValueError, match=r"TeamEvalCallback's eval env observes .* the model .*build the eval env"):
        model.learn(32, callback=callback)
    with pytest.raises(ValueError, match=r"TeamEvalCallback.n_eval_episodes must be an int in \[1, inf\)"):
        TeamEvalCallback(make_vec_env("2v3", n_envs=1, seed=1, grid_size=6), n_eval_episodes=0)


@pytest.mark.parametrize(("freq", "error"), [(0, ValueError), (-5, ValueError), (2.5, TypeError), (True, TypeError)])
def test_team_eval_callback_refuses_an_eval_freq_that_never_evaluates(freq, error):
    from sb3_mprs import TeamEvalCallback

    # SB3 took eval_freq=0 or -5, and learn() ran to its end without one evaluation
    with pytest.raises(error, match=rf"^TeamEvalCallback.eval_freq must be an int in \[1, inf\), got {freq}"):
        TeamEvalCallback(make_vec_env("2v3", n_envs=1, seed=1, grid_size=6), eval_freq=freq)


def test_a_foreign_env_with_too_many_copies_is_refused_before_any_is_made():
    with pytest.raises(ValueError, match=r"n_envs=10000000 copies of this env would hold about .*use at most \d+"):
        make_vec_env(NaNs, n_envs=10**7)
    assert make_vec_env(NaNs, n_envs=3, max_memory_bytes=None).num_envs == 3


@pytest.mark.parametrize(
    ("kwargs", "piece"),
    [
        ('{"net_arch": "x"}', "--algo policy_kwargs['net_arch'] must be a list of layer sizes"),
        ('{"foo": 1}', "--algo policy_kwargs: unknown key(s) ['foo']"),
        ('{"ortho_init": "yes"}', "--algo policy_kwargs['ortho_init'] must be a bool"),
    ],
)
def test_bad_policy_kwargs_are_a_usage_error_before_anything_is_written(kwargs, piece, capsys, tmp_path):
    from sb3_mprs.cli import main

    out = tmp_path / "run"
    tiny = ["--scenario", "2v3", "--env", "grid_size=6", "--budget", "128", "--n-envs", "1", "--eval-episodes", "1"]
    argv = ["train", *tiny, "--no-progress", "--algo", "n_steps=64", "batch_size=64", f"policy_kwargs={kwargs}"]
    assert main([*argv, "--out-dir", str(out)]) == 2
    err = capsys.readouterr().err
    assert piece in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()  # refused before spec.json (or anything) is written


def test_every_policy_kwarg_a_spec_may_set_is_an_argument_of_the_policy():
    import inspect

    from stable_baselines3.common.policies import ActorCriticPolicy

    from sb3_mprs.mprs_ppo.arguments import POLICY_KWARGS_CHECKS
    from sb3_mprs.policies import CentralisedCriticPolicy

    taken = {*inspect.signature(ActorCriticPolicy.__init__).parameters}
    taken |= {*inspect.signature(CentralisedCriticPolicy.__init__).parameters}
    assert set(POLICY_KWARGS_CHECKS) <= taken - {"self", "observation_space", "action_space", "lr_schedule"}


def test_a_folder_where_train_writes_a_file_is_a_usage_error_before_training(capsys, tmp_path):
    from sb3_mprs.cli import main

    out = tmp_path / "run"
    (out / "model.zip").mkdir(parents=True)  # a folder under the model's name: SB3's save failed after training
    tiny = ["--scenario", "2v3", "--env", "grid_size=6", "--budget", "128", "--n-envs", "1", "--eval-episodes", "1"]
    argv = ["train", "--method", "none", *tiny, "--no-progress", "--algo", "n_steps=64", "batch_size=64"]
    assert main([*argv, "--out-dir", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"sb3-mprs: error: --out-dir {str(out)!r} holds a folder named model.zip") and "\n" == err[-1]
    assert str(out / "model.zip") in err and len(err.splitlines()) == 1
    assert sorted(p.name for p in out.iterdir()) == ["model.zip"]  # nothing written, nothing trained

    from sb3_mprs.cli.options import TRAIN_FILES
    from sb3_mprs.experiments import methods, progress_log
    from sb3_mprs.experiments.runner.folders import RESULTS, SPEC, TRAJECTORY

    assert set(TRAIN_FILES) == {methods.MODEL, SPEC, RESULTS, progress_log.PLAIN, TRAJECTORY}  # the runner's names


@pytest.mark.parametrize(
    ("kwargs", "piece"),
    [
        ('{"foo": 1}', "--algo warm_start_kwargs: unknown key(s) ['foo']; allowed: ['batch_size', 'bc_coef'"),
        ('{"steps": 0}', "--algo warm_start_kwargs['steps'] must be an int in [1, inf), got 0"),
        ('{"learning_rate": 0}', "--algo warm_start_kwargs['learning_rate'] must be a finite number in (0, inf)"),
        ("[1]", "--algo warm_start_kwargs must be a JSON object"),
    ],
)
def test_bad_warm_start_kwargs_are_a_usage_error_before_anything_is_written(kwargs, piece, capsys, tmp_path):
    from sb3_mprs.cli import main

    out = tmp_path / "run"
    tiny = ["--scenario", "2v3", "--env", "grid_size=6", "--budget", "128", "--n-envs", "1", "--eval-episodes", "1"]
    algo = ["n_steps=64", "batch_size=64", "warm_start=greedy", f"warm_start_kwargs={kwargs}"]
    assert main(["train", *tiny, "--no-progress", "--algo", *algo, "--out-dir", str(out)]) == 2
    err = capsys.readouterr().err
    assert piece in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()  # refused before spec.json (or anything) is written


def test_the_torch_free_warm_start_checks_are_the_configs_fields():
    import dataclasses

    from sb3_mprs.mprs_ppo.arguments import WARM_START_CHECKS
    from sb3_mprs.mprs_ppo.warm_start import WarmStartConfig

    assert list(WARM_START_CHECKS) == [f.name for f in dataclasses.fields(WarmStartConfig)]


@pytest.mark.parametrize("name", ["experiment.json", "results.csv"])
@pytest.mark.parametrize("only", [True, False], ids=["report-only", "runs"])
def test_a_folder_where_reproduce_writes_its_summary_is_a_usage_error_before_any_run(name, only, capsys, tmp_path):
    from sb3_mprs.cli import main

    out = tmp_path / "out"
    (out / "table3" / name).mkdir(parents=True)  # experiment.json: silent, then failed once every run was done
    tiny = ["--methods", "scanline", "--seeds", "0", "--budget", "2048", "--eval-every", "1024", "--eval-episodes", "2"]
    argv = ["reproduce", "table3", *tiny, "--env", "grid_size=6", "--workers", "0", "--no-progress"]
    argv += ["--report-only" if only else "--no-report", "--out-dir", str(out), "--report-dir", str(tmp_path / "rep")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"sb3-mprs: error: --out-dir {str(out)!r} holds a folder named table3/{name}")
    assert f"move or delete {str(out / 'table3' / name)!r}" in err and len(err.splitlines()) == 1
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) == ["table3", f"table3/{name}"]  # nothing else

    from sb3_mprs.cli.options import EXPERIMENT_FILES
    from sb3_mprs.experiments.runner import resume

    assert EXPERIMENT_FILES == resume.EXPERIMENT_FILES  # the runner's names


def _with_policy_weights(model: MPRSPPO, state: dict, path: Path) -> Path:
    """A copy of ``model``'s zip at ``path`` whose policy.pth holds ``state`` (the sweep's E04)."""
    import io
    import zipfile

    import torch

    model.save(path.with_name("good.zip"))
    buffer = io.BytesIO()
    torch.save(state, buffer)
    with zipfile.ZipFile(path.with_name("good.zip")) as good, zipfile.ZipFile(path, "w") as forged:
        for name in good.namelist():
            forged.writestr(name, buffer.getvalue() if name == "policy.pth" else good.read(name))
    return path


def test_a_model_whose_weights_do_not_fit_its_policy_is_not_loaded(model, tmp_path, recwarn):
    import torch

    from sb3_mprs.mprs_ppo.saving import ModelWeightsError

    forged = _with_policy_weights(model, {"x": torch.zeros(3)}, tmp_path / "m.zip")
    # SB3 retried without exact_match after a warning, and the model flew on its untrained weights
    with pytest.raises(
        ModelWeightsError, match=r"m.zip's weights do not fit its policy \(missing: policy\..*unexpected: policy\.x\)"
    ):
        MPRSPPO.load(forged)
    state = dict(model.policy.state_dict())
    key = next(iter(state))
    other = _with_policy_weights(model, {**state, key: torch.zeros(1, 1)}, tmp_path / "shape.zip")
    with pytest.raises(ValueError, match=rf"of another shape: policy\.{key} \[1, 1\]"):
        MPRSPPO.load(other)
    assert not [w for w in recwarn if "exact_match" in str(w.message)]
    MPRSPPO.load(tmp_path / "good.zip")  # a model's own weights load as before


def test_evaluating_a_model_whose_weights_do_not_fit_is_a_usage_error(model, tmp_path, capsys):
    import torch

    from sb3_mprs.cli import main

    forged = _with_policy_weights(model, {"x": torch.zeros(3)}, tmp_path / "m" / "model.zip")
    assert main(["evaluate", str(forged), "--scenario", "2v3", "--env", "grid_size=6", "--episodes", "1"]) == 2
    out, err = capsys.readouterr()
    assert err.startswith("sb3-mprs: error: ") and len(err.splitlines()) == 1 and out == ""
    assert "model.zip's weights do not fit its policy (missing: " in err and "unexpected: policy.x" in err
