"""Per-scenario budgets (issue 15): ``ExperimentSpec.scenario_budgets``, fig12's scaling by task size, the CLI."""

from __future__ import annotations

import re

import numpy as np
import pytest

from sb3_mprs import cli
from sb3_mprs.cli import main
from sb3_mprs.cli.parse import parse_args
from sb3_mprs.experiments.report import builders, figures, stats
from sb3_mprs.experiments.report.figures import on_x_axis
from sb3_mprs.experiments.report.header import header_lines
from sb3_mprs.experiments.spec import LATER_FIELDS, ExperimentSpec, experiment, scaled_budgets

SMALL = {"name": "scales", "methods": ("none",), "scenarios": ("2v3", "4v6", "6v9"), "seeds": (0,)}


def small(**changes) -> ExperimentSpec:
    return ExperimentSpec(**{**SMALL, "budget": 600, "eval_every": 100, "eval_episodes": 2, **changes})


def budgets_of_runs(spec: ExperimentSpec) -> dict[str, set[tuple[int, int]]]:
    out: dict[str, set[tuple[int, int]]] = {}
    for run in spec.runs():
        out.setdefault(run.scenario, set()).add((run.budget, run.eval_every))
    return out


# ------------------------------------------------------------------------------ the field
def test_runs_get_their_scenario_budget_and_a_proportional_eval_every():
    spec = small(scenario_budgets={"2v3": 300, "6v9": 900})
    assert budgets_of_runs(spec) == {"2v3": {(300, 50)}, "4v6": {(600, 100)}, "6v9": {(900, 150)}}
    assert [spec.budget_of(s) for s in spec.scenarios] == [(300, 50), (600, 100), (900, 150)]
    # as many evaluation points everywhere; 0 stays 0; a tiny budget still evaluates every >= 1 agent-step
    assert {b // e for s in spec.scenarios for b, e in [spec.budget_of(s)]} == {6}
    assert small(eval_every=0, scenario_budgets={"2v3": 300}).budget_of("2v3") == (300, 0)
    assert small(eval_every=7, scenario_budgets={"2v3": 1}).budget_of("2v3") == (1, 1)
    assert small(eval_every=100, scenario_budgets={"2v3": 1000}).budget_of("2v3") == (1000, 167)  # rounded
    # an exact half rounds up (Python's round() would give the even 2 for 2.5): 5 * 300 / 600 = 2.5 -> 3
    assert small(eval_every=5, scenario_budgets={"2v3": 300}).budget_of("2v3") == (300, 3)
    with pytest.raises(ValueError, match=r"ExperimentSpec.budget_of scenario must be one of"):
        spec.budget_of("field")


def test_without_scenario_budgets_every_run_has_the_spec_budget_and_the_same_dict():
    plain = small()
    assert budgets_of_runs(plain) == {s: {(600, 100)} for s in SMALL["scenarios"]}
    assert "scenario_budgets" in LATER_FIELDS and "scenario_budgets" not in plain.to_dict()
    assert small(scenario_budgets={}).to_dict() == plain.to_dict() and small(scenario_budgets={}) == plain
    spelled = small(scenario_budgets={"4v6": 600})  # the spec's own budget: the same runs, but another spec
    assert [r.run_id for r in spelled.runs()] == [r.run_id for r in plain.runs()]
    assert spelled.to_dict()["scenario_budgets"] == {"4v6": 600}
    tuned = small(scenario_budgets={"6v9": 900})
    assert tuned.to_dict()["scenario_budgets"] == {"6v9": 900}
    for again in (small(scenario_budgets={"6v9": np.int64(900)}), small(scenario_budgets=[("6v9", 900)])):
        assert again == tuned and hash(again) == hash(tuned)
    changed = {r.scenario for r, p in zip(tuned.runs(), plain.runs(), strict=True) if r.run_id != p.run_id}
    assert changed == {"6v9"}  # only the runs of the scenario with its own budget are new


@pytest.mark.parametrize(
    ("value", "error", "message"),
    [
        (
            {"field": 100},
            ValueError,
            "ExperimentSpec.scenario_budgets sets 'field', which is not one of the "
            "experiment's scenarios (2v3, 4v6, 6v9)",
        ),
        ({"2v3": 0}, ValueError, r"ExperimentSpec.scenario_budgets['2v3'] must be an int in [1, inf), got 0"),
        (
            {"2v3": 2.5e6},
            TypeError,
            r"ExperimentSpec.scenario_budgets['2v3'] must be an int in [1, inf), got 2500000.0",
        ),
        ({"2v3": True}, TypeError, r"ExperimentSpec.scenario_budgets['2v3'] must be an int in [1, inf), got True"),
        ({"2v3": "1000"}, TypeError, r"ExperimentSpec.scenario_budgets['2v3'] must be an int"),
        ("2v3=1000", TypeError, "ExperimentSpec.scenario_budgets must be a mapping"),
    ],
)
def test_bad_scenario_budgets_are_refused_with_the_field_the_value_and_the_rule(value, error, message):
    with pytest.raises(error) as info:
        small(scenario_budgets=value)
    assert message in str(info.value)


# ------------------------------------------------------------------------------ fig12: scaled by task size
@pytest.mark.parametrize(
    ("scale", "budget", "every"),
    [("quick", 1_000_000, 40_000), ("full", 3_000_000, 60_000), ("paper", 5_000_000, 100_000)],
)
def test_fig12_scales_the_budget_of_4v6_by_the_number_of_uavs(scale, budget, every):
    spec = experiment("fig12", scale=scale)
    assert (spec.budget, spec.eval_every) == (budget, every)  # 4v6's, the reference
    assert dict(spec.scenario_budgets) == {"2v3": budget // 2, "6v9": budget * 3 // 2}
    assert budgets_of_runs(spec) == {
        "2v3": {(budget // 2, every // 2)},
        "4v6": {(budget, every)},
        "6v9": {(budget * 3 // 2, every * 3 // 2)},
    }
    # the same environment steps (agent-steps / UAVs) and the same evaluation points at every scale
    n_uavs = {run.scenario: run.search_config().n_uavs for run in spec.runs()}
    assert {run.budget // n_uavs[run.scenario] for run in spec.runs()} == {budget // 4}
    assert {run.budget // run.eval_every for run in spec.runs()} == {budget // every}


def test_fig12_paper_scale_is_the_issue_15_schedule():
    spec = experiment("fig12", scale="paper")
    assert [spec.budget_of(s) for s in spec.scenarios] == [
        (2_500_000, 50_000),
        (5_000_000, 100_000),
        (7_500_000, 150_000),
    ]
    assert {r.final_eval_episodes for r in spec.runs()} == {200}


def test_fig12_4v6_runs_are_still_shared_and_only_the_other_scales_are_new():
    scaled, unscaled, fig10 = experiment("fig12"), experiment("fig12", scenario_budgets={}), experiment("fig10")
    assert {r.run_id for r in fig10.runs()} <= {r.run_id for r in scaled.runs()}
    new = {r.scenario for r, u in zip(scaled.runs(), unscaled.runs(), strict=True) if r.run_id != u.run_id}
    assert new == {"2v3", "6v9"}


def test_fig12_scaling_follows_the_budget_given_and_the_scenarios_chosen():
    spec = experiment("fig12", budget=400_000, eval_every=10_000)
    assert [spec.budget_of(s) for s in spec.scenarios] == [(200_000, 5_000), (400_000, 10_000), (600_000, 15_000)]
    # the budget stays 4v6's when 4v6 is not run
    assert dict(experiment("fig12", scenarios=("2v3",)).scenario_budgets) == {"2v3": 500_000}
    only_4v6 = experiment("fig12", scenarios=("4v6",))
    assert not only_4v6.scenario_budgets and "scenario_budgets" not in only_4v6.to_dict()
    # a world with as many UAVs at every scale: nothing to scale
    same = experiment("fig12", env_overrides={"n_uavs": 4})
    assert not same.scenario_budgets and {r.budget for r in same.runs()} == {1_000_000}


def test_explicit_scenario_budgets_replace_the_scaling():
    spec = experiment("fig12", scenario_budgets={"6v9": 9_000_000})
    assert [spec.budget_of(s) for s in spec.scenarios] == [
        (1_000_000, 40_000),
        (1_000_000, 40_000),
        (9_000_000, 360_000),
    ]
    off = experiment("fig12", scenario_budgets={})  # one budget for every scenario
    assert not off.scenario_budgets and {(r.budget, r.eval_every) for r in off.runs()} == {(1_000_000, 40_000)}
    # the other experiments do not scale, but take scenario budgets when asked
    assert experiment("table3", scenarios=("2v3", "4v6")).scenario_budgets == {}
    tuned = experiment("table5", methods=("none",), seeds=1, scenarios=("2v3", "4v6"), scenario_budgets={"2v3": 10})
    assert budgets_of_runs(tuned) == {"2v3": {(10, 1)}, "4v6": {(1_000_000, 40_000)}}
    with pytest.raises(ValueError, match=r"sets '6v9', which is not one of the experiment's scenarios \(4v6\)"):
        experiment("table3", scenario_budgets={"6v9": 100})


def test_scaled_budgets_by_hand():
    assert scaled_budgets(1000, ("2v3", "4v6", "6v9", "field")) == {"2v3": 500, "6v9": 1500, "field": 250}
    assert scaled_budgets(3, ("field",)) == {"field": 1}  # never below one agent-step
    assert scaled_budgets(1000, ("2v3",), reference="2v3") == {}
    assert scaled_budgets(1000, ("4v6",), reference="2v3") == {"4v6": 2000}


# ------------------------------------------------------------------------------ the report header
def test_header_prints_each_scenario_budget_when_they_differ(tmp_path):
    scaled = "\n".join(header_lines(experiment("fig12"), tmp_path, None))
    assert (
        "- budget per training run by scenario: 2v3 500,000 agent-steps (evaluated every 20,000), 4v6 1,000,000 "
        "agent-steps (evaluated every 40,000), 6v9 1,500,000 agent-steps (evaluated every 60,000); each "
        "evaluation on 20 fixed episodes (seeds 10000...10019, deterministic actions)\n"
    ) in scaled
    one = "\n".join(header_lines(experiment("fig12", scenario_budgets={}), tmp_path, None))
    assert (
        "- budget 1,000,000 agent-steps per training run, evaluated every 40,000 agent-steps on 20 fixed episodes "
        "(seeds 10000...10019, deterministic actions)\n"
    ) in one
    # a single scenario with its own budget: that budget, on the one-budget line
    own = "\n".join(header_lines(small(scenarios=("4v6",), scenario_budgets={"4v6": 1200}), tmp_path, None))
    assert "- budget 1,200 agent-steps per training run, evaluated every 200 agent-steps on 2 fixed" in own


# ------------------------------------------------------------------------------ the command line
def test_cli_scenario_budget_reaches_the_runs():
    args, code = parse_args(["reproduce", "fig12", "--scenario-budget", "2v3=300_000", "6v9=3000000"])
    assert code is None and args.scenario_budget == ("2v3=300_000", "6v9=3000000")
    spec = args.experiment_spec()
    assert dict(spec.scenario_budgets) == {"2v3": 300_000, "6v9": 3_000_000}
    assert budgets_of_runs(spec) == {
        "2v3": {(300_000, 12_000)},
        "4v6": {(1_000_000, 40_000)},
        "6v9": {(3_000_000, 120_000)},
    }
    # the default scales fig12 from --budget; --no-scale-budgets gives every scenario --budget
    scaled = cli.Reproduce("fig12", paper=True).experiment_spec()
    assert scaled == experiment("fig12", scale="paper")
    args, code = parse_args(["reproduce", "fig12", "--budget", "200000", "--no-scale-budgets"])
    assert code is None and {(r.budget, r.eval_every) for r in args.experiment_spec().runs()} == {(200_000, 8_000)}
    assert cli.Reproduce("fig12", budget=200_000).experiment_spec().budget_of("6v9") == (300_000, 12_000)


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (
            ["fig12", "--scenario-budget", "9v9=5"],
            "--scenario-budget '9v9=5': '9v9' is not a scenario of these runs; they hold 2v3, 4v6, 6v9",
        ),
        (["table3", "--scenario-budget", "2v3=5"], "'2v3' is not a scenario of these runs; they hold 4v6"),
        (
            ["fig12", "--scenario-budget", "2v3=2.5e6"],
            "--scenario-budget '2v3=2.5e6': the budget must be an int number "
            "of agent-steps in [1, inf) (e.g. 2v3=2500000), got '2.5e6'",
        ),
        (["fig12", "--scenario-budget", "2v3"], "--scenario-budget takes SCENARIO=AGENT_STEPS pairs"),
        (["fig12", "--scenario-budget", "2v3=0"], "--scenario-budget 2v3 must be an int in [1, inf), got 0"),
        (["fig12", "--scenario-budget", "2v3=5", "2v3=6"], "--scenario-budget gives '2v3' twice"),
    ],
)
def test_cli_bad_scenario_budget_is_a_usage_error(argv, expected, capsys, tmp_path):
    where = ["--out-dir", str(tmp_path / "out"), "--report-dir", str(tmp_path / "report"), "--report-only"]
    assert main(["reproduce", *argv, *where]) == 2
    text = " ".join(capsys.readouterr().err.split())
    assert expected in text, text
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------ fig12's x axis: environment steps
def scale_rows() -> list[dict]:
    """Two runs' curves at fig12's scaled budgets: 2v3 for 300 agent-steps, 6v9 for 900 (100 env steps each)."""
    rows = []
    for scenario, n_uavs, budget in (("2v3", 2, 300), ("6v9", 6, 900)):
        for t in (0, budget // 3, 2 * budget // 3, budget):
            rows.append(
                {"run_id": f"mprs-{scenario}-s0-x", "method": "mprs", "kind": "learned", "scenario": scenario,
                 "seed": 0, "budget": budget, "cooperative": None, "n_uavs": n_uavs, "timesteps": t,
                 "detection_rate": 0.5, "global_return": 1.0, "return_std": 0.1, "final": False}
            )  # fmt: skip
    return rows


def test_on_x_axis_divides_agent_steps_by_the_uavs_and_leaves_the_rows_alone():
    rows = scale_rows()
    env = on_x_axis(rows, "env-steps")
    assert {r["scenario"]: r["timesteps"] for r in env if r["timesteps"] == max(e["timesteps"] for e in env)} == {
        "2v3": 150.0,
        "6v9": 150.0,
    }
    assert [r["timesteps"] for r in env if r["scenario"] == "6v9"] == [0.0, 50.0, 100.0, 150.0]
    assert [r["timesteps"] for r in on_x_axis(rows)] == [r["timesteps"] for r in rows]
    assert rows == scale_rows()  # not changed in place


@pytest.mark.parametrize(
    ("rows", "x_axis", "message"),
    [
        (scale_rows(), "env_steps", "x_axis must be one of ('agent-steps', 'env-steps'), got 'env_steps'"),
        ([{"run_id": "old", "timesteps": 10}], "env-steps", "needs each row's n_uavs (>= 1); rows of ['old']"),
        ([{"run_id": "zero", "timesteps": 10, "n_uavs": 0}], "env-steps", "rows of ['zero'] lack it"),
    ],
)
def test_on_x_axis_bad_input(rows, x_axis, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        on_x_axis(rows, x_axis)


def test_fig12_curves_are_drawn_against_environment_steps(monkeypatch, tmp_path):
    drawn: dict[str, list[float]] = {}
    real = figures._plot_group

    def spy(ax, rows, metric, label, *args, **kwargs):
        if metric == "detection_rate":
            drawn[label] = [r["timesteps"] for r in rows]
        return real(ax, rows, metric, label, *args, **kwargs)

    monkeypatch.setattr(figures, "_plot_group", spy)
    spec = experiment("fig12", budget=600, eval_every=200, seeds=(0,), scenarios=("2v3", "6v9"))
    assert {s: spec.budget_of(s)[0] for s in spec.scenarios} == {"2v3": 300, "6v9": 900}
    ctx = builders.Context(spec, scale_rows(), tmp_path, tmp_path)
    section = builders.fig12(ctx)
    assert drawn == {"2v3": [0.0, 50.0, 100.0, 150.0], "6v9": [0.0, 50.0, 100.0, 150.0]}
    caption, file = section.figures[0]
    assert "against environment steps" in caption and "scaled by the number of UAVs" in caption
    assert (tmp_path / file).stat().st_size > 10_000
    unscaled = builders.fig12(
        builders.Context(experiment("fig12", scenario_budgets={}), scale_rows(), tmp_path, tmp_path)
    )
    assert "the budgets are equal in agent-steps" in unscaled.figures[0][0]


def pair_rows() -> list[dict]:
    """MPRS-MAPPO and MAPPO at 2v3, two seeds each; final detection 0.60/0.64 vs 0.50/0.52, return 10 x detection."""
    rows = []
    for method, finals in (("mprs", (0.60, 0.64)), ("none", (0.50, 0.52))):
        for seed, final in enumerate(finals):
            for t, det in ((0, 0.1), (150, 0.4), (300, final)):
                rows.append(
                    {"run_id": f"{method}-2v3-s{seed}-x", "method": method, "kind": "learned", "scenario": "2v3",
                     "seed": seed, "budget": 300, "cooperative": None, "n_uavs": 2, "timesteps": t,
                     "detection_rate": det, "global_return": 10 * det, "return_std": 0.1, "episode_length": 200.0,
                     "final": False}
                )  # fmt: skip
    return rows


def test_fig12_with_mappo_compares_the_two_at_each_scale_and_keeps_mprs_curves(monkeypatch, tmp_path):
    drawn: dict[str, list[str]] = {}
    real = figures._plot_group

    def spy(ax, rows, metric, label, *args, **kwargs):
        if metric == "detection_rate":
            drawn[label] = sorted({r["method"] for r in rows})
        return real(ax, rows, metric, label, *args, **kwargs)

    monkeypatch.setattr(figures, "_plot_group", spy)
    spec = experiment("fig12", methods=("mprs", "none"), budget=600, eval_every=150, seeds=(0, 1), scenarios=("2v3",))
    section = builders.fig12(builders.Context(spec, pair_rows(), tmp_path, tmp_path))
    text = "\n".join(section.lines).splitlines()
    table = [line.split(" | ") for line in text if line.startswith("| 2v3 |")]
    assert [row[1] for row in table] == ["MPRS-MAPPO", "MAPPO"]
    # detection 62.0 vs 51.0: +11.0 pp; return 6.2 vs 5.1: +21.57%; MAPPO's own row has no difference
    assert table[0][-4] == "+11.0" and table[0][-2] == "+21.57"
    assert table[1][-4:] == ["—", "—", "—", "— |"]
    p = stats.welch_p([0.60, 0.64], [0.50, 0.52])
    assert table[0][-3] == f"{p:.2f}" and table[0][-1] == f"{p:.2f} |"  # return is 10 x detection: the same test
    assert (
        "## Convergence speed (2v3)" in text
        and "## rliable: interquartile mean and probability of improvement (2v3)" in text
    )
    assert drawn == {"2v3": ["mprs"]}  # the paper's Fig. 12: MPRS-MAPPO's curves only
    # MPRS-MAPPO alone: no method column, no comparison
    alone = builders.fig12(
        builders.Context(experiment("fig12", seeds=(0, 1), scenarios=("2v3",)), pair_rows(), tmp_path, tmp_path)
    )
    header = alone.lines[2].splitlines()[0]
    assert header.startswith("| Scale | Global return |") and "ΔDetection" not in header
    assert "## Convergence speed (2v3)" not in alone.lines


def test_fig12_prints_the_statistics_notes_once_after_the_last_scale(tmp_path):
    rows = pair_rows()
    rows += [{**r, "scenario": "6v9", "n_uavs": 6, "run_id": r["run_id"].replace("2v3", "6v9")} for r in pair_rows()]
    spec = experiment(
        "fig12", methods=("mprs", "none"), budget=600, eval_every=150, seeds=(0, 1), scenarios=("2v3", "6v9")
    )
    text = "\n".join(builders.fig12(builders.Context(spec, rows, tmp_path, tmp_path)).lines)
    # each scale keeps its own level (90% of MAPPO's 51.0%), the definitions come once, below the last scale
    assert (
        text.count("Level: 90% of MAPPO's final detection rate (the mean of its 2 seeds' final evaluations, 51.0%).")
        == 2
    )
    assert text.count("Agent-steps to reach it: per run") == 1
    assert text.index("## rliable: interquartile mean and probability of improvement (6v9)") < text.index(
        "Agent-steps to reach it: per run"
    )
    if builders.rliable_unavailable() is None:
        assert text.count("`rliable.metrics.probability_of_improvement`") == 1
        assert "(one task: each scale on its own)" in text
    # Table 3's builder, one scenario: the definitions stay under its tables
    one = builders.training_statistics(rows[:12], ["mprs", "none"], "2v3")
    assert any(line.startswith("Level: 90%") and "Agent-steps to reach it" in line for line in one)


# ------------------------------------------------------------------------------ cost and figure axes
def test_compute_line_gives_a_mean_per_method_and_scenario_when_the_scales_differ(tmp_path):
    import json

    from sb3_mprs.experiments.report.header import compute_line
    from sb3_mprs.experiments.runner import MARKER, run_dir

    def line(spec: ExperimentSpec, minutes: dict[str, float]) -> str:
        runs = {r.run_id: r for r in spec.runs()}
        for run in runs.values():
            folder = run_dir(tmp_path, run)
            folder.mkdir(parents=True, exist_ok=True)
            (folder / MARKER).write_text(json.dumps({"seconds": 60 * minutes[run.scenario]}))
        return compute_line(tmp_path, runs, set())

    scales = line(small(), {"2v3": 6.0, "4v6": 10.0, "6v9": 18.0})
    assert "- compute: 3 finished runs took 34.0 min of run time" in scales
    assert scales.endswith("mean minutes per run: MAPPO 2v3 6.0, MAPPO 4v6 10.0, MAPPO 6v9 18.0")
    one = line(small(scenarios=("4v6",)), {"4v6": 10.0})
    assert one.endswith("mean minutes per run: MAPPO 10.0")


def test_curve_figures_label_the_steps_without_an_offset_text(monkeypatch, tmp_path):
    from matplotlib.ticker import EngFormatter

    figs = []
    real = figures.save_png
    monkeypatch.setattr(figures, "save_png", lambda fig, path: (figs.append(fig), real(fig, path))[1])
    rows = [{**r, "timesteps": r["timesteps"] * 10_000} for r in pair_rows()]  # 0 ... 3M agent-steps
    figures.plot_curves(rows, tmp_path / "curves.png")
    (fig,) = figs
    for ax in fig.axes:
        assert isinstance(ax.xaxis.get_major_formatter(), EngFormatter)
        assert ax.xaxis.get_offset_text().get_text() == ""
        labels = [t.get_text() for t in ax.get_xticklabels() if t.get_text()]
        assert "3M" in labels and not any("e" in label for label in labels)


def test_convergence_level_line_prints_the_same_mean_as_the_table_at_a_rounding_tie(tmp_path):
    # Fig. 12's 2v3 MAPPO finals as results.csv stores them (318, 314, ... of 600 targets): the mean is 54.05%,
    # where Python's left-to-right sum (0.5405) and numpy's (0.5405000000000001) round to different last digits
    finals = [0.53, 0.5233333333333333, 0.5816666666666667, 0.55, 0.5633333333333334]
    finals += [0.5249999999999999, 0.53, 0.5316666666666667, 0.5233333333333333, 0.5466666666666667]
    assert f"{100 * sum(finals) / len(finals):.1f}" != f"{100 * np.mean(finals):.1f}"  # the tie this test is about
    base = [r for r in pair_rows() if r["run_id"] == "none-2v3-s0-x"]  # at 0, 150 and 300 agent-steps
    rows = [
        {**r, "seed": seed, "run_id": f"none-2v3-s{seed}-x", "detection_rate": final if r["timesteps"] == 300 else 0.1}
        for seed, final in enumerate(finals)
        for r in base
    ]
    text = "\n".join(builders.training_statistics(rows, ["none"], "2v3"))
    cell = stats.seed_stats(finals)[0]
    assert f"the mean of its 10 seeds' final evaluations, {100 * cell:.1f}%)" in text


@pytest.mark.parametrize("option", ["--benchmarl-algo", "--env", "--benchmarl"])
def test_cli_key_value_option_given_twice_is_a_usage_error(option, capsys, tmp_path):
    # tyro keeps only the last --benchmarl-algo: masac.alpha_init=0.05 was silently dropped from a MASAC run
    values = {"--benchmarl-algo": ("masac.alpha_init=0.05", "masac.coupled_discrete_values=false")}
    first, second = values.get(option, ("seed_range=1", "grid_size=8"))
    argv = ["reproduce", "table3", "--methods", "masac", option, first, option, second]
    assert main([*argv, "--out-dir", str(tmp_path / "out"), "--report-only"]) == 2
    text = " ".join(capsys.readouterr().err.split())
    assert f"{option} is given 2 times, and only the last would count" in text, text
    assert "(see sb3-mprs reproduce --help)" in text
    assert not (tmp_path / "out").exists()
