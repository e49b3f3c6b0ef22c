"""The Optuna study of benchmarks/tune.py: a tiny study, its resumption, its CSV/JSON and its argument checks."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("optuna")

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "tune.py"
TINY = ["--budget", "4096", "--eval-every", "2048", "--eval-episodes", "2", "--scenario", "2v3"]


def _run(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    files = ["--storage", str(tmp_path / "s.db"), "--csv", str(tmp_path / "t.csv"), "--best", str(tmp_path / "b.json")]
    return subprocess.run(
        [sys.executable, str(SCRIPT), *TINY, *files, *args], capture_output=True, text=True, timeout=600
    )


def _rows(tmp_path: Path) -> list[dict[str, str]]:
    with open(tmp_path / "t.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_a_study_runs_resumes_and_records_every_trial(tmp_path):
    first = _run(tmp_path, "--space", "legacy", "--trials", "2")
    assert first.returncode == 0, first.stdout + first.stderr
    rows = _rows(tmp_path)
    assert [r["number"] for r in rows] == ["0", "1"]
    assert {r["state"] for r in rows} == {"COMPLETE"}
    for row in rows:
        curve = json.loads(row["curve"])
        assert [step for step, _ in curve] == [0, 2048, 4096]  # evaluations at 0, every 2048 and the end
        assert float(row["value"]) == curve[-1][1]  # the objective is the last evaluation's detection rate
        assert 0.0 <= float(row["value"]) <= 1.0
        assert row["params_net_arch"] in {"64x2", "128x2", "256x2", "256x3"}
    best = json.loads((tmp_path / "b.json").read_text())
    assert best["n_complete"] == 2 and best["best_value"] == max(float(r["value"]) for r in rows)
    # resumed: the same storage gets one more trial, the earlier two are kept, and the new one is not a repeat
    second = _run(tmp_path, "--space", "legacy", "--trials", "3")
    assert second.returncode == 0, second.stdout + second.stderr
    rows_after = _rows(tmp_path)
    assert [r["number"] for r in rows_after] == ["0", "1", "2"]
    assert rows_after[:2] == rows
    params = [{k: v for k, v in r.items() if k.startswith("params_")} for r in rows_after]
    assert params[2] not in params[:2]
    # nothing left to do: --trials 3 again trains nothing and rewrites the same records
    third = _run(tmp_path, "--space", "legacy", "--trials", "3")
    assert third.returncode == 0 and _rows(tmp_path) == rows_after
    # the SQLite file lost (a fresh clone): the study is rebuilt from the CSV and goes on from its trials
    (tmp_path / "s.db").unlink()
    refused = _run(tmp_path, "--space", "legacy", "--trials", "4", "--budget", "8192")
    assert refused.returncode != 0 and "trial 0 was run with budget=4096 (the command: 8192)" in refused.stderr
    assert _rows(tmp_path) == rows_after  # the records are left as they were
    fourth = _run(tmp_path, "--space", "legacy", "--trials", "4")
    assert fourth.returncode == 0 and "3 finished trials restored" in fourth.stdout, fourth.stdout + fourth.stderr
    rows_restored = _rows(tmp_path)
    assert rows_restored[:3] == rows_after  # parameters, values, durations and curves as they were
    assert rows_restored[3]["number"] == "3" and rows_restored[3]["state"] == "COMPLETE"
    assert {k: v for k, v in rows_restored[3].items() if k.startswith("params_")} not in params


def test_a_learner_study_starts_from_the_default_learner(tmp_path):
    out = _run(tmp_path, "--trials", "2")
    assert out.returncode == 0, out.stdout + out.stderr
    first, second = _rows(tmp_path)
    # trial 0 is the default learner, enqueued; the next is sampled from the learner's space
    assert first["params_feature_norm"] == "True" and float(first["params_action_prior"]) == 2.0
    assert float(first["params_learning_rate"]) == 5e-4 and first["params_warm_start"] == "none"
    assert "params_net_arch" not in first
    assert second["params_warm_start"] == "none"  # a 4096-step budget cannot hold the warm start's demonstrations
    assert json.loads((tmp_path / "b.json").read_text())["space"] == "learner"


@pytest.mark.parametrize(
    "args, message",
    [
        (["--trials", "-1"], "--trials must be >= 0"),
        (["--eval-episodes", "0"], "--eval-episodes must be >= 1"),
        (["--eval-every", "8192"], "--eval-every (8192) must be <= --budget (4096)"),
        (["--env", "critic_state=nope"], "SearchConfig.critic_state"),
        (["--env", "grid"], "--env takes KEY=VALUE pairs"),
    ],
)
def test_bad_arguments_are_refused_before_anything_is_written(tmp_path, args, message):
    out = _run(tmp_path, *args)
    assert out.returncode == 2 and message in out.stderr
    assert not any(tmp_path.iterdir())
