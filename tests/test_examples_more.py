"""The ablation-grid, custom-scenario and SB3-callbacks examples run end to end on tiny budgets."""

from __future__ import annotations

import re

import numpy as np
import pytest
from test_examples import load  # the examples are scripts, imported by path

from sb3_mprs import MPRSPPO
from sb3_mprs.experiments.report import final_rows


def test_ablation_grid_example(tmp_path, capsys):
    grid = load("ablation_grid")
    # rollouts of 4 steps x 2 copies x 4 UAVs = 32 agent-steps: the 40-rollout warm-up ends at 1280 of 1536;
    # one PPO epoch a rollout (the fusion update reads each rollout's advantages once, whatever the epochs)
    argv = [
        "--budget",
        "1536",
        "--seeds",
        "1",
        "--eval-every",
        "768",
        "--eval-episodes",
        "2",
        "--std-window",
        "2",
        "--n-steps",
        "4",
        "--batch-size",
        "32",
        "--n-epochs",
        "1",
        "--grid-size",
        "6",
        "--max-steps",
        "30",
        "--workers",
        "0",
        "--out-dir",
        str(tmp_path),
    ]
    out = grid.main(argv)
    result = out["result"]
    assert len(result.executed) == 7 and {r["method"] for r in result.rows} == set(grid.METHODS)
    runs = sorted((tmp_path / "runs").iterdir())
    assert len(runs) == 7 and all((r / "done.json").is_file() and (r / "model.zip").is_file() for r in runs)
    model = MPRSPPO.load(runs[0] / "model.zip", device="cpu")
    assert (model.n_steps, model.batch_size, model.n_epochs) == (4, 32, 1)  # the flags reached every run's PPO
    assert (tmp_path / "table5" / "results.csv").is_file() and (tmp_path / "table5" / "experiment.json").is_file()
    assert (tmp_path / "report" / "table5_4v6_curves.png").stat().st_size > 0
    report = (tmp_path / "report" / "table5.md").read_text()
    printed = capsys.readouterr().out
    for name in (
        "MPRS-MAPPO",
        "NoWarmup",
        "Multi-PF-Fixed",
        "Single-PF1 (edge)",
        "Single-PF2 (pmax)",
        "Single-PF3 (pcov)",
        "Baseline (MAPPO)",
    ):
        assert f"| {name} |" in report and f"| {name} |" in printed, name
    final = {r["method"]: r for r in final_rows(result.rows)}
    # the warm-up ended inside the budget: mprs adapted its weights (later than no_warmup), fixed did not
    assert 0 < final["mprs"]["fusion_updates"] < final["no_warmup"]["fusion_updates"]
    assert final["fixed"]["fusion_updates"] == 0 and final["fixed"]["weight_pmax"] == pytest.approx(1 / 3)
    assert final["edge"]["weight_edge"] == 1.0 and final["none"]["weight_edge"] == 0.0
    assert "| mprs |" in out["weights"] and "| none |" not in out["weights"]
    again = grid.main(argv)  # resumable: every run is already finished
    assert again["result"].executed == [] and again["result"].rows == result.rows


def test_custom_scenario_example(tmp_path, capsys):
    custom = load("custom_scenario")
    argv = [
        "--grid-size",
        "8",
        "--max-steps",
        "30",
        "--timesteps",
        "1536",
        "--n-envs",
        "2",
        "--n-steps",
        "32",
        "--warmup-rollouts",
        "4",
        "--eval-episodes",
        "2",
        "--out-dir",
        str(tmp_path),
    ]
    results = custom.main(argv)
    assert set(results) == {"MPRSPPO", "greedy belief", "random"}
    for res in results.values():
        assert len(res.episodes) == 2 and 0.0 <= res.summary["detection_rate"]["mean"] <= 1.0
    printed = capsys.readouterr().out
    assert "Passed Parallel API test" in printed
    assert "sensor footprint (5 cells" in printed  # sensor_lambda=1, p_min=0.3: own cell + 4 neighbours
    table = (tmp_path / "results.md").read_text()
    assert all(f"| {name} |" in table and f"| {name} |" in printed for name in results)
    config = custom.scenario(custom.parse_args(argv))
    assert (config.grid_size, config.n_uavs, config.n_targets, config.motion) == (8, 3, 5, "uniform")
    assert (config.sensor_lambda, config.p_min, config.eta_exist) == (1.0, 0.3, 0.6)
    model = MPRSPPO.load(tmp_path / "model.zip", device="cpu")
    assert model.num_timesteps == 1536
    assert model.fusion_state.rollouts == 1536 // (32 * 2 * 3)  # 8 rollouts of 192 agent-steps
    assert np.any(model.fusion_state.last_rho != 0)  # correlations read after the 4-rollout warm-up: shaped


def test_sb3_callbacks_example(tmp_path):
    callbacks = load("sb3_callbacks")
    # 2v3: rollouts of 16 steps x 2 copies x 2 UAVs = 64 agent-steps; 32 rollouts, then 16 more after resuming
    argv = [
        "--timesteps",
        "2048",
        "--resume-timesteps",
        "1024",
        "--n-steps",
        "16",
        "--warmup-rollouts",
        "4",
        "--eval-every",
        "512",
        "--checkpoint-every",
        "512",
        "--eval-episodes",
        "1",
        "--max-steps",
        "30",
        "--out-dir",
        str(tmp_path),
    ]
    out = callbacks.main(argv)
    names = [p.name for p in out["checkpoints"]]
    assert names == [f"mprs_{s}_steps.zip" for s in (512, 1024, 1536, 2048)]
    for path, steps in zip(out["checkpoints"], (512, 1024, 1536, 2048), strict=True):
        model = MPRSPPO.load(path, device="cpu")
        # saved at the last step of a rollout, before its end: the counter holds the finished rollouts
        assert model.num_timesteps == steps and model.fusion_state.rollouts == steps // 64 - 1
    assert (out["checkpoint_timesteps"], out["checkpoint_rollouts"]) == (2048, 31)
    assert out["timesteps"] == 2048 + 1024 and out["rollouts"] == 31 + 1024 // 64  # the counter continued
    assert [r["shaped"] for r in out["records"][:5]] == [False] * 4 + [True]
    assert len(out["resumed_records"]) == 16 and all(r["shaped"] for r in out["resumed_records"])  # no new warm-up
    assert MPRSPPO.load(tmp_path / "resumed.zip", device="cpu").fusion_state.rollouts == out["rollouts"]
    # TeamEvalCallback: one entry per team episode; SB3's per-UAV mean x n_uavs = the team's return = ours
    evaluations = np.load(tmp_path / "eval" / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [512, 1024, 1536, 2048] and evaluations["results"].shape == (4, 1)
    assert out["check"][0] == pytest.approx(out["check"][1], rel=1e-5, abs=1e-4)
    assert out["check"][2] == pytest.approx(out["check"][1], rel=1e-5, abs=1e-4)
    assert (tmp_path / "best" / "best_model.zip").is_file()
    # TensorBoard: the resumed run continued the same run folder; every rollout logged the custom key
    assert out["tensorboard_runs"] == ["MPRSPPO_1"]
    scalars = out["tensorboard_scalars"]
    assert scalars["custom/fusion_entropy"] == 32 + 16 and scalars["eval/mean_reward"] == 4
    assert "rollout/ep_rew_mean" in scalars and "shaping/weight_pmax" in scalars


def test_own_env_example(capsys):
    pytest.importorskip("mpe2")
    own_env = load("own_env")
    results = own_env.main(["--timesteps", "3072", "--n-envs", "2", "--episodes", "4"])
    assert set(results) == {"MAPPO", "MAPPO + own potentials", "random"}
    assert all(np.isfinite(mean) and mean < 0 for mean, _ in results.values())  # simple_spread's returns are negative
    printed = capsys.readouterr().out
    weights = re.search(r"cover (\d\.\d\d), apart (\d\.\d\d)", printed)
    assert weights is not None and float(weights[1]) + float(weights[2]) == pytest.approx(1.0, abs=0.011)
