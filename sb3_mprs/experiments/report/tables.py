"""Markdown tables of the report: ours (mean [95% CI over seeds]) beside the paper's numbers.

A cell is :func:`cell`: the mean over seeds of each run's final evaluation with its bootstrap CI; a
method whose value is the same for every seed (a deterministic heuristic) shows the CI over its
evaluation episodes instead, marked ``†``.  Two tables summarise the trained methods further:
:func:`convergence_table` (how fast they learn) and :func:`rliable_table` (rliable's interquartile mean and
probability of improvement; one line instead when rliable is not installed).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sb3_mprs.experiments import methods as registry
from sb3_mprs.experiments.methods import display_name
from sb3_mprs.experiments.report.paper import PAPER
from sb3_mprs.experiments.report.stats import (
    BOOTSTRAP_SEED,
    RESAMPLES,
    convergence,
    curve_rows,
    final_rows,
    group,
    improvement_probability,
    iqm_stats,
    rliable_unavailable,
    seed_stats,
    welch_p,
)
from sb3_mprs.shaping.potentials import FIELDS


def cell(finals: Sequence[Mapping[str, Any]], metric: str, scale: float = 1.0, digits: int = 1) -> str:
    """Mean [95% CI over seeds] of ``metric`` over the final rows ``finals``, times ``scale``; ``—`` if none."""
    values = [r[metric] for r in finals if r.get(metric) is not None]
    if not values:
        return "—"
    mean, low, high, n = seed_stats(values)
    mark = ""
    if n > 0 and np.ptp(values) == 0.0 and all(r.get(f"{metric}_ci_low") is not None for r in finals):
        low, high, mark = finals[0][f"{metric}_ci_low"], finals[0][f"{metric}_ci_high"], "†"
    if n == 1 and not mark:
        return f"{mean * scale:.{digits}f}"
    return f"{mean * scale:.{digits}f} [{low * scale:.{digits}f}, {high * scale:.{digits}f}]{mark}"


def format_stats(stats: tuple[float, float, float, int], scale: float = 1.0, digits: int = 1) -> str:
    """``mean [low, high]`` of :func:`~sb3_mprs.experiments.report.stats.seed_stats` output, times ``scale``."""
    mean, low, high, n = stats
    if n == 0:
        return "—"
    if n == 1:
        return f"{mean * scale:.{digits}f}"
    return f"{mean * scale:.{digits}f} [{low * scale:.{digits}f}, {high * scale:.{digits}f}]"


def paper_cell(value: Any, digits: int = 2) -> str:
    """A paper number, or ``—`` where the paper gives none."""
    return "—" if value is None else f"{value:.{digits}f}"


def md_table(header: Sequence[str], body: Sequence[Sequence[str]]) -> str:
    """A GitHub-flavoured markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines)


def method_table(rows: Sequence[Mapping[str, Any]], methods: Sequence[str], scenario: str = "4v6") -> str:
    """Table 3: global return, detection rate (%), return std, episode std, episode length; the paper's beside."""
    finals = group([r for r in final_rows(rows) if r["scenario"] == scenario], lambda r: r["method"])
    paper = PAPER["table3"]
    body = []
    for method in methods:
        f = finals.get(method, [])
        p = paper.get(method, {})
        body.append(
            [
                display_name(method),
                cell(f, "global_return"),
                paper_cell(p.get("global_return")),
                cell(f, "detection_rate", 100.0),
                paper_cell(p.get("detection_rate")),
                cell(f, "return_std"),
                paper_cell(p.get("return_std")),
                cell(f, "return_episode_std"),
                cell(f, "episode_length"),
                str(len(f)),
            ]
        )
    header = [
        "Method",
        "Global return",
        "paper",
        "Detection rate (%)",
        "paper",
        "Return std",
        "paper",
        "Episode std",
        "Episode length",
        "seeds",
    ]
    return md_table(header, body)


def ablation_table(
    rows: Sequence[Mapping[str, Any]], methods: Sequence[str], scenario: str = "4v6", baseline: str = "none"
) -> str:
    """Table 5: global return, its change vs the baseline, return std and its change; the paper's beside.

    The ``p`` column (Welch's test of the per-seed final returns against the baseline) is left empty (``—``)
    for a method that is not trained (greedy, the oracle): its seeds fly the same fixed policy on the same
    evaluation episodes, so they are one sample, not a spread over seeds to test.
    """
    finals = group([r for r in final_rows(rows) if r["scenario"] == scenario], lambda r: r["method"])
    paper = PAPER["table5"]

    def mean_of(method: str, metric: str) -> float | None:
        values = [r[metric] for r in finals.get(method, []) if r.get(metric) is not None]
        return float(np.mean(values)) if values else None

    base_return, base_std = mean_of(baseline, "global_return"), mean_of(baseline, "return_std")
    body = []
    for method in methods:
        f = finals.get(method, [])
        p = paper.get(method, {})
        ret, std = mean_of(method, "global_return"), mean_of(method, "return_std")
        d_ret = "—" if method == baseline or ret is None or not base_return else f"{100 * (ret / base_return - 1):+.2f}"
        d_std = "—" if method == baseline or std is None or not base_std else f"{100 * (std / base_std - 1):+.2f}"
        p_value = (
            None
            if method == baseline or not registry.get(method).kind.trained
            else welch_p(
                [r["global_return"] for r in f if r.get("global_return") is not None],
                [r["global_return"] for r in finals.get(baseline, []) if r.get("global_return") is not None],
            )
        )
        body.append(
            [
                display_name(method, "table5"),
                cell(f, "global_return"),
                paper_cell(p.get("global_return")),
                d_ret,
                paper_cell(p.get("delta_return")),
                "—" if p_value is None else f"{p_value:.2f}",
                cell(f, "return_std"),
                paper_cell(p.get("return_std")),
                d_std,
                paper_cell(p.get("delta_return_std")),
                cell(f, "detection_rate", 100.0),
                str(len(f)),
            ]
        )
    header = [
        "Method",
        "Global return",
        "paper",
        "ΔReturn (%)",
        "paper",
        "p",
        "Return std",
        "paper",
        "ΔReturn std (%)",
        "paper",
        "Detection rate (%)",
        "seeds",
    ]
    return md_table(header, body)


def cooperation_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Table 6: cooperative vs random UAVs; global return, detection rate (%), episode length; the paper's beside."""
    finals = [r for r in final_rows(rows) if r.get("cooperative") is not None]
    groups = group(finals, lambda r: (r["n_uavs"], r["cooperative"]))
    body = []
    for i, (n_uavs, k) in enumerate(sorted(groups, key=lambda g: (g[0], -g[1]))):
        f = groups[(n_uavs, k)]
        p = PAPER["table6"].get(k, {}) if n_uavs == 4 else {}
        body.append(
            [
                str(i + 1),
                str(k),
                str(n_uavs - k),
                cell(f, "global_return"),
                paper_cell(p.get("global_return")),
                cell(f, "detection_rate", 100.0),
                paper_cell(p.get("detection_rate")),
                cell(f, "episode_length"),
                paper_cell(p.get("episode_length"), 0),
                str(len(f)),
            ]
        )
    header = [
        "Scenario",
        "Cooperative UAVs",
        "Random UAVs",
        "Global return",
        "paper",
        "Detection rate (%)",
        "paper",
        "Episode length",
        "paper",
        "seeds",
    ]
    return md_table(header, body)


def scale_table(rows: Sequence[Mapping[str, Any]], methods: Sequence[str] = ("mprs",), baseline: str = "none") -> str:
    """Fig. 12 in numbers: the final point per scale and method (the paper gives only MPRS-MAPPO's curves).

    With ``baseline`` among several ``methods``, each other method's row also gives its difference from the
    baseline at the same scale (detection in percentage points, return in %) and Welch's p of the per-seed
    final values (``—`` where a side has fewer than two seeds).

    :param rows: the report's rows
    :param methods: the methods, in table order; a method without final rows is left out
    :param baseline: the reference method (MAPPO, ``"none"``)
    :return: a markdown table
    """
    finals = group([r for r in final_rows(rows) if r["method"] in methods], lambda r: (r["scenario"], r["method"]))
    scales = sorted({s for s, _ in finals}, key=lambda s: next(f[0]["n_uavs"] for k, f in finals.items() if k[0] == s))
    several = len({m for _, m in finals}) > 1
    compare = several and baseline in {m for _, m in finals}
    header = ["Scale"] + (["Method"] if several else [])
    header += ["Global return", "Detection rate (%)", "Episode length", "Return std", "seeds"]
    if compare:
        base = display_name(baseline)
        header += [f"ΔDetection vs {base} (pp)", "p", f"ΔReturn vs {base} (%)", "p"]
    body = []
    for scenario in scales:
        ref = finals.get((scenario, baseline), [])
        for method in methods:
            f = finals.get((scenario, method))
            if not f:
                continue
            line = [scenario] + ([display_name(method)] if several else [])
            line += [
                cell(f, "global_return"),
                cell(f, "detection_rate", 100.0),
                cell(f, "episode_length"),
                cell(f, "return_std"),
                str(len(f)),
            ]
            if compare:
                line += _versus(f, ref) if method != baseline and ref else ["—"] * 4
            body.append(line)
    return md_table(header, body)


def _versus(finals: Sequence[Mapping[str, Any]], ref: Sequence[Mapping[str, Any]]) -> list[str]:
    """Δ detection (pp), its Welch p, Δ return (%), its Welch p: ``finals`` against ``ref``.

    The return's difference is relative to the reference's mean return, ``—`` when that mean is 0.
    """
    x_det, y_det = [float(r["detection_rate"]) for r in finals], [float(r["detection_rate"]) for r in ref]
    x_ret, y_ret = [float(r["global_return"]) for r in finals], [float(r["global_return"]) for r in ref]
    p_det, p_ret = welch_p(x_det, y_det), welch_p(x_ret, y_ret)
    base = float(np.mean(y_ret))
    return [
        f"{100.0 * (np.mean(x_det) - np.mean(y_det)):+.1f}",
        "—" if p_det is None else f"{p_det:.2f}",
        "—" if base == 0.0 else f"{100.0 * (np.mean(x_ret) / base - 1):+.2f}",
        "—" if p_ret is None else f"{p_ret:.2f}",
    ]


def weights_table(rows: Sequence[Mapping[str, Any]], method: str = "mprs") -> str:
    """Fig. 10 in numbers: final and extreme fusion weights (%) over seeds, the paper's beside."""
    runs = group([r for r in rows if r["method"] == method and r.get("weight_edge") is not None], lambda r: r["run_id"])
    body = []
    for f in FIELDS:
        finals, extremes = [], []
        for run_rows in runs.values():
            curve = [r[f"weight_{f}"] for r in sorted(curve_rows(run_rows), key=lambda r: r["timesteps"])]
            finals.append(curve[-1])
            extremes.append(max(curve) if f == "pmax" else min(curve))
        body.append(
            [
                f,
                format_stats(seed_stats(finals), 100.0, 2),
                paper_cell(PAPER["fig10"]["final"][f]),
                ("max " if f == "pmax" else "min ") + format_stats(seed_stats(extremes), 100.0, 2),
                paper_cell(PAPER["fig10"]["extreme"][f]),
            ]
        )
    return md_table(["Field", "Final weight (%)", "paper", "Extreme after warm-up (%)", "paper"], body)


def trained_methods(rows: Sequence[Mapping[str, Any]], methods: Sequence[str]) -> list[str]:
    """The methods of ``methods`` that are trained (learned or BenchMARL) and have training rows in ``rows``."""
    present = {r["method"] for r in rows if r.get("cooperative") is None}
    return [m for m in methods if m in present and registry.get(m).kind.trained]


def format_steps(steps: float) -> str:
    """Agent-steps in short: ``"41k"``, ``"1.20M"``; ``inf`` is ``"not reached"``."""
    if not np.isfinite(steps):
        return "not reached"
    if steps >= 1e6:
        return f"{steps / 1e6:.2f}M"
    if steps >= 1e3:
        return f"{steps / 1e3:.0f}k"
    return f"{steps:.0f}"


def convergence_table(
    rows: Sequence[Mapping[str, Any]],
    methods: Sequence[str],
    scenario: str = "4v6",
    reference: str = "none",
    fraction: float = 0.9,
    table: str = "",
) -> str:
    """Convergence speed of the trained methods: seeds that reach ``fraction`` of the reference's final detection
    rate, the agent-steps to get there (median [95% CI] over seeds), the detection rate's normalised AUC and its
    slope over the end of training (:data:`~sb3_mprs.experiments.report.stats.LATE_FRACTION` of it; percentage
    points per 1M agent-steps: still rising at the end?).

    See :func:`~sb3_mprs.experiments.report.stats.convergence`.  A run that never reaches the level counts as
    "not reached" (later than any run that did), so a median over seeds of which half or more never got there is
    "not reached" too.

    :param rows: the rows of the report
    :param methods: the methods in table order (those not trained are left out)
    :param scenario: the scenario of the rows to use
    :param reference: the method whose final detection rate sets the level (MAPPO)
    :param fraction: share of the reference's final detection rate to reach
    :param table: display-name context (``"table5"``)
    :return: the markdown table
    """
    sub = [r for r in rows if r["scenario"] == scenario and r.get("cooperative") is None]
    stats = convergence(sub, trained_methods(sub, methods), reference, fraction)
    body = []
    for method, c in stats.items():
        if c.steps_stats is None:
            reached, steps = "—", "—"
        else:
            median, low, high, n = c.steps_stats
            reached = f"{c.reached}/{n}"
            single = n == 1 or not np.isfinite([median, low, high]).any()  # one seed, or no seed ever reaches it
            steps = (
                format_steps(median)
                if single
                else f"{format_steps(median)} [{format_steps(low)}, {format_steps(high)}]"
            )
        slope = "—" if c.slope_stats is None else format_stats(c.slope_stats, 100.0 * 1e6)
        body.append(
            [display_name(method, table), reached, steps, format_stats(c.auc_stats, 100.0), slope, str(len(c.aucs))]
        )
    threshold = next((c.threshold for c in stats.values()), None)
    header = [
        "Method",
        "Seeds reaching the level" if threshold is None else f"Seeds reaching {100 * threshold:.1f}%",
        "Agent-steps to reach it",
        "Detection AUC (%)",
        "Late slope (pp per 1M agent-steps)",
        "seeds",
    ]
    return md_table(header, body)


def rliable_table(
    rows: Sequence[Mapping[str, Any]],
    methods: Sequence[str],
    scenario: str = "4v6",
    baseline: str = "none",
    table: str = "",
    seed: int = BOOTSTRAP_SEED,
    reps: int = RESAMPLES,
) -> str:
    """rliable's statistics of the trained methods' final evaluations: IQM [95% stratified bootstrap CI] of the
    detection rate (%) and the global return, and each shaped variant's probability of improvement over the
    baseline on both.

    The probability is given for the learned methods (shaping presets) other than ``baseline``; a method of
    another kind (BenchMARL) shows ``—`` there.  Without rliable the table is one line, the reason
    (:func:`~sb3_mprs.experiments.report.stats.rliable_unavailable`).

    :param rows: the rows of the report
    :param methods: the methods in table order (those not trained are left out)
    :param scenario: the scenario of the rows to use
    :param baseline: the method the shaped variants are compared with (MAPPO)
    :param table: display-name context (``"table5"``)
    :param seed: seed of the bootstraps
    :param reps: bootstrap resamples
    :return: the markdown table, or the line saying why there is none
    """
    missing = rliable_unavailable()
    if missing is not None:
        return f"{missing}: no interquartile means or probabilities of improvement in this report."
    sub = [r for r in final_rows(rows) if r["scenario"] == scenario and r.get("cooperative") is None]
    finals = group(sub, lambda r: r["method"])
    metrics = (("detection_rate", 100.0), ("global_return", 1.0))

    def values(method: str, metric: str) -> list[float]:
        return [r[metric] for r in finals.get(method, []) if r.get(metric) is not None]

    body = []
    for method in trained_methods(sub, methods):
        cells = [display_name(method, table)]
        for metric, scale in metrics:
            x = values(method, metric)
            cells.append(format_stats(iqm_stats(x, seed=seed, reps=reps), scale) if x else "—")
        for metric, _ in metrics:
            x, y = values(method, metric), values(baseline, metric)
            if method == baseline or registry.get(method).kind is not registry.LEARNED or not x or not y:
                cells.append("—")
            else:
                p, low, high = improvement_probability(x, y, seed=seed, reps=reps)
                cells.append(f"{p:.2f} [{low:.2f}, {high:.2f}]")
        cells.append(str(len(finals.get(method, []))))
        body.append(cells)
    base = display_name(baseline, table)
    header = [
        "Method",
        "IQM detection rate (%)",
        "IQM global return",
        f"P(detection > {base})",
        f"P(return > {base})",
        "seeds",
    ]
    return md_table(header, body)
