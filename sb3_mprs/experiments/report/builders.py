"""One builder per experiment: the sections and figures of its report, by name in :data:`BUILDERS`.

A builder takes a :class:`Context` (the spec, its rows and the folders) and returns a
:class:`Section`: markdown lines and the figures it wrote.  :func:`~sb3_mprs.experiments.report.write_report`
puts the header above it.  Each ready experiment names its builder in the catalogue (the ``report`` of its
:class:`~sb3_mprs.experiments.spec.catalogue.ReadyExperiment`, read by :func:`builder_for`); an experiment that
is not a ready one (a custom :class:`~sb3_mprs.experiments.spec.grid.ExperimentSpec`) gets :func:`comparison`,
Table 3's layout.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_mprs.experiments import methods as methods_registry
from sb3_mprs.experiments.methods import CEILINGS, display_name
from sb3_mprs.experiments.report.figures import plot_curves, plot_fusion_weights, plot_trajectories
from sb3_mprs.experiments.report.paper import PAPER
from sb3_mprs.experiments.report.stats import (
    BOOTSTRAP_SEED,
    LATE_FRACTION,
    RESAMPLES,
    final_rows,
    rliable_unavailable,
)
from sb3_mprs.experiments.report.tables import (
    ablation_table,
    convergence_table,
    cooperation_table,
    method_table,
    rliable_table,
    scale_table,
    trained_methods,
    weights_table,
)
from sb3_mprs.experiments.spec.catalogue import EXPERIMENTS
from sb3_mprs.experiments.spec.grid import ExperimentSpec


@dataclass(frozen=True)
class Context:
    """What a builder reads.

    :param spec: the experiment
    :param rows: the rows of its finished runs (not empty)
    :param out_dir: its output folder (the runs)
    :param report_dir: where the figures go
    :param trajectories: draw the Fig. 14 trajectory panel (Table 3)
    """

    spec: ExperimentSpec
    rows: list[dict[str, Any]]
    out_dir: Path
    report_dir: Path
    trajectories: bool = True

    def figure(self, suffix: str) -> tuple[Path, str]:
        """The path of the figure ``<name>_<suffix>.png`` and its file name (for the markdown link)."""
        file = f"{self.spec.name}_{suffix}.png"
        return self.report_dir / file, file


@dataclass
class Section:
    """What a builder returns: markdown lines, and ``(caption, file)`` of each figure it wrote."""

    lines: list[str] = field(default_factory=list)
    figures: list[tuple[str, str]] = field(default_factory=list)


Builder = Callable[[Context], Section]


def _curves(
    ctx: Context, rows: list[dict[str, Any]], suffix: str, label: str, caption: str, **kwargs: Any
) -> tuple[str, str]:
    """Draw ``plot_curves`` into ``<name>_<suffix>.png``; return its ``(caption, file)``."""
    path, file = ctx.figure(suffix)
    plot_curves(rows, path, window=ctx.spec.std_window, title=label, **kwargs)
    return caption, file


def ceiling_note(methods: Sequence[str], table: str = "") -> list[str]:
    """The lines under a comparison table naming its ceiling rows (:data:`~sb3_mprs.experiments.methods.CEILINGS`)."""
    ceilings = [m for m in methods if m in CEILINGS]
    if not ceilings:
        return []
    names = ", ".join(display_name(m, table) for m in ceilings)
    return [
        f"{names}: sees the true target positions, which no searcher observes (privileged; it flies the greedy "
        "planner's claims and kinematics on the truth instead of the beliefs). Its row is a ceiling that no "
        "searcher can reach, not a competitor: the gap to it is how far a method is from the best possible.",
        "",
    ]


CONVERGENCE_FRACTION = 0.9
"""The convergence-speed level: this share of MAPPO's final detection rate (the paper's claim is about speed)."""


def training_statistics(
    rows: list[dict[str, Any]],
    methods: Sequence[str],
    scenario: str,
    table: str = "",
    baseline: str = "none",
    notes: bool = True,
) -> list[str]:
    """The convergence-speed table and rliable's statistics of the trained methods (none if the rows have none).

    :param rows: the rows of one scenario
    :param methods: the report's methods, in table order
    :param scenario: that scenario
    :param table: display-name context (``"table5"``)
    :param baseline: the reference method (MAPPO, ``"none"``)
    :param notes: follow each table with its definitions (:func:`statistics_notes`); a report with several
        scenarios sets it ``False`` and prints them once after the last one
    :return: markdown lines
    """
    trained = trained_methods(rows, methods)
    if not trained:
        return []
    base = display_name(baseline, table)
    ref = [
        r["detection_rate"] for r in final_rows(rows) if r["method"] == baseline and r.get("detection_rate") is not None
    ]
    if ref:
        level = (
            f"Level: {CONVERGENCE_FRACTION:.0%} of {base}'s final detection rate (the mean of its {len(ref)} "
            f"seeds' final evaluations, {100 * float(np.mean(ref)):.1f}%)."  # np.mean: the table's cell, to the digit
        )
    else:
        level = f"No {base} runs in this report, so no level to reach: the AUC only."
    convergence_note, rliable_note = statistics_notes(base) if notes else ("", "")
    lines = [
        f"## Convergence speed ({scenario})",
        "",
        convergence_table(rows, trained, scenario, baseline, CONVERGENCE_FRACTION, table),
        "",
        f"{level} {convergence_note}".rstrip(),
        "",
        f"## rliable: interquartile mean and probability of improvement ({scenario})",
        "",
        rliable_table(rows, trained, scenario, baseline, table),
        "",
    ]
    if rliable_note:
        lines += [rliable_note, ""]
    return lines


def statistics_notes(base: str = "MAPPO", task: str = "this scenario") -> tuple[str, str]:
    """The definitions under :func:`training_statistics`' tables: convergence speed, and rliable's figures.

    :param base: the reference method's display name
    :param task: what rliable's one task is (the report's scenario, or each scale of Fig. 12)
    :return: the convergence-speed note, and the rliable note (empty when ``rliable`` is not installed)
    """
    convergence = (
        "Agent-steps to reach it: per run, the first evaluation point whose detection rate is at or "
        "above the level; a run that never gets there is counted as not reached (later than the budget), so "
        'the median is "not reached" when half the seeds or more never reach it; median over seeds [95% '
        f"percentile bootstrap CI of the median, {RESAMPLES} resamples, seed {BOOTSTRAP_SEED}]. Detection AUC: "
        "the area under the run's detection-rate curve (trapezoid rule over its evaluation points) divided by "
        "their span, i.e. its mean detection rate over training; mean over seeds [95% bootstrap CI]. Late slope: "
        f"the least-squares slope of the run's detection-rate curve over the last {LATE_FRACTION:.0%} of its "
        "training (its evaluation points there, at least the last two), in percentage points (pp) per 1M "
        "agent-steps; mean over seeds [95% "
        "bootstrap CI]: a CI above 0 says the runs were still improving when the budget ended."
    )
    if rliable_unavailable() is not None:
        return convergence, ""
    rliable = (
        f"Agarwal et al. (2021), package `rliable`, on each run's final evaluation (one task: {task}). "
        "IQM: `rliable.metrics.aggregate_iqm`, the mean after dropping the lowest and the highest quarter of "
        "the seeds, rounded down (`scipy.stats.trim_mean(x, 0.25)`: 3 seeds drop none, 5 seeds 1 at each end, "
        "10 seeds 2); [95% stratified bootstrap CI, `rliable.library.get_interval_estimates`, percentile, "
        f"{RESAMPLES} resamples, numpy seed {BOOTSTRAP_SEED}]. "
        f"P(X > {base}): `rliable.metrics.probability_of_improvement`, the chance that a random seed of X "
        f"beats a random seed of {base} (ties count half; 0.5 = no difference), for each shaped variant; "
        "its CI resamples both methods' seeds independently. An improvement is statistically meaningful when "
        "the CI's lower end is above 0.5."
    )
    return convergence, rliable


def comparison(ctx: Context, table: str = "", figure: str = "Fig. 13") -> Section:
    """Table 3's layout: the methods side by side per scenario, and their curves (Fig. 13)."""
    out = Section()
    for scenario in ctx.spec.scenarios:
        sub = [r for r in ctx.rows if r["scenario"] == scenario]
        out.lines += [f"## Table 3: comparison ({scenario})", "", method_table(sub, ctx.spec.methods, scenario), ""]
        out.lines += ceiling_note(ctx.spec.methods, table)
        out.lines += training_statistics(sub, ctx.spec.methods, scenario, table)
        out.figures.append(
            _curves(
                ctx,
                sub,
                f"{scenario}_curves",
                f"{figure} ({scenario})",
                f"{figure}: return, detection rate and return std ({scenario})",
                table=table,
            )
        )
    return out


def table3(ctx: Context) -> Section:
    """Table 3 and Fig. 13, then Fig. 14: one replayed evaluation episode per method (seed 0's run)."""
    out = comparison(ctx, "table3")
    if not ctx.trajectories:
        return out
    path, file = ctx.figure("trajectories")
    written, notes = plot_trajectories(ctx.spec, ctx.out_dir, path)
    if written is not None:
        out.figures.append(
            (
                f"Fig. 14: one evaluation episode per method (seed {ctx.spec.seeds[0]}'s run, episode "
                f"{ctx.spec.eval_seed}, replayed from its trajectory.json)",
                file,
            )
        )
    out.lines += [f"- trajectories: {note}" for note in notes]
    if notes:
        out.lines.append("")
    return out


def table5(ctx: Context) -> Section:
    """Table 5 (the ablations against the MAPPO baseline, with Welch's p) and Fig. 15."""
    spec, out = ctx.spec, Section()
    for scenario in spec.scenarios:
        sub = [r for r in ctx.rows if r["scenario"] == scenario]
        fixed = [m for m in spec.methods if not methods_registry.get(m).kind.trained]
        n_compared = sum(1 for m in spec.methods if m != "none" and m not in fixed)
        why_not = (
            f"; none for {', '.join(display_name(m, 'table5') for m in fixed)} (a fixed policy: its seeds fly it "
            "on the same episodes, one sample)"
            if fixed
            else ""
        )
        out.lines += [
            f"## Table 5: ablations ({scenario})",
            "",
            ablation_table(sub, spec.methods, scenario),
            "",
            "p: two-sided Welch t-test of the per-seed final returns against the baseline (MAPPO), "
            f"`scipy.stats.ttest_ind(equal_var=False)`, not corrected for the "
            f"{max(n_compared, 1)} comparisons; with {len(spec.seeds)} seeds per method only "
            f"differences of about two standard errors or more reach p < 0.05{why_not}.",
            "",
        ]
        out.lines += ceiling_note(spec.methods, "table5")
        out.lines += training_statistics(sub, spec.methods, scenario, "table5")
        out.figures.append(
            _curves(
                ctx,
                sub,
                f"{scenario}_curves",
                f"Fig. 15 ({scenario})",
                f"Fig. 15: return, detection rate and return std ({scenario})",
                table="table5",
            )
        )
    return out


def table6(ctx: Context) -> Section:
    """Table 6: cooperative (trained) vs random UAVs."""
    return Section(["## Table 6: cooperation ablation", "", cooperation_table(ctx.rows), ""])


def fig10(ctx: Context) -> Section:
    """Fig. 10 (the fusion weights, in a table and a figure) and Fig. 9 (the training curves)."""
    ret, det = PAPER["fig9"]["global_return"], PAPER["fig9"]["detection_rate"]
    out = Section(
        [
            "## Fig. 10: fusion weights",
            "",
            weights_table(ctx.rows),
            "",
            f"Paper, Section 4.2 (Fig. 9): return {ret[0]} -> {ret[1]}, detection rate {det[0]}% -> {det[1]}%.",
            "",
        ]
    )
    path, file = ctx.figure("weights")
    plot_fusion_weights(ctx.rows, path, warmup_steps=warmup_steps(ctx.spec), title="MPRS-MAPPO fusion weights (4v6)")
    out.figures.append(("Fig. 10: fusion weights over training", file))
    out.figures.append(
        _curves(
            ctx,
            ctx.rows,
            "curves",
            "MPRS-MAPPO training curves (Fig. 9)",
            "Fig. 9: return and detection rate over training",
        )
    )
    return out


def fig12(ctx: Context) -> Section:
    """Fig. 12: MPRS-MAPPO at each task scale, in numbers and curves.

    With MAPPO in the spec (``--methods mprs none``), the table sets the two side by side at each scale, and
    each scale gets the convergence-speed and rliable tables of Table 3 (the shaping question asked at every
    scale); the curves stay MPRS-MAPPO's, as in the paper.
    """
    methods = ctx.spec.methods
    out = Section(["## Fig. 12: task scales (final evaluation)", "", scale_table(ctx.rows, methods), ""])
    if len(trained_methods(ctx.rows, methods)) > 1 and "none" in methods:
        for scenario in ctx.spec.scenarios:
            sub = [r for r in ctx.rows if r["scenario"] == scenario]
            out.lines += training_statistics(sub, methods, scenario, notes=False)
        convergence_note, rliable_note = statistics_notes(task="each scale on its own")
        out.lines += [
            "### How the per-scale tables above are computed",
            "",
            f"The level is each scale's own, in its table's header. {convergence_note}",
            "",
        ]
        if rliable_note:
            out.lines += [rliable_note, ""]
    curve_method = "mprs" if "mprs" in methods else methods[0]
    scaled = len({ctx.spec.budget_of(s)[0] for s in ctx.spec.scenarios}) > 1
    why = "the budgets are scaled by the number of UAVs" if scaled else "the budgets are equal in agent-steps"
    name = display_name(curve_method)
    out.figures.append(
        _curves(
            ctx,
            [r for r in ctx.rows if r["method"] == curve_method],
            "curves",
            f"{name} by task scale",
            f"Fig. 12: {name}'s return, detection rate and return std by scale, against environment steps "
            f"(agent-steps over the number of UAVs; {why})",
            group_by="scenario",
            x_axis="env-steps",
        )
    )
    return out


def warmup_steps(spec: ExperimentSpec, method: str = "mprs") -> float | None:
    """Agent-steps at the end of ``method``'s fusion warm-up in ``spec`` (``None`` if it has no such run)."""
    runs = [r for r in spec.runs() if r.method == method and r.cooperative is None]
    if not runs:
        return None
    run = runs[0]
    shaping, _ = run.shaping_config()
    n_steps = run.algo_kwargs().get("n_steps", 128)
    return float(shaping.warmup_rollouts * n_steps * run.n_envs * run.search_config().n_uavs)


BUILDERS: dict[str, Builder] = {b.__name__: b for b in (comparison, table3, table5, table6, fig10, fig12)}
"""The builders by name; a ready experiment names its own (the ``report`` of its
:class:`~sb3_mprs.experiments.spec.catalogue.ReadyExperiment`)."""


def builder_for(name: str) -> Builder:
    """The builder of experiment ``name``: the one its entry of the catalogue
    (:data:`~sb3_mprs.experiments.spec.catalogue.EXPERIMENTS`) names, or :func:`comparison` (Table 3's layout) for
    an experiment that is not a ready one (a custom :class:`~sb3_mprs.experiments.ExperimentSpec`).

    :raises ValueError: the catalogue names a builder that is not one of :data:`BUILDERS`
    """
    ready = EXPERIMENTS.get(name)
    if ready is None:
        return comparison
    if ready.report not in BUILDERS:
        raise ValueError(
            f"experiment {name!r} names the report builder {ready.report!r}, which is not one of {sorted(BUILDERS)}; "
            "fix its entry of sb3_mprs.experiments.spec.catalogue.EXPERIMENTS or add the builder to BUILDERS"
        )
    return BUILDERS[ready.report]
