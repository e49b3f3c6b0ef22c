"""Experiment infrastructure: specs, rows, the runner (local / Ray, resuming, crash safety), reports."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from sb3_mprs.baselines.benchmarl_bridge import benchmarl_available
from sb3_mprs.evaluation import evaluate
from sb3_mprs.experiments import (
    EXPERIMENTS,
    ExperimentError,
    ExperimentSpec,
    RunSpec,
    checkpoint,
    experiment,
    is_finished,
    load_rows,
    methods,
    progress_log,
    rolling_std,
    run_dir,
    run_experiment,
    run_one,
)
from sb3_mprs.experiments import report as report_mod
from sb3_mprs.experiments import runner as runner_mod
from sb3_mprs.experiments.metrics import ROW_FIELDS, ROW_TYPES
from sb3_mprs.experiments.storage import read_rows, write_rows

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parents[1]

TINY = {
    "budget": 2048,
    "eval_every": 1024,
    "eval_episodes": 2,
    "n_envs": 2,
    "scenarios": ("2v3",),
    "env_overrides": {"grid_size": 6},
    "algo_overrides": {"n_steps": 64, "batch_size": 128},
    "shaping_overrides": {"warmup_rollouts": 2},
}
"""A tiny world and budget: 2 UAVs, 3 targets on a 6 x 6 map, 8 rollouts of 256 agent-steps."""


def tiny(name: str = "table3", **changes) -> ExperimentSpec:
    return experiment(name, **{**TINY, **changes})


def tiny_run(**changes) -> RunSpec:
    values = {
        "method": "none",
        "scenario": "2v3",
        "seed": 0,
        "budget": 2048,
        "eval_every": 1024,
        "eval_episodes": 2,
        "n_envs": 2,
        "env_overrides": {"grid_size": 6},
        "algo_overrides": {"n_steps": 64, "batch_size": 128},
    }
    values.update(changes)
    return RunSpec(**values)


# ------------------------------------------------------------------------------ specs
@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"method": "foo"}, "RunSpec.method must be one of"),
        ({"scenario": "9v9"}, "RunSpec.scenario must be one of"),
        ({"budget": 0}, "RunSpec.budget must be an int in [1, inf), got 0"),
        ({"eval_episodes": 0}, "RunSpec.eval_episodes must be an int in [1, inf)"),
        ({"std_window": 1}, "RunSpec.std_window must be an int in [2, inf)"),
        ({"cooperative": 3}, "RunSpec.cooperative must be an int in [0, 2], got 3"),
        ({"method": "scanline", "cooperative": 1, "algo_overrides": {}}, "RunSpec.cooperative needs a learned method"),
        ({"env_overrides": {"gridsize": 6}}, "unknown key(s) ['gridsize']"),
        ({"algo_overrides": {"lr": 1e-3}}, "unknown key(s) ['lr']"),
        ({"method": "scanline"}, "algo_overrides applies to learned methods only"),
        (
            {"method": "scanline", "algo_overrides": {}, "benchmarl_overrides": {"lr": 1e-3}},
            "benchmarl_overrides applies to BenchMARL methods only, got it for 'scanline' (heuristic)",
        ),
        ({"env_overrides": {"grid_size": 1}}, "SearchConfig.grid_size must be an int in [3, 1024], got 1"),
        (
            {"final_eval_episodes": 2},
            "RunSpec.final_eval_episodes must be None or an int in [3, inf) (more than eval_episodes=2",
        ),
        (
            {"method": "scanline", "algo_overrides": {}, "benchmarl_algorithm_overrides": {"alpha_init": 0.1}},
            "benchmarl_algorithm_overrides applies to BenchMARL methods only, got it for 'scanline' (heuristic)",
        ),
        (
            {"benchmarl_model_overrides": {"num_cells": [8]}},
            "benchmarl_model_overrides applies to BenchMARL methods only, got it for 'none' (learned)",
        ),
        (
            {"method": "masac", "algo_overrides": {}, "benchmarl_model_overrides": {"activation_class": "Relu"}},
            "RunSpec.benchmarl_model_overrides['activation_class'] must name a torch.nn module class",
        ),
    ],
)
def test_run_spec_validation_names_field_and_range(changes, message):
    with pytest.raises(ValueError) as info:
        tiny_run(**changes)
    assert message in str(info.value)


@pytest.mark.parametrize(
    ("changes", "error"),
    [
        ({"seed": True}, TypeError),
        ({"budget": 1.5}, TypeError),
        ({"seed": -1}, ValueError),
        ({"n_envs": 0}, ValueError),
    ],
)
def test_run_spec_wrong_type_is_a_type_error_out_of_range_a_value_error(changes, error):
    with pytest.raises(error, match=f"RunSpec.{next(iter(changes))} must be an int"):
        tiny_run(**changes)


@pytest.mark.skipif(not benchmarl_available(), reason="BenchMARL extra not installed: no config to check keys against")
def test_benchmarl_algorithm_overrides_are_checked_against_the_algorithms_config():
    masac = {"method": "masac", "algo_overrides": {}}
    with pytest.raises(
        ValueError, match=r"RunSpec.benchmarl_algorithm_overrides: unknown MasacConfig field\(s\) \['alpah'\]"
    ):
        tiny_run(**masac, benchmarl_algorithm_overrides={"alpah": 0.1})
    # a MASAC field is not QMIX's: each algorithm has its own config
    with pytest.raises(
        ValueError, match=r"unknown QmixConfig field\(s\) \['alpha_init'\]; allowed: .*'mixing_embed_dim'"
    ):
        tiny_run(method="qmix", algo_overrides={}, benchmarl_algorithm_overrides={"alpha_init": 0.1})
    with pytest.raises(
        TypeError, match=r"MasacConfig.discrete_target_entropy_weight must be a float, got 'high' \(str\)"
    ):
        tiny_run(**masac, benchmarl_algorithm_overrides={"discrete_target_entropy_weight": "high"})
    with pytest.raises(TypeError, match=r"MasacConfig.coupled_discrete_values must be a bool, got 0 \(int\)"):
        tiny_run(**masac, benchmarl_algorithm_overrides={"coupled_discrete_values": 0})
    with pytest.raises(
        ValueError, match=r"RunSpec.benchmarl_model_overrides: unknown MlpConfig field\(s\) \['cells'\]"
    ):
        tiny_run(**masac, benchmarl_model_overrides={"cells": [8]})
    spec = tiny_run(
        **masac,
        benchmarl_algorithm_overrides={"alpha_init": 1, "discrete_target_entropy_weight": 0.5},  # an int is a float
        benchmarl_model_overrides={"num_cells": [8], "activation_class": "ReLU"},
    )
    assert spec.benchmarl_algorithm_overrides == {"alpha_init": 1, "discrete_target_entropy_weight": 0.5}


def test_experiment_spec_benchmarl_algorithm_overrides_are_per_algorithm():
    spec = tiny(
        methods=("masac", "qmix", "none"),
        seeds=1,
        benchmarl_algorithm_overrides={"masac": {"alpha_init": 0.1}},
        benchmarl_model_overrides={"num_cells": [16]},
    )
    runs = {r.method: r for r in spec.runs()}
    assert runs["masac"].benchmarl_algorithm_overrides == {"alpha_init": 0.1}
    assert runs["qmix"].benchmarl_algorithm_overrides == {}
    assert runs["masac"].benchmarl_model_overrides == runs["qmix"].benchmarl_model_overrides == {"num_cells": [16]}
    assert runs["none"].benchmarl_model_overrides == {}  # learned runs take none of them: their id is unchanged
    assert runs["none"].run_id == tiny(methods=("none",), seeds=1).runs()[0].run_id
    labels = dict(spec.labelled_overrides())
    assert labels["BenchMARL MasacConfig"] == {"alpha_init": 0.1} and labels["BenchMARL QmixConfig"] == {}
    assert labels["BenchMARL MlpConfig"] == {"num_cells": [16]} and labels["SearchConfig"] == {"grid_size": 6}
    assert [k for k, _ in spec.labelled_overrides()][:4] == [
        "SearchConfig",
        "MPRSPPO",
        "ShapingConfig",
        "BenchMARL ExperimentConfig",
    ]
    with pytest.raises(ValueError, match=r"sets 'qmix', which is not one of the experiment's methods \(masac\)"):
        tiny(methods=("masac",), benchmarl_algorithm_overrides={"qmix": {"mixing_embed_dim": 8}})
    with pytest.raises(ValueError, match=r"benchmarl_algorithm_overrides: unknown key\(s\) \['none'\]; allowed"):
        tiny(methods=("none",), benchmarl_algorithm_overrides={"none": {}})
    with pytest.raises(TypeError, match=r"benchmarl_algorithm_overrides\['masac'\] must be a mapping of MasacConfig"):
        tiny(methods=("masac",), benchmarl_algorithm_overrides={"masac": 0.1})
    with pytest.raises(ValueError, match=r"ExperimentSpec.final_eval_episodes must be None or an int in \[3, inf\)"):
        tiny(final_eval_episodes=1)


def test_benchmarl_reward_scale_is_a_benchmarl_run_field():
    """The default keeps every id; a scale makes new BenchMARL runs only; ``1`` and ``1.0`` are one spec."""
    from sb3_mprs.experiments.report.header import header_lines

    masac = {"method": "masac", "algo_overrides": {}}
    plain = tiny_run(**masac)
    assert plain.benchmarl_reward_scale == 1.0 and "benchmarl_reward_scale" not in plain.to_dict()
    assert tiny_run(**masac, benchmarl_reward_scale=1).run_id == tiny_run(**masac, benchmarl_reward_scale=1.0).run_id
    assert tiny_run(**masac, benchmarl_reward_scale=1).run_id == plain.run_id
    scaled = tiny_run(**masac, benchmarl_reward_scale=2)
    assert type(scaled.benchmarl_reward_scale) is float and scaled.to_dict()["benchmarl_reward_scale"] == 2.0
    assert scaled.run_id == tiny_run(**masac, benchmarl_reward_scale=2.0).run_id != plain.run_id
    assert (
        tiny_run(**masac, benchmarl_reward_scale=np.float64(0.1)).run_id
        == tiny_run(**masac, benchmarl_reward_scale=0.1).run_id
    )
    record = json.loads(json.dumps(scaled.record()))  # spec.json
    assert RunSpec.from_dict(record) == scaled and RunSpec.from_dict(record).run_id == scaled.run_id
    # the other kinds take no scale (at 1 it is no setting at all)
    for other in ({"method": "none"}, {"method": "scanline", "algo_overrides": {}}):
        with pytest.raises(
            ValueError,
            match=rf"RunSpec.benchmarl_reward_scale applies to BenchMARL methods only, got it for '{other['method']}'",
        ):
            tiny_run(**other, benchmarl_reward_scale=0.1)
        tiny_run(**other, benchmarl_reward_scale=1.0)
    with pytest.raises(
        ValueError, match=r"RunSpec.benchmarl_reward_scale must be a finite number in \(0, inf\), got -2"
    ):
        tiny_run(**masac, benchmarl_reward_scale=-2)
    with pytest.raises(TypeError, match=r"RunSpec.benchmarl_reward_scale must be a finite number .*got '0.1' \(str\)"):
        tiny_run(**masac, benchmarl_reward_scale="0.1")
    # an experiment hands it to its BenchMARL runs only, and lists it among its overrides
    before = {r.method: r.run_id for r in tiny(methods=("masac", "qmix", "none", "scanline"), seeds=1).runs()}
    spec = tiny(methods=("masac", "qmix", "none", "scanline"), seeds=1, benchmarl_reward_scale=0.1)
    runs = {r.method: r for r in spec.runs()}
    assert runs["masac"].benchmarl_reward_scale == runs["qmix"].benchmarl_reward_scale == 0.1
    assert runs["none"].benchmarl_reward_scale == runs["scanline"].benchmarl_reward_scale == 1.0
    assert {m for m in before if runs[m].run_id != before[m]} == {"masac", "qmix"}
    assert spec.to_dict()["benchmarl_reward_scale"] == 0.1 and "benchmarl_reward_scale" not in tiny().to_dict()
    assert dict(spec.labelled_overrides())["BenchMARL task"] == {"reward_scale": 0.1}
    assert dict(tiny().labelled_overrides())["BenchMARL task"] == {}
    assert tiny(benchmarl_reward_scale=1).to_dict() == tiny().to_dict()
    header = "\n".join(header_lines(spec, Path("nowhere"), None))
    assert "BenchMARL task {'reward_scale': 0.1}" in header
    with pytest.raises(
        ValueError, match=r"ExperimentSpec.benchmarl_reward_scale must be a finite number in \(0, inf\)"
    ):
        tiny(benchmarl_reward_scale=0)


def test_experiment_spec_validation():
    with pytest.raises(ValueError, match=r"ExperimentSpec.methods: unknown method 'foo'"):
        experiment("table3", methods=("mprs", "foo"))
    with pytest.raises(ValueError, match=r"unknown experiment 'table9'; choose one of"):
        experiment("table9")
    with pytest.raises(ValueError, match="ExperimentSpec.seeds has duplicates"):
        experiment("table5", seeds=(0, 0))


def test_ready_experiments_expand_and_share_runs():
    assert set(EXPERIMENTS) == {"table3", "table5", "table6", "fig10", "fig12"}
    t3, t5, t6, f10, f12 = (experiment(n) for n in ("table3", "table5", "table6", "fig10", "fig12"))
    assert [len(s.runs()) for s in (t3, t5, t6, f10, f12)] == [7 * 5, 9 * 5, 4 * 5, 5, 3 * 5]
    assert t3.budget == t5.budget == 1_000_000 and t3.eval_every == 40_000
    ids = {name: {r.run_id for r in s.runs()} for name, s in (("t3", t3), ("t5", t5), ("f10", f10), ("f12", f12))}
    # the same MPRS-MAPPO runs serve Tables 3, 5 and 6 and Figs. 10 and 12: computed once
    assert ids["f10"] <= ids["t3"] and ids["f10"] <= ids["t5"] and ids["f10"] <= ids["f12"]
    assert {r.training_spec().run_id for r in t6.runs()} == ids["f10"]
    assert {r.cooperative for r in t6.runs()} == {4, 3, 2, 1}
    full = experiment("table3", quick=False, budget=500, seeds=(3, 4))
    assert full.budget == 500 and full.seeds == (3, 4) and full.eval_episodes == 50


def test_run_spec_round_trip_and_id():
    spec = tiny_run(algo_overrides={"n_steps": 64, "policy_kwargs": {"net_arch": [32, 32]}})
    again = RunSpec.from_dict(json.loads(json.dumps(spec.to_dict())))
    assert again == spec and again.run_id == spec.run_id and hash(again) == hash(spec)
    assert spec.algo_kwargs() == {"n_steps": 64, "policy_kwargs": {"net_arch": [32, 32]}}
    assert spec.run_id.startswith("none-2v3-s0-") and spec.replace(seed=1).run_id != spec.run_id
    assert spec.replace(algo_overrides={"n_steps": 32}).run_id != spec.run_id


def test_rolling_std_by_hand():
    # sample std (ddof=1) of the last min(window, i+1) points, None at the first
    assert rolling_std([1.0, 3.0, 5.0, 5.0], window=2) == [
        None,
        pytest.approx(np.sqrt(2)),
        pytest.approx(np.sqrt(2)),
        0.0,
    ]
    assert rolling_std([2.0, 4.0, 6.0], window=10) == [None, pytest.approx(np.sqrt(2)), pytest.approx(2.0)]
    with pytest.raises(ValueError, match=r"needs two points\) must be an int in \[2, inf\), got 1"):
        rolling_std([1.0], window=1)
    with pytest.raises(TypeError, match="window"):
        rolling_std([1.0], window=2.0)


# ------------------------------------------------------------------------------ running
@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The tiny Table 3 (MAPPO + Scanline, 2 seeds) run once with a pool of 2 spawned workers."""
    out = tmp_path_factory.mktemp("local")
    spec = tiny(methods=("none", "scanline"), seeds=2)
    return spec, out, run_experiment(spec, out, backend="local", workers=2, progress=False)


def test_local_backend_end_to_end(local_run):
    spec, out, result = local_run
    assert sorted(result.executed) == sorted(r.run_id for r in spec.runs())
    assert result.skipped == {}
    learned = [r for r in result.rows if r["method"] == "none"]
    # evaluations at 0, 1024 and 2048 agent-steps for each seed
    assert sorted({r["timesteps"] for r in learned}) == [0, 1024, 2048] and len(learned) == 6
    assert all(set(r) == set(runner_mod.RESULT_FIELDS) == {*ROW_FIELDS, "final"} for r in result.rows)
    assert all(r["final"] is None for r in result.rows)  # no final evaluation in this spec
    assert [r["return_std"] is None for r in learned if r["seed"] == 0] == [True, False, False]
    heuristic = [r for r in result.rows if r["method"] == "scanline"]
    assert len(heuristic) == 2 and all(r["timesteps"] == 0 and r["return_std"] is None for r in heuristic)
    for run in spec.runs():
        folder = run_dir(out, run)
        assert (folder / "done.json").is_file() and (folder / "results.csv").is_file()
        assert not folder.with_name(folder.name + ".partial").exists()
        if run.method == "none":
            assert (folder / "model.zip").stat().st_size > 0
            # the finished run's SB3 log is kept compressed, with a row per rollout (TINY: 8 of 256 agent-steps)
            assert not (folder / "progress.csv").exists() and progress_log.find(folder).name == "progress.csv.gz"
            assert [r["time/total_timesteps"] for r in progress_log.read_progress(folder)] == [
                str(256 * k) for k in range(1, 9)
            ]
    assert (out / "table3" / "results.csv").is_file()


def test_resume_skips_finished_runs(local_run):
    spec, out, first = local_run
    again = run_experiment(spec, out, workers=2, progress=False)
    assert again.executed == []
    assert again.rows == first.rows


def test_same_spec_same_rows_in_another_process(local_run, tmp_path):
    spec, _, first = local_run
    second = run_experiment(spec, tmp_path, workers=0, progress=False)  # in this process, fresh folder
    assert len(second.executed) == len(spec.runs())
    assert second.rows == first.rows


def test_ray_backend_gives_the_same_rows(local_run, tmp_path):
    pytest.importorskip("ray", reason="the Ray backend is the optional extra sb3_mprs[ray] (pip install ray)")
    spec, _, first = local_run
    result = run_experiment(spec, tmp_path, backend="ray", workers=2, progress=False)
    assert sorted(result.executed) == sorted(r.run_id for r in spec.runs())
    assert result.rows == first.rows


def test_ray_missing_gives_install_hint(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(ImportError, match=r"pip install sb3_mprs\[ray\]"):
        run_experiment(tiny(methods=("scanline",), seeds=1), tmp_path, backend="ray", progress=False)


_KILL = """
import json, os, signal, sys
from sb3_mprs.experiments import callbacks, runner
from sb3_mprs.experiments.spec import RunSpec

spec, out, point = RunSpec.from_dict(json.loads(sys.argv[1])), sys.argv[2], sys.argv[3]

def die():
    os.kill(os.getpid(), signal.SIGKILL)

if point == "training":  # during training, at the second evaluation
    evaluate_now = callbacks.PeriodicEvalCallback.evaluate_now
    def patched(self):
        if self.rows:
            die()
        return evaluate_now(self)
    callbacks.PeriodicEvalCallback.evaluate_now = patched
else:  # results.csv written, the marker not yet
    write_json = runner.run.atomic_write_json
    def patched(path, data):
        if os.path.basename(path) == "done.json":
            die()
        return write_json(path, data)
    runner.run.atomic_write_json = patched
runner.run_one(spec, out)
"""


def test_killed_run_leaves_no_result_and_is_redone(tmp_path):
    # two workers killed with SIGKILL: one during training (second evaluation), one after writing
    # results.csv but before the marker; both in parallel to keep the test short
    spec = tiny_run()
    points = {"training": tmp_path / "training", "before_marker": tmp_path / "before_marker"}
    procs = {
        point: subprocess.Popen(
            [sys.executable, "-c", _KILL, json.dumps(spec.to_dict()), str(out), point],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for point, out in points.items()
    }
    for point, proc in procs.items():
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == -9, (point, err)
    for point, out in points.items():
        final = run_dir(out, spec)
        partial = final.with_name(final.name + ".partial")
        assert not final.exists() and not is_finished(out, spec), point
        assert partial.is_dir() and not (partial / "done.json").exists(), point
        assert (partial / "results.csv").exists() == (point == "before_marker")
        # killed before its first checkpoint (at that second evaluation) or after the checkpoints were deleted
        assert not checkpoint.listing(partial), point
        with pytest.raises(FileNotFoundError, match="has not finished"):
            load_rows(out, spec)
    # a rerun starts from scratch and completes
    out = points["training"]
    rows = run_one(spec, out)
    assert [r["timesteps"] for r in rows] == [0, 1024, 2048]
    final = run_dir(out, spec)
    assert is_finished(out, spec) and not final.with_name(final.name + ".partial").exists()
    marker = json.loads((final / "done.json").read_text())
    assert marker["n_rows"] == 3 and marker["run_id"] == spec.run_id
    assert marker["versions"] == checkpoint.versions()  # one record of the versions, as a checkpoint's


def test_failed_run_is_reported_and_resumed(monkeypatch, tmp_path):
    spec = tiny(methods=("none", "scanline"), seeds=1)

    def broken(*args, **kwargs):
        raise RuntimeError("simulated crash")

    monkeypatch.setattr(methods.LEARNED, "run", broken)
    with pytest.raises(ExperimentError, match="simulated crash") as info:
        run_experiment(spec, tmp_path, workers=0, progress=False)
    assert list(info.value.failures) == [spec.runs()[0].run_id]
    assert is_finished(tmp_path, spec.runs()[1])  # the heuristic run finished and is kept
    monkeypatch.undo()
    result = run_experiment(spec, tmp_path, workers=0, progress=False)
    assert result.executed == [spec.runs()[0].run_id]


def test_cooperation_runs_train_their_model_first(tmp_path):
    spec = tiny("table6", cooperative=(2, 1, 0), seeds=1)
    result = run_experiment(spec, tmp_path, workers=0, progress=False)
    source = spec.runs()[0].training_spec()
    assert result.executed == [source.run_id] + [r.run_id for r in spec.runs()]
    assert [r["cooperative"] for r in result.rows] == [2, 1, 0]
    assert all(r["kind"] == "cooperation" and r["timesteps"] == 2048 for r in result.rows)
    # the whole team flying the model scores as the model's own final evaluation
    model_final = run_one(source, tmp_path)[-1]
    assert result.rows[0]["global_return"] == model_final["global_return"]


@pytest.fixture(scope="module")
def final_run(tmp_path_factory):
    """The tiny MAPPO + Scanline grid of seed 0 with a final evaluation on 5 episodes (periodic ones: 2)."""
    out = tmp_path_factory.mktemp("final")
    spec = tiny(methods=("none", "scanline"), seeds=1, final_eval_episodes=5)
    return spec, out, run_experiment(spec, out, workers=0, progress=False)


def test_final_evaluation_is_the_last_row_at_the_last_point(final_run, local_run):
    spec, out, result = final_run
    learned = [r for r in result.rows if r["method"] == "none"]
    assert [r["timesteps"] for r in learned] == [0, 1024, 2048, 2048]
    assert [r["n_episodes"] for r in learned] == [2, 2, 2, 5]
    assert [r["final"] for r in learned] == [None, None, None, True]
    # training and the periodic evaluations are those of the same spec without the final evaluation
    before = [r for r in local_run[2].rows if r["method"] == "none" and r["seed"] == 0]
    ignore = {"run_id"}  # and "final", None on both
    assert [{k: v for k, v in r.items() if k not in ignore} for r in learned[:-1]] == [
        {k: v for k, v in r.items() if k not in ignore} for r in before
    ]
    # the final row scores the saved model on the first 5 evaluation episodes; it is no point of the return curve
    run = spec.runs()[0]
    model = methods.load_model(run_dir(out, run) / "model.zip")
    summary = evaluate(model, run.search_config(), n_episodes=5, seed=run.eval_seed).summary
    final = learned[-1]
    assert final["global_return"] == summary["global_return"]["mean"]
    assert final["detection_rate"] == summary["detection_rate"]["mean"]
    assert final["return_std"] == learned[-2]["return_std"] is not None
    assert final["weight_edge"] == learned[-2]["weight_edge"]
    assert json.loads((run_dir(out, run) / "done.json").read_text())["n_rows"] == 4
    # a heuristic's single evaluation plays the final evaluation's episodes
    (heuristic,) = [r for r in result.rows if r["method"] == "scanline"]
    assert heuristic["n_episodes"] == 5 and heuristic["timesteps"] == 0 and heuristic["final"] is None
    # the experiment's results.csv holds the column too
    assert read_rows(out / spec.name / "results.csv", runner_mod.RESULT_TYPES) == result.rows


def test_reports_take_the_final_evaluation_and_curves_skip_it(final_run, tmp_path):
    from sb3_mprs.experiments.report.stats import curve_rows

    spec, _, result = final_run
    learned = [r for r in result.rows if r["method"] == "none"]
    finals = {r["run_id"]: r for r in report_mod.final_rows(result.rows)}
    assert finals[learned[-1]["run_id"]] == learned[-1]  # the later row at the same (largest) timesteps wins
    assert [r["n_episodes"] for r in finals.values()] == [5, 5]
    assert curve_rows(result.rows) == [r for r in result.rows if r is not learned[-1]]
    ts, mean, _, _ = report_mod.curve_stats(learned, "global_return")
    assert list(ts) == [0, 1024, 2048] and mean[-1] == learned[-2]["global_return"] != learned[-1]["global_return"]
    # a results.csv written before the column existed reads back with it empty: every row a curve point
    write_rows(tmp_path / "old.csv", learned[:-1], ROW_FIELDS)
    old = runner_mod.read_results(tmp_path / "old.csv")
    assert old == learned[:-1] and curve_rows(old) == old


def test_cooperation_runs_play_the_final_evaluation_episodes(final_run):
    spec, out, result = final_run
    coop = tiny("table6", methods=("none",), cooperative=(2,), seeds=1, final_eval_episodes=5)
    assert coop.runs()[0].training_spec() == spec.runs()[0]  # the model of final_run
    again = run_experiment(coop, out, workers=0, progress=False)
    assert again.executed == [coop.runs()[0].run_id]  # the training run had finished
    (row,) = again.rows
    learned_final = [r for r in result.rows if r["method"] == "none"][-1]
    # the whole team flying the model scores as the model's final evaluation, on its 5 episodes
    assert row["n_episodes"] == 5 and row["global_return"] == learned_final["global_return"]


def test_benchmarl_runs_are_skipped_when_missing(monkeypatch, tmp_path):
    from sb3_mprs.baselines import benchmarl_bridge

    monkeypatch.setattr(benchmarl_bridge, "benchmarl_available", lambda: False)
    spec = tiny(methods=("qmix", "scanline"), seeds=1)
    result = run_experiment(spec, tmp_path, workers=0, progress=False)
    assert [r["method"] for r in result.rows] == ["scanline"]
    (reason,) = result.skipped.values()
    assert "qmix" in reason and "BenchMARL is not installed" in reason


def test_benchmarl_runs_use_the_bridge(monkeypatch, tmp_path):
    from sb3_mprs.baselines import RandomPolicy, benchmarl_bridge

    calls = []

    def fake_train(
        algorithm,
        config,
        agent_steps,
        seed,
        save_dir,
        experiment_overrides,
        algorithm_overrides,
        model_overrides,
        on_eval,
        eval_every,
        reward_scale,
        checkpoint_every,
        resume_hooks,
        on_resume,
    ):
        # the bridge calls on_eval before training, then on its schedule (here: every batch of 1000)
        calls.append((algorithm, agent_steps, seed, eval_every, checkpoint_every))
        assert resume_hooks.get_state() == [] and callable(on_resume)
        assert algorithm_overrides is None and model_overrides is None and reward_scale == 1.0
        policy = RandomPolicy(config, seed=seed)
        for step in (0, 1000, 2000, 3000):
            on_eval(policy, step)
        return policy

    monkeypatch.setattr(benchmarl_bridge, "benchmarl_available", lambda: True)
    monkeypatch.setattr(benchmarl_bridge, "train_benchmarl", fake_train)
    spec = tiny(methods=("masac",), seeds=1, std_window=3)
    result = run_experiment(spec, tmp_path, workers=0, progress=False)
    # checkpoints a fifth of the budget apart, rounded up to the evaluation interval
    assert calls == [("masac", 2048, 0, spec.eval_every, -(-410 // spec.eval_every) * spec.eval_every)]
    # the curve: one row per evaluation; the rolling std from the second point on, over the last 3
    assert [r["timesteps"] for r in result.rows] == [0, 1000, 2000, 3000]
    assert all(r["kind"] == "benchmarl" for r in result.rows)
    assert [r["return_std"] is None for r in result.rows] == [True, False, False, False]
    returns = [r["global_return"] for r in result.rows]
    assert result.rows[-1]["return_std"] == pytest.approx(float(np.std(returns[1:], ddof=1)))


def test_benchmarl_runs_get_their_algorithm_and_model_overrides_and_a_final_evaluation(monkeypatch, tmp_path):
    from sb3_mprs.baselines import RandomPolicy, benchmarl_bridge

    calls = {}

    def fake_train(algorithm, config, agent_steps, seed, save_dir, **kwargs):
        calls[algorithm] = {
            k: kwargs[k]
            for k in ("experiment_overrides", "algorithm_overrides", "model_overrides", "reward_scale", "critic_input")
            if k in kwargs  # the task's options are passed only when the spec sets them
        }
        policy = RandomPolicy(config, seed=seed)
        for step in (0, 1000, 2000):
            kwargs["on_eval"](policy, step)
        return policy

    monkeypatch.setattr(benchmarl_bridge, "benchmarl_available", lambda: True)
    monkeypatch.setattr(benchmarl_bridge, "train_benchmarl", fake_train)
    spec = tiny(
        methods=("masac", "qmix"),
        seeds=1,
        benchmarl_overrides={"lr": 1e-4},
        benchmarl_algorithm_overrides={"masac": {"alpha_init": 0.1, "discrete_target_entropy_weight": 0.5}},
        benchmarl_model_overrides={"num_cells": [32]},
        final_eval_episodes=3,
        benchmarl_reward_scale=0.1,
        benchmarl_task_overrides={"masac": {"critic_input": "observations"}},
    )
    result = run_experiment(spec, tmp_path, workers=0, progress=False)
    assert calls == {
        "masac": {
            "experiment_overrides": {"lr": 1e-4},
            "algorithm_overrides": {"alpha_init": 0.1, "discrete_target_entropy_weight": 0.5},
            "model_overrides": {"num_cells": [32]},
            "reward_scale": 0.1,
            "critic_input": "observations",
        },
        "qmix": {
            "experiment_overrides": {"lr": 1e-4},
            "algorithm_overrides": None,
            "model_overrides": {"num_cells": [32]},
            "reward_scale": 0.1,
        },
    }
    for method in ("masac", "qmix"):
        rows = [r for r in result.rows if r["method"] == method]
        assert [(r["timesteps"], r["n_episodes"]) for r in rows] == [(0, 2), (1000, 2), (2000, 2), (2000, 3)]
        assert rows[-1]["return_std"] == rows[-2]["return_std"] is not None


def test_benchmarl_run_end_to_end_curve_and_trajectory(tmp_path):
    """A real (tiny) QMIX run: evaluated on the schedule, its recorded episode replayed to draw Fig. 14."""
    from sb3_mprs.baselines import benchmarl_bridge

    if not benchmarl_bridge.benchmarl_available():
        pytest.skip("BenchMARL extra not installed (pip install sb3_mprs[benchmarl])")
    spec = tiny(
        methods=("qmix", "scanline"),
        seeds=1,
        benchmarl_overrides={"off_policy_n_optimizer_steps": 5, "off_policy_collected_frames_per_batch": 256},
        benchmarl_algorithm_overrides={"qmix": {"mixing_embed_dim": 8}},
        benchmarl_model_overrides={"num_cells": [24, 24]},
        final_eval_episodes=3,
    )
    result = run_experiment(spec, tmp_path, workers=0, progress=False)
    qmix = [r for r in result.rows if r["method"] == "qmix"]
    # 2048 agent-steps = 1024 frames in 4 iterations of 260 (256 rounded up to 10 env copies), 520
    # agent-steps each: evaluated before training, after iteration 2 (1040 >= 1024) and at the end (2080),
    # then the final evaluation of the trained actor on 3 episodes
    assert [(r["timesteps"], r["n_episodes"]) for r in qmix] == [(0, 2), (1040, 2), (2080, 2), (2080, 3)]
    assert qmix[0]["return_std"] is None and qmix[-1]["return_std"] == qmix[-2]["return_std"] is not None
    (run,) = [r for r in spec.runs() if r.method == "qmix"]
    policy = methods.get("qmix").kind.load(run, runner_mod.run_dir(tmp_path, run))
    assert (
        qmix[-1]["global_return"]
        == evaluate(policy, run.search_config(), 3, seed=run.eval_seed).summary["global_return"]["mean"]
    )
    # the model overrides reached BenchMARL: the actor's hidden layers have 24 units
    hidden = [p.shape for p in policy.module.parameters() if p.ndim == 2]
    assert hidden and all(24 in shape for shape in hidden[:2]), hidden
    # the checkpoint is the networks only: a few MB at most, not the replay buffer
    sizes = [p.stat().st_size for p in runner_mod.run_dir(tmp_path, run).rglob("*.pt")]
    assert sizes and max(sizes) < 5_000_000
    text = report_mod.write_report(spec, tmp_path, tmp_path / "results").read_text()
    assert "| QMIX |" in text and "trajectories: QMIX" not in text
    assert (tmp_path / "results" / "table3_trajectories.png").stat().st_size > 10_000


# ------------------------------------------------------------------------------ reports
def test_report_tables_and_figures(local_run, tmp_path):
    spec, out, _ = local_run
    path = report_mod.write_report(spec, out, tmp_path / "results")
    text = path.read_text()
    assert path.name == "table3.md"
    assert "| MAPPO |" in text and "| Scanline |" in text and "406.85" in text  # the paper's MAPPO return
    assert "last 10 evaluation" in text
    assert "†" in text  # Scanline is deterministic: its CI is over episodes
    for png in ("table3_2v3_curves.png", "table3_trajectories.png"):
        assert (tmp_path / "results" / png).stat().st_size > 10_000, png
    assert not list((tmp_path / "results").glob(".*"))  # no temporary file left


def test_report_of_ablations_cooperation_weights_and_scales(tmp_path):
    rows = []
    for name, changes in (
        ("table5", {"methods": ("mprs", "none")}),
        ("table6", {"cooperative": (2, 1)}),
        ("fig10", {}),
        ("fig12", {"scenarios": ("2v3",)}),
    ):
        spec = tiny(name, seeds=1, **changes)
        rows = run_experiment(spec, tmp_path / "out", workers=0, progress=False).rows
        path = report_mod.write_report(spec, tmp_path / "out", tmp_path / "results", rows=rows)
        text = path.read_text()
        expected = {
            "table5": "ΔReturn (%)",
            "table6": "Cooperative UAVs",
            "fig10": "Final weight (%)",
            "fig12": "| 2v3 |",
        }[name]
        assert expected in text, (name, text)
    assert {p.name for p in (tmp_path / "results").glob("*.png")} >= {
        "table5_2v3_curves.png",
        "fig10_weights.png",
        "fig10_curves.png",
        "fig12_curves.png",
    }
    assert rows and os.path.exists(tmp_path / "results" / "fig12.md")


def test_report_lists_unfinished_runs_and_only_current_skips(monkeypatch, tmp_path):
    """A partly finished grid says what is left; a skip note goes once the run has finished."""
    from sb3_mprs.baselines import benchmarl_bridge

    spec = tiny(methods=("scanline", "greedy"), seeds=2)
    # a subset first (as a session that ran only part of the grid): seed 0 of both
    run_experiment(tiny(methods=("scanline", "greedy"), seeds=(0,)), tmp_path, workers=0, progress=False)
    text = report_mod.write_report(spec, tmp_path, tmp_path / "r", trajectories=False).read_text()
    pending = sorted(r.run_id for r in spec.runs() if r.seed == 1)
    assert f"- not finished yet (2 of 4 runs; the same command resumes them): {', '.join(pending)}" in text
    run_experiment(spec, tmp_path, workers=0, progress=False)
    text = report_mod.write_report(spec, tmp_path, tmp_path / "r").read_text()
    assert "not finished yet" not in text
    # Overrides sorts its keys
    assert (
        "- overrides of the defaults: SearchConfig {'grid_size': 6}; MPRSPPO {'batch_size': 128, 'n_steps': 64}; "
        "ShapingConfig {'warmup_rollouts': 2}\n"
    ) in text
    seconds = [
        json.loads((runner_mod.run_dir(tmp_path, r) / runner_mod.MARKER).read_text())["seconds"] for r in spec.runs()
    ]
    assert sum(seconds) < 3600  # heuristics: minutes
    assert f"- compute: 4 finished runs took {sum(seconds) / 60:.1f} min of run time" in text
    assert "mean minutes per run: Scanline" in text and ", Greedy belief " in text

    # a run skipped while BenchMARL was missing is reported as skipped until it has run
    monkeypatch.setattr(benchmarl_bridge, "benchmarl_available", lambda: False)
    with_qmix = tiny(methods=("scanline", "qmix"), seeds=1)
    run_experiment(with_qmix, tmp_path, workers=0, progress=False)
    text = report_mod.write_report(with_qmix, tmp_path, tmp_path / "r", trajectories=False).read_text()
    assert "- skipped: qmix: BenchMARL is not installed" in text and "not finished yet" not in text
    # a later session, with BenchMARL, runs it (a stand-in trainer: a finished run's files must verify)
    from sb3_mprs.baselines import RandomPolicy

    def fake_train(algorithm, config, agent_steps, seed, save_dir, **kwargs):
        policy = RandomPolicy(config, seed=seed)
        kwargs["on_eval"](policy, 0)
        return policy

    monkeypatch.setattr(benchmarl_bridge, "benchmarl_available", lambda: True)
    monkeypatch.setattr(benchmarl_bridge, "train_benchmarl", fake_train)
    run_experiment(with_qmix, tmp_path, workers=0, progress=False)
    text = report_mod.write_report(with_qmix, tmp_path, tmp_path / "r", trajectories=False).read_text()
    assert "skipped" not in text


def test_report_builders_are_chosen_by_name(local_run, tmp_path, monkeypatch):
    import dataclasses

    from sb3_mprs.experiments.report import builders

    # the catalogue names each ready experiment's builder; the builders are looked up there
    assert {name: builders.builder_for(name) for name in EXPERIMENTS} == {
        name: builders.BUILDERS[ready.report] for name, ready in EXPERIMENTS.items()
    }
    assert builders.builder_for("table5") is builders.table5 and builders.builder_for("mine") is builders.comparison
    monkeypatch.setitem(EXPERIMENTS, "table5", dataclasses.replace(EXPERIMENTS["table5"], report="nope"))
    with pytest.raises(ValueError, match="experiment 'table5' names the report builder 'nope', which is not one of"):
        builders.builder_for("table5")
    monkeypatch.undo()
    spec, out, result = local_run
    ctx = builders.Context(spec, result.rows, out, tmp_path, trajectories=False)
    section = builders.BUILDERS["table3"](ctx)
    assert section.lines[0] == "## Table 3: comparison (2v3)" and "| Scanline |" in section.lines[2]
    assert [file for _, file in section.figures] == ["table3_2v3_curves.png"]
    assert (tmp_path / "table3_2v3_curves.png").stat().st_size > 10_000
    with_panel = builders.table3(builders.Context(spec, result.rows, out, tmp_path))
    assert [file for _, file in with_panel.figures][-1] == "table3_trajectories.png"
    # an experiment without a builder of its own gets Table 3's layout, without the trajectory panel
    mine = spec.replace(name="mine")
    text = report_mod.write_report(mine, out, tmp_path, rows=result.rows).read_text()
    assert "## Table 3: comparison (2v3)" in text and "mine_2v3_curves.png" in text and "trajectories" not in text
    assert (
        report_mod.write_report(mine, tmp_path / "empty", tmp_path)
        .read_text()
        .rstrip()
        .endswith("No finished runs yet.")
    )


def test_welch_p_hand_checked():
    # a = [1, 2, 3], b = [4, 5, 6]: t = -3 / sqrt(1/3 + 1/3) = -3.674, df = 4 (Welch-Satterthwaite), p = 0.02131
    assert report_mod.welch_p([1.0, 2.0, 3.0], [4.0, 5.0, 6.0]) == pytest.approx(0.021312, abs=1e-5)
    assert report_mod.welch_p([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]) == pytest.approx(1.0)
    assert report_mod.welch_p([1.0], [2.0, 3.0]) is None  # one seed: nothing to test
    assert report_mod.welch_p([2.0, 2.0], [2.0, 2.0]) is None  # heuristics: no variance


def test_trajectory_of_a_run_replays_to_its_recorded_metrics(local_run):
    """Each run records its first evaluation episode; replaying the actions, without the model, ends the same."""
    from sb3_mprs.evaluation import evaluate
    from sb3_mprs.experiments import trajectory

    spec, out, _ = local_run
    for run in spec.runs():
        recorded = trajectory.read(run_dir(out, run) / trajectory.TRAJECTORY)
        assert recorded["episode_seed"] == run.eval_seed and recorded["config"]["grid_size"] == 6
        assert len(recorded["actions"]) == recorded["metrics"]["episode_length"]
        assert all(len(step) == 2 and all(0 <= a < 5 for a in step) for step in recorded["actions"])
        assert trajectory.replay(recorded) == recorded["metrics"]
        # the episode is the run's first evaluation episode, flown by the saved model
        policy = run.method_info.kind.load(run, run_dir(out, run))
        (episode,) = evaluate(policy, run.search_config(), n_episodes=1, seed=run.eval_seed).episodes
        assert episode["n_found"] == recorded["metrics"]["n_found"]
        assert episode["global_return"] == pytest.approx(recorded["metrics"]["global_return"])


def test_trajectory_mismatch_is_an_error_and_a_report_note(local_run, tmp_path):
    import shutil

    from sb3_mprs.experiments import trajectory

    spec, out, _ = local_run
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    seed0 = {r.method: r for r in spec.runs() if r.seed == 0}
    file = run_dir(copy, seed0["none"]) / trajectory.TRAJECTORY
    recorded = trajectory.read(file)
    wrong = {**recorded, "metrics": {**recorded["metrics"], "n_found": recorded["metrics"]["n_found"] + 1}}
    with pytest.raises(trajectory.ReplayMismatch, match=r"the replay ended with n_found"):
        trajectory.replay(wrong)
    cut = len(recorded["actions"]) - 1  # one step short of the recorded end
    assert cut >= 1
    with pytest.raises(trajectory.ReplayMismatch, match=f"the episode had not ended after the {cut} recorded steps"):
        trajectory.replay({**recorded, "actions": recorded["actions"][:cut]})
    with pytest.raises(trajectory.ReplayMismatch, match="no longer builds a SearchConfig"):
        trajectory.config_of({**recorded, "config": {**recorded["config"], "old_field": 1}})
    trajectory.write(file, wrong)
    (run_dir(copy, seed0["scanline"]) / trajectory.TRAJECTORY).unlink()
    # files the runs wrote so (the world changed since; a run from before trajectory.json), not damaged ones:
    # their markers record them as they are
    for run in (seed0["none"], seed0["scanline"]):
        marker = run_dir(copy, run) / runner_mod.MARKER
        recorded = json.loads(marker.read_text())
        recorded.pop("trajectory_sha256")
        marker.write_text(json.dumps({**recorded, **runner_mod.checksums(marker.parent)}))
    text = report_mod.write_report(spec, copy, tmp_path / "results").read_text()
    assert "- trajectories: MAPPO: its recorded episode no longer replays (the replay ended with n_found" in text
    assert "- trajectories: Scanline: its run has no trajectory.json" in text
    assert "table3_trajectories.png" not in text and not (tmp_path / "results" / "table3_trajectories.png").exists()


# ------------------------------------------------------------------------------ imports
def _experiments_imports() -> dict[str, set[str]]:
    """Module of sb3_mprs.experiments -> the modules of it that it imports (in a function and under
    ``TYPE_CHECKING`` too); a package is its ``__init__``, and ``from pkg import module`` imports the module."""
    import ast

    import sb3_mprs.experiments as package

    folder = Path(package.__file__).parent
    names = {}
    for path in folder.rglob("*.py"):
        parts = path.relative_to(folder.parent.parent).with_suffix("").parts
        names[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph: dict[str, set[str]] = {}
    for module, path in names.items():
        base = module if path.name == "__init__.py" else module.rpartition(".")[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                prefix = node.module or ""
                if node.level:
                    prefix = ".".join(base.split(".")[: len(base.split(".")) - node.level + 1] + [prefix]).strip(".")
                targets = [f"{prefix}.{a.name}" if f"{prefix}.{a.name}" in names else prefix for a in node.names]
            else:
                continue
            for target in targets:
                while target and target not in names:
                    target = target.rpartition(".")[0]
                if target and target != module:
                    found.add(target)
        graph[module] = found
    return graph


def test_experiments_modules_import_no_cycle():
    """No module of sb3_mprs.experiments imports itself back through the others: the registry of methods and the
    checkpoints read a run through protocols (methods.Run, checkpoint.CheckpointedRun), not the specs' class,
    and a ready experiment names its report builder instead of importing it."""
    graph = _experiments_imports()
    assert "sb3_mprs.experiments.spec.run" in graph and "sb3_mprs.experiments.runner.run" in graph
    done: set[str] = set()

    def visit(module: str, path: tuple[str, ...]) -> None:
        assert module not in path, "import cycle: " + " -> ".join((*path[path.index(module) :], module))
        if module in done:
            return
        for target in sorted(graph[module]):
            visit(target, (*path, module))
        done.add(module)

    for module in sorted(graph):
        visit(module, ())


# ------------------------------------------------------------------------------ the method registry
def test_every_method_of_every_spec_resolves():
    from sb3_mprs.experiments import spec as spec_mod

    assert spec_mod.METHODS == tuple(methods.REGISTRY)
    for name, template in EXPERIMENTS.items():
        for key in template.methods:
            method = methods.get(key)
            assert method.key == key and method.kind in methods.KINDS and method.display(name), (name, key)
    for kind in methods.KINDS:
        assert methods.keys(kind), kind
    assert methods.get("none").display() == "MAPPO" and methods.get("none").display("table5") == "Baseline (MAPPO)"
    assert methods.display_name("mprs") == "MPRS-MAPPO" and methods.display_name("not-a-method") == "not-a-method"
    config = tiny_run().search_config()
    for key in methods.keys(methods.HEURISTIC):
        policy = methods.get(key).make(config, seed=0)
        obs = {"local": np.zeros((2, _local_size(config)))}
        if key in methods.CEILINGS:  # privileged: it reads the env, which run_episode hands it
            with pytest.raises(RuntimeError, match="needs the env"):
                policy.predict(obs)
            continue
        actions, _ = policy.predict(obs)
        assert np.asarray(actions).shape == (2,), key
    with pytest.raises(ValueError, match="method 'mprs' is learned, not a heuristic"):
        methods.get("mprs").make(config)
    # the kind decides which overrides a run takes and whether it is trained
    assert set(tiny(methods=("masac",), benchmarl_overrides={"lr": 1e-3}).runs()[0].benchmarl_overrides) == {"lr"}
    assert [methods.get(k).kind.trained for k in ("mprs", "qmix", "greedy")] == [True, True, False]


def _local_size(config) -> int:
    from sb3_mprs.envs.uav_search import UAVSearchEnv

    env = UAVSearchEnv(config)
    obs, _ = env.reset(seed=0)
    return int(obs[env.possible_agents[0]]["local"].shape[0])


def test_unknown_method_lists_the_known_ones():
    with pytest.raises(ValueError) as info:
        methods.get("foo")
    message = str(info.value)
    assert message.startswith("unknown method 'foo'; choose one of ")
    assert all(repr(key) in message for key in methods.REGISTRY)
    with pytest.raises(ValueError, match="unknown method 3"):
        methods.get(3)


def test_collect_restores_the_whole_grid_after_a_subset_run(tmp_path):
    """A run over part of a grid rewrites the experiment's results.csv; collect makes it whole again."""
    from sb3_mprs.experiments import collect

    spec = tiny(methods=("scanline", "greedy"), seeds=2)
    run_experiment(spec, tmp_path, workers=0, progress=False)
    whole = read_rows(tmp_path / spec.name / "results.csv", ROW_TYPES)
    run_experiment(tiny(methods=("greedy",), seeds=(1,)), tmp_path, workers=0, progress=False)  # same name
    assert len(read_rows(tmp_path / spec.name / "results.csv", ROW_TYPES)) == 1
    rows = collect(spec, tmp_path)
    assert rows == whole == read_rows(tmp_path / spec.name / "results.csv", ROW_TYPES)
    info = json.loads((tmp_path / spec.name / "experiment.json").read_text())
    assert info["runs"] == [r.run_id for r in spec.runs()] and info["pending"] == [] and info["failed"] == {}
    # a bigger grid: the runs not done yet are listed as pending, nothing is trained
    bigger = tiny(methods=("scanline", "greedy"), seeds=3)
    assert len(collect(bigger, tmp_path)) == len(whole)
    info = json.loads((tmp_path / spec.name / "experiment.json").read_text())
    assert info["pending"] == [r.run_id for r in bigger.runs() if r.seed == 2]
    assert not any(runner_mod.is_finished(tmp_path, r) for r in bigger.runs() if r.seed == 2)


def test_a_finished_run_whose_spec_json_differs_is_an_error_or_redone(tmp_path):
    spec = RunSpec(
        method="scanline",
        scenario="2v3",
        seed=0,
        budget=1,
        eval_every=0,
        eval_episodes=1,
        env_overrides={"grid_size": 6},
    )
    run_one(spec, tmp_path)
    recorded = run_dir(tmp_path, spec) / "spec.json"
    data = json.loads(recorded.read_text())
    # as an older version of sb3_mprs would have made the folder (a spec.json without what it resolved to, so not
    # hashable to the folder's name), its done.json recording that spec.json
    older = {k: v for k, v in data.items() if k != "resolved"}
    recorded.write_text(json.dumps({**older, "eval_episodes": 5}))
    marker = recorded.parent / runner_mod.MARKER
    marker.write_text(json.dumps({**json.loads(marker.read_text()), **runner_mod.checksums(recorded.parent)}))
    with pytest.raises(ValueError, match=r"records another spec than this run's \(eval_episodes: 5 -> 1"):
        run_one(spec, tmp_path)
    # today's spec.json of another run, its checksum recorded again: not this folder's run, so a damaged one
    recorded.write_text(json.dumps({**data, "eval_episodes": 5}))
    marker.write_text(json.dumps({**json.loads(marker.read_text()), **runner_mod.checksums(recorded.parent)}))
    with pytest.warns(runner_mod.DamagedRunWarning, match=r"spec.json records the spec of run 'scanline-2v3-s0-"):
        assert not runner_mod.is_finished(tmp_path, spec)
    # edited by hand after the run (done.json records another spec.json): a damaged run, set aside and redone
    recorded.write_text(json.dumps({**data, "eval_episodes": 3}))
    with pytest.warns(runner_mod.DamagedRunWarning, match="spec.json does not match the sha256 done.json records"):
        assert not runner_mod.is_finished(tmp_path, spec)
    rows = run_one(spec, tmp_path)
    assert json.loads(recorded.read_text()) == data and runner_mod.is_finished(tmp_path, spec)
    assert rows == runner_mod.read_results(next(tmp_path.glob("runs/*.damaged-*")) / "results.csv")
    (aside,) = tmp_path.glob("runs/*.damaged-*")  # the edited folder, kept as it was
    assert json.loads((aside / "spec.json").read_text()) == {**data, "eval_episodes": 3}


# ------------------------------------------------------------------------------ run ids follow the defaults
def test_changing_a_search_config_default_changes_every_run_id(monkeypatch):
    """A run id hashes the resolved world, so a changed default never passes old-world runs off as finished."""
    from sb3_mprs.envs import config as config_mod

    specs = [experiment(name) for name in ("table3", "table6", "fig12")]
    before = {run.run_id for spec in specs for run in spec.runs()}
    for name, scenario in dict(config_mod.SCENARIOS).items():  # as if SearchConfig's eta_exist default changed
        monkeypatch.setitem(config_mod.SCENARIOS, name, scenario.replace(eta_exist=scenario.eta_exist / 2))
    after = {run.run_id for spec in specs for run in spec.runs()}
    assert len(after) == len(before) > 0
    assert not before & after  # every single id changed
    monkeypatch.undo()
    assert {run.run_id for spec in specs for run in spec.runs()} == before  # and the hash is a pure function


def test_an_override_equal_to_the_default_resolves_to_the_same_world_but_is_another_spec():
    plain = RunSpec(method="greedy", scenario="2v3", seed=0, budget=1, eval_every=0, eval_episodes=1)
    explicit = plain.replace(env_overrides={"eta_exist": plain.search_config().eta_exist})
    assert plain.resolved() == explicit.resolved()
    assert plain.run_id != explicit.run_id  # the spec's fields are hashed too


def test_resolved_records_every_field_of_the_world_the_shaping_and_the_algorithm():
    import dataclasses

    from sb3_mprs import MPRSPPO, ShapingConfig
    from sb3_mprs.envs import SearchConfig

    spec = RunSpec(
        method="mprs",
        scenario="4v6",
        seed=0,
        budget=1,
        eval_every=0,
        eval_episodes=1,
        algo_overrides={"learning_rate": 1e-4},
        shaping_overrides={"warmup_rollouts": 3},
    )
    resolved = spec.resolved()
    assert set(resolved["search_config"]) == {f.name for f in dataclasses.fields(SearchConfig)}
    assert resolved["search_config"] == dataclasses.asdict(spec.search_config())
    # every field but the user potentials (functions, which no run spec can hold: they are not JSON) and the
    # fields added since run ids were published, at their defaults (so the ids of older runs stay)
    later = {"potentials", "correlate"}
    assert set(resolved["shaping_config"]) == {f.name for f in dataclasses.fields(ShapingConfig)} - later
    assert resolved["shaping_config"]["warmup_rollouts"] == 3
    assert resolved["centralised_critic"] is True
    algo = resolved["algo_kwargs"]
    assert algo["learning_rate"] == 1e-4  # the override
    assert algo["n_steps"] == 128 and algo["gamma"] == 0.99  # MPRSPPO's own default, SB3 PPO's default
    import inspect

    assert algo["n_steps"] == inspect.signature(MPRSPPO.__init__).parameters["n_steps"].default
    heuristic = RunSpec(method="greedy", scenario="4v6", seed=0, budget=1, eval_every=0, eval_episodes=1)
    assert set(heuristic.resolved()) == {"search_config"}  # no options
    scanline = heuristic.replace(method="scanline")  # its options, at their defaults
    assert scanline.resolved()["policy_options"] == {"pattern": "rings", "inset": None}
    rows = scanline.replace(heuristic_overrides={"pattern": "rows"})  # the legacy options: left out
    assert set(rows.resolved()) == {"search_config"}


def test_spec_json_records_the_resolved_world_and_reads_back(tmp_path):
    spec = RunSpec(
        method="scanline",
        scenario="2v3",
        seed=0,
        budget=1,
        eval_every=0,
        eval_episodes=1,
        env_overrides={"grid_size": 6},
    )
    run_one(spec, tmp_path)
    recorded = json.loads((run_dir(tmp_path, spec) / "spec.json").read_text())
    assert recorded["resolved"]["search_config"]["grid_size"] == 6
    assert recorded["resolved"]["search_config"]["outward_bias"] == spec.search_config().outward_bias
    assert RunSpec.from_dict(recorded) == spec
    assert runner_mod.spec_differences(recorded, spec) == []
    legacy = {k: v for k, v in recorded.items() if k != "resolved"}  # a spec.json from before the record
    assert [d.split(":")[0] for d in runner_mod.spec_differences(legacy, spec)] == ["resolved"]


def test_the_hard_world_records_stay_readable_and_replay():
    """The runs moved to results/hard_world/: their spec and trajectory files load, the recorded world is the hard
    variant (its config predates outward_bias: ``motion="outward"``), a trajectory replays to its recorded end,
    and today's run id of the same spec differs from the folder name (the records are frozen)."""
    from sb3_mprs.envs import hard_world
    from sb3_mprs.experiments import trajectory

    runs = sorted((ROOT / "results" / "hard_world" / "experiments" / "runs").glob("*-4v6-s0-*"))
    assert runs
    for run in runs[:3]:
        recorded = json.loads((run / "spec.json").read_text())
        spec = RunSpec.from_dict(recorded)
        assert spec.run_id != run.name
        assert spec.run_id.rsplit("-", 1)[0] == run.name.rsplit("-", 1)[0]  # the same method, scenario, seed
        data = trajectory.read(run / trajectory.TRAJECTORY)
        assert "motion" in data["config"]
        assert trajectory.config_of(data) == hard_world(spec.scenario)
    assert trajectory.replay(trajectory.read(runs[0] / trajectory.TRAJECTORY))["n_found"] >= 0
