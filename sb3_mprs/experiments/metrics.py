r"""Result rows of a run and the return curve's rolling standard deviation (the paper's "return std").

One row per evaluation point: the run's identity, the agent-steps trained so far, and the
evaluation summary of :func:`sb3_mprs.evaluation.evaluate` over ``eval_episodes`` episodes seeded
``eval_seed, eval_seed + 1, ...`` (the same episodes at every point, so the curve moves only when the
policy does).

Return std
----------
Hong et al. (2025) report "the rolling standard deviation of the return curves" (Section 4.3;
Tables 3 and 5) as the measure of *training uncertainty* ("the variability of the cumulative returns
during training") without stating the window.  Here it is the sample standard deviation (``ddof=1``,
as ``pandas.Series.rolling(w).std()``) of the evaluation return curve over the last
``w = std_window`` evaluation points (default :data:`~sb3_mprs.experiments.spec.run.STD_WINDOW` = 10),
fewer at the start of the curve (the column is empty at the first point):

.. math:: \mathrm{std}_t = \mathrm{sd}\big(R_{t-w+1}, \dots, R_t\big)

The tables use the value at the final point: the spread of the last 10 evaluations, i.e. the last
40% of training at the quick budget (25 evaluation points), the converged phase the paper's tables
describe.  Because the evaluation episodes are fixed, it measures how much the *policy* moves
between checkpoints, not episode noise; episode noise is the separate ``return_episode_std`` (the
standard deviation of the return over one point's episodes).  A heuristic has one point and no
return std.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sb3_mprs._validation import check_int
from sb3_mprs.shaping.potentials import FIELDS

ROW_TYPES: dict[str, type] = {
    "run_id": str,
    "method": str,
    "kind": str,
    "scenario": str,
    "seed": int,
    "budget": int,
    "cooperative": int,
    "n_uavs": int,
    "timesteps": int,
    "n_episodes": int,
    "detection_rate": float,
    "detection_rate_ci_low": float,
    "detection_rate_ci_high": float,
    "global_return": float,
    "global_return_ci_low": float,
    "global_return_ci_high": float,
    "episode_length": float,
    "episode_length_ci_low": float,
    "episode_length_ci_high": float,
    "false_confirmations": float,
    "return_episode_std": float,
    "return_std": float,
    **{f"weight_{f}": float for f in FIELDS},
    "fusion_updates": int,
}
"""Columns of ``results.csv`` and their types (empty cell = ``None``).

- ``kind``: ``learned`` / ``benchmarl`` / ``heuristic`` / ``cooperation``
- ``cooperative``: UAVs flying the trained model (Table 6), empty for ordinary runs
- ``timesteps``: agent-steps trained when evaluated (0 for heuristics)
- ``<metric>``, ``<metric>_ci_low``, ``<metric>_ci_high``: mean and 95% bootstrap CI over the episodes
- ``return_episode_std``: standard deviation (ddof=1) of the global return over the episodes
- ``return_std``: rolling standard deviation of the return curve (see the module docs)
- ``weight_<field>``: fusion weights (0 for a field not fused; empty for methods without shaping state)
- ``fusion_updates``: rollouts whose correlations moved the weights so far
"""
ROW_FIELDS: tuple[str, ...] = tuple(ROW_TYPES)
"""Column order of ``results.csv``."""

CURVE_METRICS = ("detection_rate", "global_return", "episode_length")
"""Metrics with mean and CI columns."""


def evaluation_row(
    identity: Mapping[str, Any],
    timesteps: int,
    summary: Mapping[str, Mapping[str, float]],
    episodes: Sequence[Mapping[str, Any]],
    weights: Mapping[str, float] | None = None,
    fusion_updates: int | None = None,
) -> dict[str, Any]:
    """One row of ``results.csv`` from an :class:`~sb3_mprs.evaluation.EvaluationResult`.

    :param identity: ``run_id, method, kind, scenario, seed, budget, cooperative, n_uavs``
    :param timesteps: agent-steps trained so far
    :param summary: ``EvaluationResult.summary``
    :param episodes: ``EvaluationResult.episodes``
    :param weights: the fusion weights (``model.fusion_weights()``), ``None`` for non-SB3 methods
    :param fusion_updates: ``model.fusion_state.updates``
    :return: a dict with every column of :data:`ROW_FIELDS` (``return_std`` left ``None``)
    """
    row: dict[str, Any] = dict.fromkeys(ROW_FIELDS)
    row.update(
        {k: identity[k] for k in ("run_id", "method", "kind", "scenario", "seed", "budget", "cooperative", "n_uavs")}
    )
    row["timesteps"] = int(timesteps)
    row["n_episodes"] = len(episodes)
    for metric in CURVE_METRICS:
        s = summary[metric]
        row[metric], row[f"{metric}_ci_low"], row[f"{metric}_ci_high"] = (
            float(s["mean"]),
            float(s["ci_low"]),
            float(s["ci_high"]),
        )
    row["false_confirmations"] = float(summary["false_confirmations"]["mean"])
    returns = np.array([e["global_return"] for e in episodes], dtype=np.float64)
    row["return_episode_std"] = float(returns.std(ddof=1)) if returns.size > 1 else None
    if weights is not None:
        for f in FIELDS:
            row[f"weight_{f}"] = float(weights.get(f, 0.0))
    row["fusion_updates"] = None if fusion_updates is None else int(fusion_updates)
    return row


def rolling_std(values: Sequence[float], window: int) -> list[float | None]:
    """Sample standard deviation (ddof=1) of the last ``min(window, i + 1)`` values at each ``i``; ``None`` at 0.

    >>> rolling_std([1.0, 3.0, 5.0, 5.0], window=2)
    [None, 1.4142135623730951, 1.4142135623730951, 0.0]

    :param values: the curve
    :param window: points per window (>= 2)
    :return: one value per point
    """
    check_int("window (a standard deviation needs two points)", window, 2)
    x = np.asarray(values, dtype=np.float64)
    out: list[float | None] = []
    for i in range(len(x)):
        chunk = x[max(0, i - window + 1) : i + 1]
        out.append(float(chunk.std(ddof=1)) if chunk.size > 1 else None)
    return out


def with_rolling_std(rows: Sequence[Mapping[str, Any]], window: int) -> list[dict[str, Any]]:
    """Copies of one run's rows (sorted by ``timesteps``) with ``return_std`` filled in."""
    ordered = sorted((dict(r) for r in rows), key=lambda r: r["timesteps"])
    for row, std in zip(ordered, rolling_std([r["global_return"] for r in ordered], window), strict=True):
        row["return_std"] = std
    return ordered
