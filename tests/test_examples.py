"""The example scripts run end to end on tiny budgets."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_train_example(tmp_path):
    train = load("train")
    summary = train.main(
        train.Args(scenario="2v3", timesteps=4096, n_envs=2, eval_episodes=2, out_dir=str(tmp_path / "run"))
    )
    assert 0.0 <= summary["detection_rate"]["mean"] <= 1.0
    for name in ("model.zip", "progress.csv", "episode.gif", "trajectory.png"):
        assert (tmp_path / "run" / name).stat().st_size > 0, name
    assert list((tmp_path / "run").glob("events.out.tfevents.*")), "no TensorBoard events"
    compare = load("compare_baselines")
    results = compare.main(["--scenario", "2v3", "--episodes", "3", "--models", str(tmp_path / "run" / "model.zip")])
    assert set(results) == {"random", "scanline", "greedy belief", "MPRSPPO model"}


@pytest.mark.parametrize("missing", ["nowhere.zip"])
def test_compare_skips_missing_models(missing, capsys):
    compare = load("compare_baselines")
    results = compare.main(["--scenario", "2v3", "--episodes", "2", "--models", missing])
    assert "skipping nowhere.zip" in capsys.readouterr().out and len(results) == 3


def test_evaluate_and_render_a_saved_model(tmp_path):
    from sb3_mprs import MPRSPPO, make_vec_env

    model = MPRSPPO("MlpPolicy", make_vec_env("2v3", n_envs=1, seed=0), n_steps=16, batch_size=32, seed=0)
    model.save(tmp_path / "m.zip")
    example = load("evaluate_and_render")
    result = example.main(
        ["--model", str(tmp_path / "m.zip"), "--scenario", "2v3", "--episodes", "2", "--out-dir", str(tmp_path / "o")]
    )
    assert len(result.episodes) == 2
    assert (tmp_path / "o" / "episode.gif").stat().st_size > 0 and (tmp_path / "o" / "trajectory.png").exists()
