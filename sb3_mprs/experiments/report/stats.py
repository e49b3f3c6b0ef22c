"""Statistics of the report: final points, means with bootstrap CIs over seeds, Welch's t-test, curves.

Each run contributes one value per metric: its final evaluation point (the saved model) over
``eval_episodes`` fixed episodes.  A statistic over a method is the mean over seeds with a 95%
percentile bootstrap CI over seeds (:func:`~sb3_mprs.evaluation.bootstrap_ci`); curves are the mean
over seeds at each evaluation point with that CI as a band.

Two further families, for the trained methods:

- **convergence speed** (pure numpy): per run, the agent-steps of the first evaluation point whose
  detection rate reaches a threshold (:func:`steps_to_reach`; the reports use 90% of MAPPO's final
  detection rate) and the normalised area under its detection-rate curve (:func:`normalised_auc`), summarised
  over seeds by :func:`convergence`, with the slope of the curve over the end of training (:data:`LATE_FRACTION`
  of it, :func:`late_slope`: is it still rising at the end of the budget?);
- **rliable's statistics** (Agarwal et al. 2021, the optional package ``rliable``, extra ``stats``): the
  interquartile mean over seeds with a stratified bootstrap CI (:func:`iqm_stats`) and the probability of
  improvement of one method over another (:func:`improvement_probability`).

A row with a truthy ``final`` column is a run's final evaluation on more episodes, at the same
``timesteps`` as its last periodic point: :func:`final_rows` prefers it, the curves skip it
(:func:`curve_rows`).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_mprs._validation import check_int, check_real
from sb3_mprs.evaluation import bootstrap_ci
from sb3_mprs.experiments import methods as registry

BOOTSTRAP_SEED = 0
"""Seed of every bootstrap of this module (the reports' numbers are reproducible)."""
RESAMPLES = 2000
"""Bootstrap resamples of :func:`median_ci` and rliable's intervals (as :func:`~sb3_mprs.evaluation.bootstrap_ci`)."""
Values = Sequence[float] | np.ndarray
"""Per-point or per-run values: a sequence of numbers or a numpy array."""
RLIABLE_MISSING = "rliable not installed (`pip install 'sb3_mprs[stats]'`)"
"""What a report says in place of rliable's statistics when the package cannot be imported."""


def is_final(row: Mapping[str, Any]) -> bool:
    """Whether ``row`` is a run's final evaluation (a truthy ``final`` column; ``"false"``, ``"0"`` and ``""`` are not).

    >>> is_final({"final": True}), is_final({"final": None}), is_final({"final": "false"}), is_final({})
    (True, False, False, False)
    """
    value = row.get("final")
    if isinstance(value, str):
        return value.strip().lower() not in ("", "0", "false", "no", "none")
    return bool(value)


def curve_rows(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """``rows`` without the final evaluations (:func:`is_final`): the points of the learning curves."""
    return [r for r in rows if not is_final(r)]


def final_rows(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The last evaluation point (largest ``timesteps``) of each run, in order of first appearance.

    On equal ``timesteps`` the later row wins, so a run's final evaluation (written after its last periodic
    point, at the same ``timesteps``) is the one taken.
    """
    last: dict[str, dict[str, Any]] = {}
    for row in rows:
        kept = last.get(row["run_id"])
        if kept is None or row["timesteps"] >= kept["timesteps"]:
            last[row["run_id"]] = dict(row)
    return list(last.values())


def seed_stats(values: Sequence[float]) -> tuple[float, float, float, int]:
    """Mean, 95% bootstrap CI over the values (seeds), and their number."""
    x = np.asarray([v for v in values if v is not None], dtype=np.float64)
    if x.size == 0:
        return float("nan"), float("nan"), float("nan"), 0
    low, high = bootstrap_ci(x)
    return float(x.mean()), low, high, int(x.size)


def group(rows: Sequence[Mapping[str, Any]], key: Callable[[Mapping[str, Any]], Any]) -> dict[Any, list[dict]]:
    """``rows`` split by ``key(row)`` (copies), in order of first appearance."""
    groups: dict[Any, list[dict]] = defaultdict(list)
    for row in rows:
        groups[key(row)].append(dict(row))
    return dict(groups)


def welch_p(a: Sequence[float], b: Sequence[float]) -> float | None:
    """Two-sided Welch t-test p-value of ``mean(a) == mean(b)`` (``scipy.stats.ttest_ind``, unequal variances).

    ``None`` when either sample has fewer than two values or both are constant (no variance to test against).
    """
    from scipy import stats

    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if x.size < 2 or y.size < 2 or (np.ptp(x) == 0.0 and np.ptp(y) == 0.0):
        return None
    return float(stats.ttest_ind(x, y, equal_var=False).pvalue)


def curve_stats(
    rows: Sequence[Mapping[str, Any]], metric: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Timesteps, mean over seeds, and the bootstrap CI band over seeds of ``metric`` for one group of runs.

    Final evaluations (:func:`is_final`) are skipped: they repeat the last point's ``timesteps``.
    """
    by_t = group([r for r in curve_rows(rows) if r.get(metric) is not None], lambda r: r["timesteps"])
    ts = np.array(sorted(by_t), dtype=np.float64)
    stats = [seed_stats([r[metric] for r in by_t[t]]) for t in sorted(by_t)]
    mean = np.array([s[0] for s in stats])
    low = np.array([s[1] for s in stats])
    high = np.array([s[2] for s in stats])
    return ts, mean, low, high


def trained(row: Mapping[str, Any]) -> bool:
    """Whether the row's run was trained (it has a learning curve); a cooperation run flies a trained model."""
    return row.get("cooperative") is not None or registry.get(row["method"]).kind.trained


# ------------------------------------------------------------------------------ convergence speed
def run_curve(rows: Sequence[Mapping[str, Any]], metric: str = "detection_rate") -> tuple[np.ndarray, np.ndarray]:
    """One run's learning curve: its evaluation points' ``timesteps`` (increasing) and ``metric`` values.

    Final evaluations (:func:`is_final`) and rows without the metric are skipped; of two rows at the same
    ``timesteps`` the later is kept (as in :func:`final_rows`).

    :param rows: the rows of one run
    :param metric: the column of the curve
    :return: ``(timesteps, values)``, float arrays of one length
    :raises ValueError: the rows come from more than one run
    """
    run_ids = {r["run_id"] for r in rows}
    if len(run_ids) > 1:
        raise ValueError(f"rows must be of one run, got run_ids {sorted(run_ids)}")
    points = {r["timesteps"]: r[metric] for r in curve_rows(rows) if r.get(metric) is not None}
    ts = np.array(sorted(points), dtype=np.float64)
    return ts, np.array([points[t] for t in sorted(points)], dtype=np.float64)


def _curve(timesteps: Values, values: Values, name: str) -> tuple[np.ndarray, np.ndarray]:
    ts, x = np.asarray(timesteps, dtype=np.float64), np.asarray(values, dtype=np.float64)
    if ts.ndim != 1 or ts.shape != x.shape:
        raise ValueError(f"{name}: timesteps and values must be 1-D of one length, got shapes {ts.shape} and {x.shape}")
    if not (np.all(np.isfinite(ts)) and np.all(np.isfinite(x))):
        raise ValueError(f"{name}: timesteps and values must be finite, got {ts.tolist()} and {x.tolist()}")
    if ts.size > 1 and np.any(np.diff(ts) <= 0):
        raise ValueError(f"{name}: timesteps must increase strictly, got {ts.tolist()}")
    return ts, x


def steps_to_reach(timesteps: Values, values: Values, threshold: float) -> float | None:
    """Agent-steps of the first evaluation point whose value reaches ``threshold`` (``>=``); ``None`` if none does.

    No interpolation: the answer is one of ``timesteps`` (the policy is known only at its evaluation points).

    >>> steps_to_reach([0, 100, 200, 300], [0.1, 0.5, 0.4, 0.9], 0.45)
    100.0

    :param timesteps: the curve's evaluation points (strictly increasing)
    :param values: its values there
    :param threshold: the level to reach
    :return: the first point at or above the threshold, or ``None`` (not reached)
    """
    check_real("threshold", threshold)
    ts, x = _curve(timesteps, values, "steps_to_reach")
    hit = np.flatnonzero(x >= threshold)
    return float(ts[hit[0]]) if hit.size else None


def normalised_auc(timesteps: Values, values: Values) -> float:
    """Area under the curve (trapezoid rule over the evaluation points) divided by the span of its ``timesteps``.

    The mean value over training: for a run evaluated from 0 to its budget, its mean detection rate
    over the budget; a curve that is higher earlier has a larger area for the same final value.

    >>> normalised_auc([0, 100, 300], [0.0, 0.5, 0.5])
    0.4166666666666667

    :param timesteps: the curve's evaluation points (strictly increasing, at least two)
    :param values: its values there
    :return: the normalised area, in the units of ``values``
    :raises ValueError: fewer than two points
    """
    ts, x = _curve(timesteps, values, "normalised_auc")
    if ts.size < 2:
        raise ValueError(f"normalised_auc needs at least two evaluation points, got timesteps {ts.tolist()}")
    return float(np.trapezoid(x, ts) / (ts[-1] - ts[0]))


LATE_FRACTION = 0.2
"""The end of training that :func:`late_slope` fits: the evaluation points in the last fifth of the curve's span."""


def late_slope(timesteps: Values, values: Values, fraction: float = LATE_FRACTION) -> float:
    """Least-squares slope of the curve over its last ``fraction`` of training, per agent-step.

    The points fitted are those at or after ``t_end - fraction * (t_end - t_start)`` (at least the last two):
    a clearly positive slope at the end of the budget says the run was still learning when it stopped.

    >>> round(late_slope([0, 100, 200, 300, 400, 500], [0.0, 0.1, 0.2, 0.5, 0.5, 0.7], fraction=0.4), 6)
    0.001

    :param timesteps: the curve's evaluation points (strictly increasing, at least two)
    :param values: its values there
    :param fraction: the share of the span to fit, in ``(0, 1]``
    :return: the slope, in units of ``values`` per agent-step
    :raises ValueError: fewer than two points, or a ``fraction`` outside ``(0, 1]``
    """
    check_real("fraction", fraction, 0.0, 1.0, low_open=True)
    ts, x = _curve(timesteps, values, "late_slope")
    if ts.size < 2:
        raise ValueError(f"late_slope needs at least two evaluation points, got timesteps {ts.tolist()}")
    start = ts[-1] - fraction * (ts[-1] - ts[0])
    keep = ts >= start - 1e-9 * max(1.0, abs(float(start)))  # an evaluation point on the boundary counts
    if keep.sum() < 2:
        keep[-2:] = True
    t, y = ts[keep], x[keep]
    dt = t - t.mean()
    return float(np.dot(dt, y - y.mean()) / np.dot(dt, dt))


def median_ci(
    values: Sequence[float | None], confidence: float = 0.95, seed: int = BOOTSTRAP_SEED, n_resamples: int = RESAMPLES
) -> tuple[float, float, float, int]:
    """Median and 95% percentile bootstrap CI of the median over the values (seeds); ``inf`` = not reached.

    A run that never reached the level counts as later than every run that did (``inf``), so it moves the
    median instead of vanishing: with half the runs or more at ``inf`` the median is ``inf``, and so is a
    bound that falls on one.  The bounds are resampled medians (no interpolation between them), so they
    are values of the sample or the midpoints of two (even sizes).

    :param values: one value per seed (``None`` or ``inf``: not reached)
    :param confidence: coverage of the interval
    :param seed: seed of the resampling (numpy ``default_rng``)
    :param n_resamples: bootstrap resamples
    :return: ``(median, low, high, n)``; NaN, NaN, NaN and 0 for no values
    """
    check_real("confidence", confidence, 0.0, 1.0, low_open=True, high_open=True)
    check_int("n_resamples", n_resamples, 1)
    x = np.array([np.inf if v is None else v for v in values], dtype=np.float64)
    if np.any(np.isnan(x)) or np.any(x == -np.inf):
        raise ValueError(f"median_ci: values must be numbers, inf or None, got {x.tolist()}")
    if x.size == 0:
        return float("nan"), float("nan"), float("nan"), 0
    median = float(np.median(x))
    if x.size == 1 or np.all(x == x[0]):
        return median, median, median, int(x.size)
    rng = np.random.default_rng(seed)
    medians = np.sort(np.median(x[rng.integers(0, x.size, (n_resamples, x.size))], axis=1))
    alpha = (1.0 - confidence) / 2.0
    low = medians[int(np.floor(alpha * (n_resamples - 1)))]
    high = medians[int(np.ceil((1.0 - alpha) * (n_resamples - 1)))]
    return median, float(low), float(high), int(x.size)


@dataclass(frozen=True)
class Convergence:
    """How fast one method's runs learn, over its seeds (:func:`convergence`).

    :param method: the method's key
    :param threshold: the level to reach (``None``: no reference runs to set it)
    :param steps: per run, the agent-steps at which it first reached ``threshold`` (``None``: not reached)
    :param aucs: per run, the normalised area under its curve (:func:`normalised_auc`)
    :param steps_stats: ``(median, low, high, n)`` of ``steps`` (:func:`median_ci`; ``inf`` = not reached)
    :param auc_stats: ``(mean, low, high, n)`` of ``aucs`` (:func:`seed_stats`)
    :param slopes: per run, the slope of its curve over the end of training (:data:`LATE_FRACTION`), per agent-step
        (:func:`late_slope`)
    :param slope_stats: ``(mean, low, high, n)`` of ``slopes`` (:func:`seed_stats`)
    """

    method: str
    threshold: float | None
    steps: tuple[float | None, ...]
    aucs: tuple[float, ...]
    steps_stats: tuple[float, float, float, int] | None
    auc_stats: tuple[float, float, float, int]
    slopes: tuple[float, ...] = ()
    slope_stats: tuple[float, float, float, int] | None = None

    @property
    def reached(self) -> int:
        """Runs that reached the threshold."""
        return sum(s is not None for s in self.steps)


def convergence(
    rows: Sequence[Mapping[str, Any]],
    methods: Sequence[str] | None = None,
    reference: str = "none",
    fraction: float = 0.9,
    metric: str = "detection_rate",
) -> dict[str, Convergence]:
    """Convergence speed of each method of ``rows`` (one scenario): steps to a level, and the normalised AUC.

    The level is ``fraction`` times the reference's final value: the mean over the reference method's
    runs of their final ``metric`` (:func:`final_rows`).  Each run's curve (:func:`run_curve`, final
    evaluations skipped) gives the first evaluation point at or above the level (:func:`steps_to_reach`;
    a run that never gets there is kept as not reached), its normalised area (:func:`normalised_auc`) and its
    slope over the end of training (:func:`late_slope`, :data:`LATE_FRACTION` of it).
    Runs with fewer than two evaluation points (heuristics) are left out, and so is a method without any.

    :param rows: evaluation rows of one scenario
    :param methods: the methods to summarise, in this order (default: every method of ``rows``)
    :param reference: the method whose final value sets the level (MAPPO, ``"none"``)
    :param fraction: the share of the reference's final value to reach, in ``(0, 1]``
    :param metric: the curve
    :return: method -> :class:`Convergence`
    :raises ValueError: rows of more than one scenario, or a ``fraction`` outside ``(0, 1]``
    """
    check_real("fraction", fraction, 0.0, 1.0, low_open=True)
    scenarios = {r.get("scenario") for r in rows}
    if len(scenarios) > 1:
        raise ValueError(f"convergence needs the rows of one scenario, got scenarios {sorted(map(str, scenarios))}")
    ref_finals = [r[metric] for r in final_rows(rows) if r["method"] == reference and r.get(metric) is not None]
    threshold = fraction * float(np.mean(ref_finals)) if ref_finals else None
    by_method = group(rows, lambda r: r["method"])
    out: dict[str, Convergence] = {}
    for method in by_method if methods is None else methods:
        curves = [
            run_curve(run_rows, metric) for run_rows in group(by_method.get(method, []), lambda r: r["run_id"]).values()
        ]
        curves = [c for c in curves if c[0].size >= 2]
        if not curves:
            continue
        steps = tuple(None if threshold is None else steps_to_reach(ts, x, threshold) for ts, x in curves)
        aucs = tuple(normalised_auc(ts, x) for ts, x in curves)
        slopes = tuple(late_slope(ts, x) for ts, x in curves)
        out[method] = Convergence(
            method,
            threshold,
            steps,
            aucs,
            None if threshold is None else median_ci(list(steps)),
            seed_stats(aucs),
            slopes,
            seed_stats(slopes),
        )
    return out


# ------------------------------------------------------------------------------ rliable
def import_rliable() -> tuple[Any, Any]:
    """``(rliable.library, rliable.metrics)``; ``ImportError`` when the optional package is missing."""
    from rliable import library, metrics

    return library, metrics


def rliable_unavailable() -> str | None:
    """Why rliable's statistics cannot be computed here (:data:`RLIABLE_MISSING`, or the import's error), or ``None``.

    An installed but broken rliable (rliable 1.2 needs ``arch < 8``, which fails to import under ``pandas >= 3``)
    is reported with its error instead of failing the report.
    """
    try:
        import_rliable()
    except ImportError:
        return RLIABLE_MISSING
    except Exception as err:  # an installed but broken dependency
        return f"rliable failed to import ({type(err).__name__}: {err}); `pip install 'sb3_mprs[stats]'` pins its needs"
    return None


@contextmanager
def _global_numpy_seed(seed: int) -> Iterator[None]:
    """Seed numpy's global generator, and put its state back afterwards.

    rliable 1.2's bootstraps draw their indices with ``np.random.choice`` whatever ``random_state`` says,
    so seeding the global generator is what makes their intervals reproducible.
    """
    state = np.random.get_state()  # noqa: NPY002 - rliable draws from the legacy global generator
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _scores(values: Values, name: str) -> np.ndarray:
    """``values`` as rliable's ``(n_runs, n_tasks)`` matrix (a 1-D sequence is one task)."""
    x = np.asarray(values, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] == 0 or x.shape[1] == 0:
        raise ValueError(f"{name} must be per-run values, 1-D or (n_runs, n_tasks), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be finite numbers, got {x.tolist()}")
    return x


def iqm_stats(
    values: Values,
    confidence: float = 0.95,
    seed: int = BOOTSTRAP_SEED,
    reps: int = RESAMPLES,
) -> tuple[float, float, float, int]:
    """Interquartile mean over runs with rliable's stratified bootstrap CI (percentile).

    ``rliable.metrics.aggregate_iqm`` is ``scipy.stats.trim_mean(x, 0.25)`` over every run and task: it drops
    ``floor(n / 4)`` values from each end (5 runs: one, 10 runs: two) and averages the rest.  The interval is
    ``rliable.library.get_interval_estimates`` (runs resampled within each task), seeded by ``seed``.

    :param values: one value per run (1-D: one task), or rliable's ``(n_runs, n_tasks)``
    :param confidence: coverage of the interval
    :param seed: seed of the bootstrap
    :param reps: bootstrap resamples
    :return: ``(iqm, low, high, n_runs)``, the shape of :func:`seed_stats`
    :raises ImportError: rliable is not installed
    """
    check_real("confidence", confidence, 0.0, 1.0, low_open=True, high_open=True)
    check_int("reps", reps, 1)
    x = _scores(values, "values")
    library, metrics = import_rliable()
    iqm = float(metrics.aggregate_iqm(x))
    if x.shape[0] == 1:
        return iqm, iqm, iqm, 1
    with _global_numpy_seed(seed):
        _, intervals = library.get_interval_estimates(
            {"x": x}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=reps, confidence_interval_size=confidence
        )
    low, high = np.asarray(intervals["x"], dtype=np.float64).ravel()
    return iqm, float(low), float(high), int(x.shape[0])


def improvement_probability(
    x: Values,
    y: Values,
    confidence: float = 0.95,
    seed: int = BOOTSTRAP_SEED,
    reps: int = RESAMPLES,
) -> tuple[float, float, float]:
    """Probability that a run of X beats a run of Y, ``P(X > Y)``, with rliable's bootstrap CI (percentile).

    ``rliable.metrics.probability_of_improvement``: per task, the Mann-Whitney U statistic of X over Y divided by
    ``n_x * n_y`` (each pair of runs counts 1 if X's is larger, 1/2 on a tie), averaged over the tasks; 0.5 is
    no difference.  The interval resamples X's and Y's runs independently
    (``rliable.library.get_interval_estimates`` on ``[x, y]``), seeded by ``seed``.

    :param x: X's values, one per run (1-D: one task), or ``(n_runs_x, n_tasks)``
    :param y: Y's values, the same tasks
    :param confidence: coverage of the interval
    :param seed: seed of the bootstrap
    :param reps: bootstrap resamples
    :return: ``(probability, low, high)``
    :raises ImportError: rliable is not installed
    """
    check_real("confidence", confidence, 0.0, 1.0, low_open=True, high_open=True)
    check_int("reps", reps, 1)
    sx, sy = _scores(x, "x"), _scores(y, "y")
    if sx.shape[1] != sy.shape[1]:
        raise ValueError(f"x and y must have the same tasks, got shapes {sx.shape} and {sy.shape}")
    library, metrics = import_rliable()
    p = float(metrics.probability_of_improvement(sx, sy))
    with _global_numpy_seed(seed):
        _, intervals = library.get_interval_estimates(
            {"xy": [sx, sy]},
            lambda a, b: np.array([metrics.probability_of_improvement(a, b)]),
            reps=reps,
            confidence_interval_size=confidence,
        )
    low, high = np.asarray(intervals["xy"], dtype=np.float64).ravel()
    return p, float(low), float(high)
