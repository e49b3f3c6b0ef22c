"""The ``sb3-mprs`` command: help, usage errors (exit 2 with the allowed values), and tiny real runs."""

from __future__ import annotations

from typing import get_args

import pytest
import torch

from sb3_mprs import cli
from sb3_mprs.baselines import benchmarl_bridge
from sb3_mprs.cli import SUBCOMMANDS, main, options
from sb3_mprs.cli.parse import parse_args
from sb3_mprs.envs import SCENARIOS
from sb3_mprs.experiments.metrics import ROW_TYPES
from sb3_mprs.experiments.spec import EXPERIMENTS, METHODS, TRAINABLE_METHODS
from sb3_mprs.experiments.storage import read_rows

torch.set_num_threads(1)

TINY_WORLD = ["--scenario", "2v3", "--env", "grid_size=6"]


def output(capsys) -> str:
    captured = capsys.readouterr()
    return captured.out + captured.err


def test_cli_choices_match_the_registries():
    assert get_args(options.Scenario) == tuple(SCENARIOS)
    assert get_args(options.Method) == METHODS
    assert get_args(options.TrainableMethod) == TRAINABLE_METHODS
    assert get_args(options.ExperimentName) == tuple(EXPERIMENTS)


_NO_TORCH = """
import contextlib, io, sys
import sb3_mprs.cli
from sb3_mprs.cli import main
assert "torch" not in sys.modules and "stable_baselines3" not in sys.modules, "imported"
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    codes = [main([*argv, "--help"]) for argv in ([], ["train"], ["reproduce"])]
    codes.append(main(["train", "--method", "foo"]))  # a usage error
assert codes == [0, 0, 0, 2], codes
heavy = sorted(m for m in ("torch", "stable_baselines3") if m in sys.modules)
assert not heavy, f"parsed with {heavy} imported"
"""


def test_import_help_and_usage_errors_do_not_import_torch():
    """``sb3-mprs --help`` and a usage error are quick: torch and SB3 are imported only after parsing."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[1])  # this checkout's package, whatever is installed
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")])))
    proc = subprocess.run([sys.executable, "-c", _NO_TORCH], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]


@pytest.mark.parametrize("argv", [["--help"]] + [[name, "--help"] for name in SUBCOMMANDS])
def test_help_exits_0(argv, capsys):
    assert main(argv) == 0
    text = output(capsys)
    assert "usage: sb3-mprs" in text
    if argv[0] == "train":
        assert "training budget in agent-steps" in text  # from the field's docstring


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["train", "--method", "foo"], ["foo", "mprs", "none", "qmix"]),
        (["train", "--scenario", "9v9"], ["9v9", "2v3", "4v6", "6v9"]),
        (["train", "--method", "scanline"], ["scanline", "mprs"]),  # heuristics are not trained
        (["train", "--budget", "0"], ["--budget must be an int in [1, inf), got 0"]),
        (["train", "--env", "gridsize=6"], ["gridsize", "grid_size"]),
        (["train", "--env", "grid_size"], ["KEY=VALUE"]),
        (["reproduce", "table9"], ["table9", "table3", "table5", "table6", "fig10", "fig12"]),
        (["reproduce", "table3", "--methods", "mprs", "foo"], ["foo", "scanline"]),
        (["reproduce", "table3", "--backend", "slurm"], ["slurm", "local", "ray"]),
        (["reproduce", "table3", "--address", "auto"], ["address is for --backend ray"]),
        (["evaluate", "missing.zip"], ["missing.zip", "scanline", "greedy", "random"]),
        (
            ["evaluate", "scanline", "--cooperative", "7"],
            ["--cooperative (UAVs of 4v6) must be None or an int in [0, 4], got 7"],
        ),
        (["evaluate", "scanline", "--episodes", "0"], ["--episodes must be an int in [1, 2147483647], got 0"]),
        (["render", "scanline", "--gif", "None", "--png", "None"], ["--gif or --png"]),
        (["bench", "--workers", "0"], ["--workers must be an int in [1, inf), got 0"]),
        (["reproduce", "table3", "--workers", "-1"], ["--workers must be None or an int in [0, inf)"]),
        (["train", "--method", "mprs", "--benchmarl", "lr=0.001"], ["--benchmarl applies to the BenchMARL methods"]),
        (["train", "--method", "masac", "--benchmarl", "max_n_frames=5"], ["may not set ['max_n_frames']"]),
        (["reproduce", "table3", "--benchmarl", "lr"], ["--benchmarl takes KEY=VALUE"]),
        (["reproduce", "table5", "--benchmarl", "lr=0.001"], ["table5 runs none of them (methods mprs,"]),
        (["reproduce", "table3", "--methods", "scanline", "--shaping", "scale=3"], ["table3 runs none of them"]),
        (["reproduce", "table3", "--shaping", "scal=3"], ["scal"]),
        (["reproduce", "table3", "--algo", "n_steps=0"], ["n_steps", "got 0"]),
        (["reproduce", "table3", "--checkpoint-every", "-5"], ["--checkpoint-every", "got -5"]),
        (
            ["reproduce", "table3", "--benchmarl-algo", "alpha_init=0.1"],
            ["--benchmarl-algo 'alpha_init=0.1': name the algorithm, as <algorithm>.alpha_init=VALUE", "masac, qmix"],
        ),
        (
            ["reproduce", "table3", "--methods", "masac", "--benchmarl-algo", "qmix.mixing_embed_dim=8"],
            ["'qmix' is not a BenchMARL method of these runs; they hold masac"],
        ),
        (["reproduce", "table3", "--benchmarl-algo", "masac."], ["--benchmarl-algo takes [ALGO.]KEY=VALUE"]),
        (
            ["reproduce", "table5", "--benchmarl-algo", "masac.alpha_init=0.1"],
            ["--benchmarl-algo applies to the qmix/masac runs, and table5 runs none of them"],
        ),
        (
            ["reproduce", "table5", "--benchmarl-model", "num_cells=[8]"],
            ["--benchmarl-model applies to the qmix/masac runs, and table5 runs none of them"],
        ),
        (
            ["train", "--method", "none", "--benchmarl-algo", "alpha_init=0.1"],
            ["--benchmarl-algo applies to the BenchMARL methods (qmix, masac), not to 'none'"],
        ),
        (
            ["train", "--method", "masac", "--benchmarl-algo", "qmix.mixing_embed_dim=8"],
            ["'qmix' is not a BenchMARL method of these runs; they hold masac"],
        ),
        (
            ["train", "--method", "masac", "--benchmarl-model", "activation_class=Relu"],
            ["--benchmarl-model['activation_class'] must name a torch.nn module class", "got 'Relu'"],
        ),
        (
            ["train", "--method", "mprs", "--benchmarl-reward-scale", "0.1"],
            ["--benchmarl-reward-scale applies to the BenchMARL methods (qmix, masac), not to 'mprs'"],
        ),
        (
            ["reproduce", "table5", "--benchmarl-reward-scale", "0.1"],
            ["--benchmarl-reward-scale applies to the qmix/masac runs, and table5 runs none of them"],
        ),
        (
            ["train", "--method", "masac", "--benchmarl-reward-scale", "0"],
            ["--benchmarl-reward-scale must be a finite number in (0, inf), got 0.0"],
        ),
        (
            ["reproduce", "table3", "--benchmarl-reward-scale", "nan"],
            ["--benchmarl-reward-scale must be a finite number in (0, inf), got nan"],
        ),
        (["train", "--method", "qmix", "--benchmarl-reward-scale", "small"], ["--benchmarl-reward-scale", "small"]),
        (
            ["train", "--final-eval-episodes", "20"],
            ["--final-eval-episodes must be None or an int in [21, inf) (more than eval_episodes=20", "got 20"],
        ),
        (
            ["reproduce", "table3", "--eval-episodes", "50", "--final-eval-episodes", "50"],
            ["--final-eval-episodes must be None or an int in [51, inf)", "got 50"],
        ),
        ([], ["train", "reproduce"]),
        (["fly"], ["fly", "train", "evaluate"]),
    ],
)
def test_bad_arguments_exit_2_with_the_allowed_values(argv, expected, capsys):
    assert main(argv) == 2
    text = " ".join(output(capsys).split())  # undo the help box's line wrapping
    for piece in expected:
        assert piece in text, (piece, text)


@pytest.mark.skipif(not benchmarl_bridge.benchmarl_available(), reason="BenchMARL extra not installed")
def test_unknown_benchmarl_field_is_a_usage_error(capsys):
    assert main(["train", "--method", "qmix", "--benchmarl", "lrr=0.001"]) == 2
    assert "unknown ExperimentConfig field(s) ['lrr']" in output(capsys)


@pytest.mark.skipif(not benchmarl_bridge.benchmarl_available(), reason="BenchMARL extra not installed")
def test_unknown_benchmarl_algorithm_or_model_field_is_a_usage_error(capsys):
    assert main(["train", "--method", "masac", "--benchmarl-algo", "alpah_init=0.1"]) == 2
    assert "--benchmarl-algo masac: unknown MasacConfig field(s) ['alpah_init']" in output(capsys)
    assert main(["reproduce", "table3", "--benchmarl-algo", "qmix.alpha_init=0.1"]) == 2
    assert "--benchmarl-algo qmix: unknown QmixConfig field(s) ['alpha_init']" in output(capsys)
    assert main(["reproduce", "table3", "--benchmarl-algo", "masac.discrete_target_entropy_weight=high"]) == 2
    assert "MasacConfig.discrete_target_entropy_weight must be a float, got 'high' (str)" in output(capsys)
    assert main(["train", "--method", "qmix", "--benchmarl-model", "cells=[8]"]) == 2
    assert "--benchmarl-model: unknown MlpConfig field(s) ['cells']" in output(capsys)


def test_benchmarl_algorithm_and_model_overrides_reach_their_runs():
    """--benchmarl-algo masac.KEY=VALUE makes new MASAC runs only; --benchmarl-model new QMIX and MASAC runs."""
    default = {r.method: r for r in cli.Reproduce("table3").experiment_spec().runs() if r.seed == 0}
    tuned = {
        r.method: r
        for r in cli.Reproduce(
            "table3", benchmarl_algo=("masac.alpha_init=0.1", "masac.discrete_target_entropy_weight=0.5")
        )
        .experiment_spec()
        .runs()
        if r.seed == 0
    }
    for method in ("mprs", "none", "scanline", "greedy", "oracle", "qmix"):
        assert tuned[method].run_id == default[method].run_id, method
    assert tuned["masac"].benchmarl_algorithm_overrides == {"alpha_init": 0.1, "discrete_target_entropy_weight": 0.5}
    assert tuned["masac"].run_id != default["masac"].run_id
    spec = cli.Reproduce(
        "table3", benchmarl_algo=("qmix.mixing_embed_dim=64",), benchmarl_model=("num_cells=[64, 64]",)
    ).experiment_spec()
    assert dict(spec.benchmarl_algorithm_overrides) == {"qmix": {"mixing_embed_dim": 64}}
    models = {r.method: r.benchmarl_model_overrides for r in spec.runs() if r.seed == 0}
    assert models["qmix"] == models["masac"] == {"num_cells": [64, 64]} and models["mprs"] == {}
    # a key without its algorithm is for the only BenchMARL method of the runs
    only = cli.Reproduce("table3", methods=("masac", "greedy"), benchmarl_algo=("alpha_init=0.1",)).experiment_spec()
    assert dict(only.benchmarl_algorithm_overrides) == {"masac": {"alpha_init": 0.1}}
    train = cli.Train(method="masac", benchmarl_algo=("coupled_discrete_values=false", "masac.alpha_init=0.5"))
    assert train.run_spec().benchmarl_algorithm_overrides == {"coupled_discrete_values": False, "alpha_init": 0.5}


def test_benchmarl_task_options_reach_their_algorithm_s_runs(capsys):
    """--benchmarl-task masac.critic_input=observations makes new MASAC runs only; a default names the same run."""
    default = {r.method: r for r in cli.Reproduce("table3").experiment_spec().runs() if r.seed == 0}
    args, code = parse_args(["reproduce", "table3", "--benchmarl-task", "masac.critic_input=observations"])
    assert code is None
    tuned = {r.method: r for r in args.experiment_spec().runs() if r.seed == 0}
    assert {m for m in default if tuned[m].run_id != default[m].run_id} == {"masac"}
    assert tuned["masac"].benchmarl_task_overrides == {"critic_input": "observations"}
    spelled = cli.Reproduce("table3", benchmarl_task=("qmix.critic_input=state",)).experiment_spec()
    assert [r.run_id for r in spelled.runs()] == [r.run_id for r in cli.Reproduce("table3").experiment_spec().runs()]
    train = cli.Train(method="masac", benchmarl_task=("critic_input=augmented",)).run_spec()
    assert train.benchmarl_task_overrides == {"critic_input": "augmented"}
    for argv, message in (
        (["train", "--method", "masac", "--benchmarl-task", "critic_input=obs"], "critic_input must be one of"),
        (["train", "--method", "none", "--benchmarl-task", "critic_input=state"], "--benchmarl-task applies to"),
        (["reproduce", "table3", "--benchmarl-task", "critic_input=state"], "name the algorithm"),
        (["reproduce", "table3", "--benchmarl-task", "masac.mixer=x"], "unknown task option 'mixer'"),
    ):
        assert main(argv) == 2, argv
        assert message in " ".join(output(capsys).split()), argv


def test_benchmarl_experiment_fields_of_one_algorithm_name_the_runs_a_grid_of_it_alone_makes(capsys):
    """--benchmarl qmix.lr=... masac.lr=...: each algorithm's runs at its own learning rate in one grid, with the ids
    of a grid of that algorithm alone given --benchmarl lr=...; the unprefixed fields are every BenchMARL run's."""

    def runs(argv):
        args, code = parse_args(["reproduce", "table3", "--seeds", "1", *argv])
        assert code is None, output(capsys)
        return {r.method: r for r in args.experiment_spec().runs()}

    both = runs(["--methods", "qmix", "masac", "--benchmarl", "qmix.lr=0.0005", "masac.lr=0.0003", "gamma=0.95"])
    alone = runs(["--methods", "qmix", "--benchmarl", "lr=0.0005", "gamma=0.95"])["qmix"]
    assert both["qmix"].run_id == alone.run_id
    assert dict(both["qmix"].benchmarl_overrides) == {"lr": 0.0005, "gamma": 0.95}
    assert dict(both["masac"].benchmarl_overrides) == {"lr": 0.0003, "gamma": 0.95}
    over = runs(["--methods", "qmix", "masac", "--benchmarl", "lr=0.0003", "qmix.lr=0.0005"])
    assert over["qmix"].benchmarl_overrides["lr"] == 0.0005 and over["masac"].benchmarl_overrides["lr"] == 0.0003
    spec = cli.Reproduce("table3", methods=("qmix", "masac"), benchmarl=("qmix.lr=0.0005",)).experiment_spec()
    assert dict(spec.labelled_overrides())["BenchMARL ExperimentConfig"] == {"qmix.lr": 0.0005}
    train = cli.Train(method="qmix", benchmarl=("qmix.lr=0.0005", "gamma=0.9")).run_spec()
    assert dict(train.benchmarl_overrides) == {"lr": 0.0005, "gamma": 0.9}
    for argv, message in (
        (["--methods", "qmix", "--benchmarl", "masac.lr=0.1"], "'masac' is not a BenchMARL method of these runs"),
        (["--methods", "qmix", "--benchmarl", "qmix.max_n_frames=5"], "may not set ['max_n_frames']"),
    ):
        assert main(["reproduce", "table3", *argv, "--report-only"]) == 2, argv
        assert message in " ".join(output(capsys).split()), argv
    from sb3_mprs.experiments import ExperimentSpec

    grid = {"name": "g", "methods": ("qmix",), "scenarios": ("4v6",), "seeds": (0,), "budget": 10, "eval_every": 0}
    with pytest.raises(ValueError, match=r"benchmarl_overrides sets 'masac', which is not one of the experiment"):
        ExperimentSpec(**grid, eval_episodes=1, benchmarl_overrides={"masac": {"lr": 0.1}})
    with pytest.raises(TypeError, match=r"benchmarl_overrides\['qmix'\] must be a mapping of ExperimentConfig"):
        ExperimentSpec(**grid, eval_episodes=1, benchmarl_overrides={"qmix": 0.1})


def test_benchmarl_reward_scale_reaches_only_the_benchmarl_runs():
    """--benchmarl-reward-scale is parsed into the specs: new qmix/masac runs, every other id unchanged."""
    default = {r.method: r for r in cli.Reproduce("table3").experiment_spec().runs() if r.seed == 0}
    args, code = parse_args(["reproduce", "table3", "--benchmarl-reward-scale", "0.1"])
    assert code is None and args.benchmarl_reward_scale == 0.1
    spec = args.experiment_spec()
    assert spec.benchmarl_reward_scale == 0.1
    tuned = {r.method: r for r in spec.runs() if r.seed == 0}
    for method in ("mprs", "none", "scanline", "greedy", "oracle"):
        assert tuned[method].run_id == default[method].run_id and tuned[method].benchmarl_reward_scale == 1.0
    for method in ("qmix", "masac"):
        assert tuned[method].benchmarl_reward_scale == 0.1 and tuned[method].run_id != default[method].run_id
    # 1 is the default: the same runs as without the option
    args, _ = parse_args(["reproduce", "table3", "--benchmarl-reward-scale", "1"])
    assert [r.run_id for r in args.experiment_spec().runs()] == [
        r.run_id for r in cli.Reproduce("table3").experiment_spec().runs()
    ]
    args, code = parse_args(["train", "--method", "masac", "--benchmarl-reward-scale", "0.02"])
    assert code is None and args.run_spec().benchmarl_reward_scale == 0.02
    assert cli.Train(method="masac").run_spec() == cli.Train(method="masac", benchmarl_reward_scale=1).run_spec()


def test_final_eval_episodes_reaches_every_run():
    spec = cli.Reproduce("table3", eval_episodes=50, final_eval_episodes=200).experiment_spec()
    assert spec.final_eval_episodes == 200
    assert {(r.eval_episodes, r.final_eval_episodes) for r in spec.runs()} == {(50, 200)}
    assert cli.Train(final_eval_episodes=100).run_spec().final_eval_episodes == 100
    assert cli.Train().run_spec().final_eval_episodes is None


def test_benchmarl_overrides_reach_only_the_benchmarl_runs():
    """--benchmarl makes new qmix/masac runs and leaves the ids of the SB3 and heuristic runs alone."""
    default = {r.method: r for r in cli.Reproduce("table3").experiment_spec().runs() if r.seed == 0}
    tuned = {
        r.method: r for r in cli.Reproduce("table3", benchmarl=("lr=0.0003",)).experiment_spec().runs() if r.seed == 0
    }
    for method in ("mprs", "none", "scanline", "greedy"):
        assert tuned[method].run_id == default[method].run_id, method
    for method in ("qmix", "masac"):
        assert tuned[method].benchmarl_overrides == {"lr": 0.0003}
        assert tuned[method].run_id != default[method].run_id, method
    spec = cli.Train(method="masac", benchmarl=("lr=0.0003", "gamma=0.95")).run_spec()
    assert spec.benchmarl_overrides == {"lr": 0.0003, "gamma": 0.95}


def test_shaping_and_algo_overrides_reach_only_the_sb3_runs():
    """--shaping / --algo make new SB3 runs (the shaping-scale sweep) and leave the other runs' ids alone."""
    default = {r.method: r for r in cli.Reproduce("table3").experiment_spec().runs() if r.seed == 0}
    tuned = {
        r.method: r
        for r in cli.Reproduce("table3", shaping=("scale=3",), algo=("n_epochs=5",)).experiment_spec().runs()
        if r.seed == 0
    }
    for method in ("scanline", "greedy", "oracle", "qmix", "masac"):
        assert tuned[method].run_id == default[method].run_id, method
    for method in ("mprs", "none"):
        assert tuned[method].algo_overrides == {"n_epochs": 5}
        assert tuned[method].run_id != default[method].run_id, method
    assert tuned["mprs"].shaping_overrides == {"scale": 3} and tuned["mprs"].shaping_config()[0].scale == 3
    assert tuned["none"].shaping_overrides == {}  # MAPPO's shaping is off: a scale would change only its id
    scaled = cli.Reproduce("table3", shaping=("scale=3",)).experiment_spec()
    shaped = {r.method: r for r in scaled.runs() if r.seed == 0}
    assert shaped["none"].run_id == default["none"].run_id and shaped["mprs"].run_id != default["mprs"].run_id


def test_train_says_when_the_shaping_never_became_active(tmp_path, capsys):
    argv = ["train", "--method", "mprs", *TINY_WORLD, "--budget", "512", "--n-envs", "2", "--algo", "n_steps=64"]
    argv += ["batch_size=128", "--eval-every", "512", "--eval-episodes", "1", "--out-dir", str(tmp_path / "run")]
    argv += ["--no-progress"]
    assert main(argv) == 0
    text = output(capsys)
    assert "shaping never became active: the run ended after 2 rollouts, inside the warm-up of 40" in text


def test_train_evaluate_render_at_a_tiny_budget(tmp_path, capsys):
    out = tmp_path / "run"
    argv = [
        "train",
        "--method",
        "mprs",
        *TINY_WORLD,
        "--budget",
        "512",
        "--n-envs",
        "2",
        "--algo",
        "n_steps=64",
        "batch_size=128",
        "--shaping",
        "warmup_rollouts=1",
        "--eval-every",
        "256",
        "--eval-episodes",
        "1",
        "--final-eval-episodes",
        "3",
        "--out-dir",
        str(out),
        "--no-progress",
    ]
    assert main(argv) == 0
    for name in ("model.zip", "progress.csv", "results.csv", "spec.json"):
        assert (out / name).stat().st_size > 0, name
    text = output(capsys)
    assert "fusion weights" in text and "512 agent-steps, seed 0; 3 evaluation episodes:" in text  # the final one
    assert "shaping never became active" not in text  # warmup_rollouts=1: the second rollout was shaped
    rows = read_rows(out / "results.csv", ROW_TYPES)
    assert [(r["timesteps"], r["n_episodes"]) for r in rows] == [(0, 1), (256, 1), (512, 1), (512, 3)]
    assert (
        main(
            [
                "evaluate",
                str(out / "model.zip"),
                *TINY_WORLD,
                "--episodes",
                "2",
                "--cooperative",
                "1",
                "--out",
                str(tmp_path / "episodes.csv"),
            ]
        )
        == 0
    )
    text = output(capsys)
    assert "detection_rate" in text and "(1 of 2 UAVs)" in text
    assert (tmp_path / "episodes.csv").read_text().startswith("seed,")
    assert (
        main(["render", "greedy", *TINY_WORLD, "--gif", str(tmp_path / "e.gif"), "--png", str(tmp_path / "t.png")]) == 0
    )
    assert (tmp_path / "e.gif").stat().st_size > 0 and (tmp_path / "t.png").stat().st_size > 0


def test_reproduce_tiny_table6_then_resume(tmp_path, capsys):
    argv = [
        "reproduce",
        "table6",
        "--budget",
        "512",
        "--seeds",
        "0",
        "--n-envs",
        "1",
        "--eval-every",
        "512",
        "--eval-episodes",
        "1",
        "--env",
        "grid_size=6",
        "--workers",
        "0",
        "--out-dir",
        str(tmp_path / "out"),
        "--report-dir",
        str(tmp_path / "results"),
        "--no-progress",
    ]
    assert main(argv) == 0
    assert "5 run(s) executed" in output(capsys)  # the model, then 4 cooperation counts
    report = (tmp_path / "results" / "table6.md").read_text()
    assert "Cooperative UAVs" in report and "451.43" in report  # the paper's 4-of-4 return beside ours
    assert main(argv) == 0
    assert "0 run(s) executed" in output(capsys)
    # --report-only trains nothing and rewrites the experiment's rows from the finished runs
    (tmp_path / "out" / "table6" / "results.csv").unlink()
    assert main([*argv, "--report-only"]) == 0
    assert "table6: 4 row(s) from the finished runs" in output(capsys)
    assert (tmp_path / "out" / "table6" / "results.csv").is_file()


def test_reproduce_ray_without_ray_is_a_usage_error(monkeypatch, tmp_path, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)
    assert (
        main(
            [
                "reproduce",
                "table6",
                "--budget",
                "512",
                "--seeds",
                "0",
                "--backend",
                "ray",
                "--out-dir",
                str(tmp_path),
                "--no-report",
                "--no-progress",
            ]
        )
        == 2
    )
    assert "pip install sb3_mprs[ray]" in output(capsys)
