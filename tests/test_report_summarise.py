"""benchmarks/summarise_runs.py: a run's final row (the later one on a tie), rliable's IQM columns beside the means."""

from __future__ import annotations

import csv
import importlib.util
import json
import sys
from pathlib import Path

import pytest

from sb3_mprs.experiments.report import stats

ROOT = Path(__file__).resolve().parents[1]


def hide_rliable(monkeypatch):
    for name in ("rliable", "rliable.library", "rliable.metrics"):
        monkeypatch.setitem(sys.modules, name, None)


@pytest.fixture
def summarise(monkeypatch):
    spec = importlib.util.spec_from_file_location("summarise_runs", ROOT / "benchmarks" / "summarise_runs.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "summarise_runs", module)
    spec.loader.exec_module(module)
    return module


def write_run(out: Path, run_id: str, method: str, seed: int, rows: list[dict]) -> None:
    folder = out / "runs" / run_id
    folder.mkdir(parents=True)
    spec = {"method": method, "scenario": "4v6", "budget": 200_000, "seed": seed}
    (folder / "spec.json").write_text(json.dumps(spec))
    fields = ["run_id", "method", "timesteps", "detection_rate", "global_return", "return_std", "final"]
    with open(folder / "results.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fields)
        writer.writeheader()
        for r in rows:
            writer.writerow({k: r.get(k, "") for k in fields})
    (folder / "done.json").write_text("{}")


def probe_dir(tmp_path: Path) -> Path:
    out = tmp_path / "probe"
    dets = {0: 0.5, 1: 0.6, 2: 0.7, 3: 1.0}
    for seed, det in dets.items():
        rows = [
            {"timesteps": 0, "detection_rate": 0.1, "global_return": 10.0},
            {"timesteps": 200_000, "detection_rate": 0.0, "global_return": 0.0, "return_std": 1.0},
            # the final evaluation at the same timesteps, written after the periodic row: the one to take
            {
                "timesteps": 200_000,
                "detection_rate": det,
                "global_return": 100 * det,
                "return_std": 1.0,
                "final": "true",
            },
        ]
        write_run(out, f"none-s{seed}", "none", seed, rows)
    write_run(out, "greedy-s0", "greedy", 0, [{"timesteps": 0, "detection_rate": 0.9, "global_return": 90.0}])
    return out


def test_summarise_runs_groups_by_every_benchmarl_setting(summarise):
    """A BenchMARL run's algorithm, model and reward-scale settings each make a group of their own."""
    base = {"method": "masac", "scenario": "4v6", "budget": 1_000_000}
    assert summarise.group_key(base) == ("masac", "4v6", "1000000", "-")
    tuned = {
        **base,
        "benchmarl_overrides": {"lr": 0.0003},
        "benchmarl_algorithm_overrides": {"alpha_init": 0.05},
        "benchmarl_model_overrides": {"num_cells": [64]},
        "benchmarl_reward_scale": 0.1,
    }
    assert summarise.group_key(tuned)[3] == "lr=0.0003 masac.alpha_init=0.05 model.num_cells=[64] reward_scale=0.1"
    assert summarise.group_key({**base, "benchmarl_reward_scale": 1.0}) == summarise.group_key(base)


def test_summarise_runs_takes_the_final_row_and_adds_the_iqm(summarise, tmp_path):
    pytest.importorskip("rliable")
    text = summarise.table(summarise.finished_runs(probe_dir(tmp_path)), "none")
    lines = text.splitlines()
    assert "| detection rate % | IQM detection rate % | global return | IQM global return |" in lines[0]
    mappo = next(line for line in lines if line.startswith("| none |")).split(" | ")
    # finals (the later rows) 0.5 0.6 0.7 1.0: mean 70.0; the IQM of four runs drops one at each end: 65.0
    assert mappo[4] == "0,1,2,3"
    assert [c.split(" [")[0] for c in mappo[5:9]] == ["70.0", "65.0", "70.0", "65.0"]
    greedy = next(line for line in lines if line.startswith("| greedy |"))
    assert greedy.split(" | ")[5:9] == ["90.0", "—", "90.0", "—"]


def test_summarise_runs_without_rliable(summarise, tmp_path, monkeypatch, capsys):
    hide_rliable(monkeypatch)
    assert summarise.main([str(probe_dir(tmp_path)), "--out", str(tmp_path / "probes.md")]) == 0
    printed = capsys.readouterr().out
    assert "IQM detection" not in printed.splitlines()[0]
    assert f"IQM: {stats.RLIABLE_MISSING}: no IQM columns." in printed
    assert stats.RLIABLE_MISSING in (tmp_path / "probes.md").read_text()


def write_final(out: Path, run_id: str, method: str, seed: int, det: float, env: dict | None = None, **spec) -> None:
    write_run(out, run_id, method, seed, [{"timesteps": 200_000, "detection_rate": det, "global_return": 100 * det}])
    path = out / "runs" / run_id / "spec.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), "env_overrides": env or {}, **spec}))


def test_world_pairs_compare_each_probe_with_the_reference_in_its_own_world(summarise, tmp_path):
    out = tmp_path / "probe"
    paper = {"local_obs": "paper"}
    for seed, (a, b, c, d) in enumerate([(0.60, 0.62, 0.40, 0.45), (0.70, 0.66, 0.42, 0.47), (0.65, 0.64, 0.44, 0.49)]):
        write_final(out, f"none-s{seed}", "none", seed, a)
        write_final(out, f"mprs-s{seed}", "mprs", seed, b)
        write_final(out, f"none-p{seed}", "none", seed, c, paper)
        write_final(out, f"mprs-p{seed}", "mprs", seed, d, paper)
        # other overrides are not a world of their own: never paired
        write_final(out, f"mprs-x{seed}", "mprs", seed, 0.99, paper, shaping_overrides={"scale": 2.0})
        write_final(out, f"qmix-x{seed}", "qmix", seed, 0.99, paper, benchmarl_reward_scale=0.1)
    write_run(out, "greedy-s0", "greedy", 0, [{"timesteps": 0, "detection_rate": 0.9, "global_return": 90.0}])
    rows = [
        line.split(" | ")
        for line in summarise.world_pairs(summarise.finished_runs(out), "none", iqm=False).splitlines()
    ]
    assert rows[0][3:] == [
        "method",
        "seeds",
        "seeds of none",
        "Δ detection (pp)",
        "p (detection)",
        "Δ global return",
        "p (return) |",
    ]
    assert [r[2] for r in rows[2:]] == [
        "-",
        "local_obs=paper",
    ]  # one pair per world; greedy and the scale probe left out
    # default world: mprs 0.64 vs none 0.65 -> -1.0 pp; paper world: 0.47 vs 0.42 -> +5.0 pp, return +5.0
    assert rows[2][6] == "-1.0" and rows[3][6] == "+5.0" and rows[3][8] == "+5.0"
    # paper world: both groups have the same spread (0.02 apart), shifted by 0.05: Welch t = 0.05 / sqrt(2 * 0.0004 / 3)
    t = 0.05 / (2 * 0.02**2 / 3) ** 0.5
    p = 2 * summarise.stats.t.sf(t, 4)  # equal variances: Welch's df is 2 (n - 1)
    assert rows[3][7] == f"{p:.2f}"


def test_world_pairs_add_the_probability_of_improvement(summarise, tmp_path):
    pytest.importorskip("rliable")
    out = tmp_path / "probe"
    for seed in range(3):
        write_final(out, f"none-p{seed}", "none", seed, 0.40 + 0.01 * seed, {"local_obs": "paper"})
        write_final(out, f"mprs-p{seed}", "mprs", seed, 0.50 + 0.01 * seed, {"local_obs": "paper"})
    row = summarise.world_pairs(summarise.finished_runs(out), "none", iqm=True).splitlines()[2].split(" | ")
    # every seed of mprs beats every seed of none: P = 1 and every resample keeps it there
    assert row[-2:] == ["1.00 [1.00, 1.00]", "1.00 [1.00, 1.00] |"]
    assert summarise.world_pairs(summarise.finished_runs(out), "ippo") == ""  # no reference, no pairs
