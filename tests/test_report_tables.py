"""The reports' convergence-speed and rliable sections (Tables 3 and 5), with and without rliable."""

from __future__ import annotations

import sys

import pytest

from sb3_mprs.experiments import experiment
from sb3_mprs.experiments.report import builders, stats, tables, write_report


def row(run_id, method, t, det, final=None, kind="learned"):
    return {
        "run_id": run_id,
        "method": method,
        "kind": kind,
        "scenario": "4v6",
        "seed": int(run_id[-1]),
        "cooperative": None,
        "n_uavs": 4,
        "timesteps": t,
        "detection_rate": det,
        "global_return": 100.0 * det,
        "final": final,
    }


def curve(run_id, method, values, final=None):
    rows = [row(run_id, method, i * 100_000, v) for i, v in enumerate(values)]
    if final is not None:
        rows.append(row(run_id, method, (len(values) - 1) * 100_000, final, final=True))
    return rows


def report_rows():
    """MAPPO's finals 0.8 (a final row) and 0.4: level 0.54; MPRS-MAPPO reaches it at 100k and 200k."""
    return (
        curve("none-0", "none", [0.0, 0.4, 0.6], final=0.8)
        + curve("none-1", "none", [0.0, 0.2, 0.4])
        + curve("mprs-0", "mprs", [0.0, 0.6, 0.6])
        + curve("mprs-1", "mprs", [0.1, 0.3, 0.7])
        + [row("greedy-0", "greedy", 0, 0.7, kind="heuristic"), row("greedy-1", "greedy", 0, 0.7, kind="heuristic")]
    )


def hide_rliable(monkeypatch):
    for name in ("rliable", "rliable.library", "rliable.metrics"):
        monkeypatch.setitem(sys.modules, name, None)


def section(text, heading):
    """The lines of ``text`` from ``heading`` to the next heading or figure."""
    lines = text.splitlines()
    start = lines.index(heading)
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith(("## ", "!["))), len(lines))
    return "\n".join(lines[start:end])


def test_format_steps():
    assert [tables.format_steps(x) for x in (0, 999, 40_960, 401_408, 1_200_000)] == [
        "0",
        "999",
        "41k",
        "401k",
        "1.20M",
    ]
    assert tables.format_steps(float("inf")) == "not reached"


def test_convergence_table_of_made_up_curves():
    text = tables.convergence_table(report_rows(), ["mprs", "none", "greedy"])
    lines = text.splitlines()
    assert lines[0] == (
        "| Method | Seeds reaching 54.0% | Agent-steps to reach it | Detection AUC (%) "
        "| Late slope (pp per 1M agent-steps) | seeds |"
    )
    assert len(lines) == 4  # header, rule, MPRS-MAPPO, MAPPO: the heuristic has no curve
    # steps: median of 100k, 200k; its resampled medians are 100k, 150k or 200k. AUC: 0.45 and 0.35. Late slope
    # (three points, so the last two): flat (0.6, 0.6) and +0.4 in 100k, i.e. 0 and 400 points per 1M
    assert lines[2] == "| MPRS-MAPPO | 2/2 | 150k [100k, 200k] | 40.0 [35.0, 45.0] | 200.0 [0.0, 400.0] | 2 |"
    # one seed never reaches it: the median of (200k, not reached) is not reached; AUC 0.35 and 0.20; both
    # seeds end +0.2 in 100k (the final row, 0.8, is no curve point)
    assert lines[3] == (
        "| MAPPO | 1/2 | not reached [200k, not reached] | 27.5 [20.0, 35.0] | 200.0 [200.0, 200.0] | 2 |"
    )


def test_convergence_table_says_when_no_seed_ever_reaches_it():
    rows = report_rows() + curve("qmix-0", "qmix", [0.0, 0.1, 0.2]) + curve("qmix-1", "qmix", [0.0, 0.2, 0.3])
    text = tables.convergence_table(rows, ["qmix"])
    assert "| QMIX | 0/2 | not reached | " in text


def test_rliable_table_of_made_up_finals():
    pytest.importorskip("rliable")
    text = tables.rliable_table(report_rows(), ["mprs", "none", "greedy"], reps=200)
    lines = text.splitlines()
    assert lines[0] == (
        "| Method | IQM detection rate (%) | IQM global return | P(detection > MAPPO) | P(return > MAPPO) | seeds |"
    )
    assert len(lines) == 4  # no heuristic row
    # MPRS-MAPPO's finals 0.6, 0.7 (two seeds: nothing trimmed); against MAPPO's 0.8, 0.4 it wins 2 of 4 pairs
    assert lines[2].startswith("| MPRS-MAPPO | 65.0 [") and "| 0.50 [" in lines[2] and lines[2].endswith("| 2 |")
    # MAPPO's IQM uses its final row (0.8), and MAPPO is not compared with itself
    assert lines[3].startswith("| MAPPO | 60.0 [") and lines[3].endswith("| — | — | 2 |")


def test_rliable_table_without_rliable_is_one_line(monkeypatch):
    hide_rliable(monkeypatch)
    text = tables.rliable_table(report_rows(), ["mprs", "none"])
    assert text == f"{stats.RLIABLE_MISSING}: no interquartile means or probabilities of improvement in this report."
    assert "\n" not in text


@pytest.mark.parametrize("name", ["table3", "table5"])
def test_reports_have_both_sections(tmp_path, name):
    pytest.importorskip("rliable")
    spec = experiment(name, budget=200_000, seeds=2, eval_every=100_000, methods=("mprs", "none"))
    text = write_report(spec, tmp_path / "out", tmp_path / "rep", rows=report_rows(), trajectories=False).read_text()
    speed = section(text, "## Convergence speed (4v6)")
    assert "| MPRS-MAPPO | 2/2 | 150k [100k, 200k] |" in speed
    base = "Baseline (MAPPO)" if name == "table5" else "MAPPO"
    assert f"90% of {base}'s final detection rate (the mean of its 2 seeds' final evaluations, 60.0%)" in speed
    assert f"| {base} | 1/2 | not reached [200k, not reached] |" in speed
    rl = section(text, "## rliable: interquartile mean and probability of improvement (4v6)")
    assert "IQM detection rate (%)" in rl and "rliable.metrics.probability_of_improvement" in rl
    assert stats.RLIABLE_MISSING not in text


def test_report_builds_without_rliable(monkeypatch, tmp_path):
    hide_rliable(monkeypatch)
    spec = experiment("table3", budget=200_000, seeds=2, eval_every=100_000, methods=("mprs", "none", "greedy"))
    text = write_report(spec, tmp_path / "out", tmp_path / "rep", rows=report_rows(), trajectories=False).read_text()
    rl = section(text, "## rliable: interquartile mean and probability of improvement (4v6)")
    assert rl.splitlines()[2] == (
        f"{stats.RLIABLE_MISSING}: no interquartile means or probabilities of improvement in this report."
    )
    assert "IQM detection rate" not in text and "aggregate_iqm" not in text
    assert "| MPRS-MAPPO | 2/2 | 150k [100k, 200k] |" in section(text, "## Convergence speed (4v6)")


def test_training_statistics_without_mappo_or_trained_runs():
    rows = [r for r in report_rows() if r["method"] != "none"]
    lines = builders.training_statistics(rows, ["mprs", "greedy"], "4v6")
    assert any(line.startswith("No MAPPO runs in this report, so no level to reach") for line in lines)
    assert "| MPRS-MAPPO | — | — | 40.0 [35.0, 45.0] | 200.0 [0.0, 400.0] | 2 |" in "\n".join(lines)
    heuristics = [r for r in report_rows() if r["method"] == "greedy"]
    assert builders.training_statistics(heuristics, ["greedy"], "4v6") == []


def test_table5_has_no_welch_p_for_a_fixed_policy(tmp_path):
    spec = experiment("table5", budget=200_000, seeds=2, eval_every=100_000, methods=("mprs", "none", "greedy"))
    text = write_report(spec, tmp_path / "out", tmp_path / "rep", rows=report_rows(), trajectories=False).read_text()
    table = section(text, "## Table 5: ablations (4v6)")
    greedy = next(line for line in table.splitlines() if line.startswith("| Greedy belief |"))
    assert greedy.split(" | ")[5] == "—"  # the p column: greedy's two seeds are one sample
    mprs = next(line for line in table.splitlines() if line.startswith("| MPRS-MAPPO |"))
    assert mprs.split(" | ")[5] != "—"  # a trained variant is tested
    assert "not corrected for the 1 comparisons" in table
    assert "none for Greedy belief (a fixed policy: its seeds fly it on the same episodes, one sample)" in table
    plain = experiment("table5", budget=200_000, seeds=2, eval_every=100_000, methods=("mprs", "none"))
    text = write_report(plain, tmp_path / "o2", tmp_path / "r2", rows=report_rows(), trajectories=False).read_text()
    assert "fixed policy" not in text
