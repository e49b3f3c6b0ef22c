"""Statistics of the reports: final rows and curves with a ``final`` row, convergence speed, rliable's IQM and
probability of improvement (hand-worked numbers on small made-up curves)."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from sb3_mprs.experiments.report import stats


def row(run_id, method, t, det, ret=None, final=None, scenario="4v6"):
    return {
        "run_id": run_id,
        "method": method,
        "scenario": scenario,
        "cooperative": None,
        "timesteps": t,
        "detection_rate": det,
        "global_return": ret if ret is not None or det is None else 100.0 * det,
        "final": final,
    }


def curve(run_id, method, values, step=100_000, final=None):
    """Rows of one run evaluated at 0, step, 2 step, ...; ``final``: a final row's detection rate at the last point."""
    rows = [row(run_id, method, i * step, v) for i, v in enumerate(values)]
    if final is not None:
        rows.append(row(run_id, method, (len(values) - 1) * step, final, final=True))
    return rows


# ------------------------------------------------------------------------------ final rows and curves
def test_is_final_reads_bools_and_csv_text():
    assert [stats.is_final({"final": v}) for v in (True, 1, "true", "True", "1")] == [True] * 5
    assert [stats.is_final({"final": v}) for v in (None, False, 0, "", "false", "0")] == [False] * 6
    assert stats.is_final({}) is False  # the rows of today's runs have no such column


def test_final_rows_take_the_final_row_on_a_tie_and_curves_skip_it():
    rows = curve("a", "none", [0.2, 0.4], final=0.9) + curve("b", "none", [0.0, 0.6])
    finals = {r["run_id"]: r["detection_rate"] for r in stats.final_rows(rows)}
    assert finals == {"a": 0.9, "b": 0.6}
    ts, mean, _, _ = stats.curve_stats(rows, "detection_rate")
    assert ts.tolist() == [0.0, 100_000.0]
    assert mean == pytest.approx([0.1, 0.5])  # not (0.4 + 0.9 + 0.6) / 3 at the last point
    assert len(stats.curve_rows(rows)) == 4


def test_run_curve_is_sorted_without_final_or_missing_points():
    rows = curve("a", "none", [0.1, 0.3, 0.5], final=0.8)[::-1]
    rows.append(row("a", "none", 50_000, None))
    ts, x = stats.run_curve(rows)
    assert ts.tolist() == [0.0, 100_000.0, 200_000.0]
    assert x.tolist() == [0.1, 0.3, 0.5]
    with pytest.raises(ValueError, match="one run"):
        stats.run_curve(curve("a", "none", [0.1, 0.2]) + curve("b", "none", [0.1, 0.2]))


# ------------------------------------------------------------------------------ convergence speed
def test_steps_to_reach_is_the_first_point_at_or_above_the_level():
    ts, x = [0, 100, 200, 300], [0.1, 0.5, 0.4, 0.9]
    assert stats.steps_to_reach(ts, x, 0.45) == 100.0
    assert stats.steps_to_reach(ts, x, 0.5) == 100.0  # reaching = at or above
    assert stats.steps_to_reach(ts, x, 0.6) == 300.0  # a later dip below does not matter, the first hit counts
    assert stats.steps_to_reach(ts, x, 0.05) == 0.0
    assert stats.steps_to_reach(ts, x, 0.95) is None


def test_curve_functions_reject_bad_curves():
    with pytest.raises(ValueError, match="increase strictly"):
        stats.steps_to_reach([0, 100, 100], [0.1, 0.2, 0.3], 0.2)
    with pytest.raises(ValueError, match="one length"):
        stats.normalised_auc([0, 100], [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="finite"):
        stats.normalised_auc([0, 100], [0.1, float("nan")])
    with pytest.raises(ValueError, match="threshold"):
        stats.steps_to_reach([0, 100], [0.1, 0.2], float("nan"))
    with pytest.raises(TypeError, match="threshold"):
        stats.steps_to_reach([0, 100], [0.1, 0.2], "0.5")
    with pytest.raises(ValueError, match="at least two"):
        stats.normalised_auc([0], [0.5])


def test_normalised_auc_is_the_trapezoid_area_over_the_span():
    # (0.0 + 0.5) / 2 * 100 + 0.5 * 200 = 125, over 300
    assert stats.normalised_auc([0, 100, 300], [0.0, 0.5, 0.5]) == pytest.approx(125 / 300)
    assert stats.normalised_auc([0, 50, 400], [0.3, 0.3, 0.3]) == pytest.approx(0.3)
    assert stats.normalised_auc([100, 200], [0.0, 1.0]) == pytest.approx(0.5)  # the span, not the last timestep


def test_median_ci_counts_not_reached_as_later_than_everything():
    # resamples of [1, 2, 3]: the median is 1 (or 3) with probability 7/27 > 2.5%, so the CI is [1, 3]
    assert stats.median_ci([1.0, 2.0, 3.0]) == (2.0, 1.0, 3.0, 3)
    assert stats.median_ci([1.0, 2.0, None]) == (2.0, 1.0, math.inf, 3)
    median, _, high, n = stats.median_ci([None, None, 1.0])
    assert (median, high, n) == (math.inf, math.inf, 3)
    assert stats.median_ci([1.0, 2.0, 3.0, 4.0])[0] == 2.5
    assert stats.median_ci([5.0, 5.0, 5.0]) == (5.0, 5.0, 5.0, 3)
    assert stats.median_ci([7.0]) == (7.0, 7.0, 7.0, 1)
    assert math.isnan(stats.median_ci([])[0]) and stats.median_ci([])[3] == 0
    x = np.random.default_rng(1).random(7).tolist()
    assert stats.median_ci(x, seed=3) == stats.median_ci(x, seed=3)
    with pytest.raises(ValueError, match="median_ci"):
        stats.median_ci([1.0, float("nan")])
    with pytest.raises(ValueError, match="confidence"):
        stats.median_ci([1.0, 2.0], confidence=1.0)


def test_late_slope_fits_the_last_fifth_of_training():
    ts = np.arange(0, 5_000_001, 100_000, dtype=float)
    # a line: its slope, whatever the window
    assert stats.late_slope(ts, 0.5 + 2e-8 * ts) == pytest.approx(2e-8)
    assert stats.late_slope(ts, 0.5 + 2e-8 * ts, fraction=1.0) == pytest.approx(2e-8)
    # rising for 4M, then flat from 4M on: the last fifth (4M..5M, 11 points) is flat
    plateau = np.minimum(ts, 4_000_000) * 1e-7
    assert stats.late_slope(ts, plateau) == pytest.approx(0.0, abs=1e-15)
    # the boundary point (4M) is in the window: lowering it alone tilts the fit
    dip = plateau.copy()
    dip[40] -= 0.1
    assert ts[40] == 4_000_000 and stats.late_slope(ts, dip) > 0
    assert stats.late_slope(ts, plateau, fraction=0.4) > 0  # a wider window sees the rise
    # the least-squares slope, by hand: points (300, 0.5), (400, 0.5), (500, 0.7): mean t 400, slope 0.2 / 200
    assert stats.late_slope([0, 100, 200, 300, 400, 500], [0.0, 0.1, 0.2, 0.5, 0.5, 0.7], 0.4) == pytest.approx(1e-3)
    # fewer than two points in the window: the last two
    assert stats.late_slope([0, 100, 200], [0.1, 0.3, 0.7]) == pytest.approx(4e-3)
    assert stats.late_slope([0, 100], [0.2, 0.1]) == pytest.approx(-1e-3)
    with pytest.raises(ValueError, match="at least two"):
        stats.late_slope([0], [0.5])
    with pytest.raises(ValueError, match="fraction"):
        stats.late_slope([0, 100], [0.1, 0.2], fraction=0.0)
    with pytest.raises(ValueError, match="late_slope"):
        stats.late_slope([0, 100], [0.1, float("nan")])


def convergence_rows():
    """MAPPO: finals 0.8 (a final row) and 0.4, so the 90% level is 0.54; MPRS-MAPPO reaches it faster."""
    return (
        curve("n0", "none", [0.0, 0.4, 0.6], final=0.8)  # reaches 0.54 at 200k; AUC (20k + 50k) / 200k
        + curve("n1", "none", [0.0, 0.2, 0.4])  # never; AUC (10k + 30k) / 200k
        + curve("m0", "mprs", [0.0, 0.6, 0.6])  # 100k; AUC (30k + 60k) / 200k
        + curve("m1", "mprs", [0.1, 0.3, 0.7])  # 200k; AUC (20k + 50k) / 200k
        + [row("g0", "greedy", 0, 0.7)]  # one point: no curve
    )


def test_convergence_of_made_up_curves():
    out = stats.convergence(convergence_rows())
    assert list(out) == ["none", "mprs"]  # the heuristic has no curve
    none, mprs = out["none"], out["mprs"]
    assert none.threshold == pytest.approx(0.54) and mprs.threshold == none.threshold
    assert none.steps == (200_000.0, None) and none.reached == 1
    assert mprs.steps == (100_000.0, 200_000.0) and mprs.reached == 2
    assert none.aucs == pytest.approx((0.35, 0.2))  # the final row (0.8) is not a curve point
    assert mprs.aucs == pytest.approx((0.45, 0.35))
    assert mprs.steps_stats == (150_000.0, 100_000.0, 200_000.0, 2)
    assert none.steps_stats is not None and none.steps_stats[0] == math.inf  # one of two never reached it
    assert mprs.auc_stats[0] == pytest.approx(0.4) and mprs.auc_stats[3] == 2
    # slopes over the last two points (three-point curves): m0 flat, m1 +0.4 in 100k; n0, n1 +0.2 in 100k
    assert mprs.slopes == pytest.approx((0.0, 4e-6)) and none.slopes == pytest.approx((2e-6, 2e-6))
    assert mprs.slope_stats is not None and mprs.slope_stats[0] == pytest.approx(2e-6)
    assert list(stats.convergence(convergence_rows(), methods=["mprs", "qmix"])) == ["mprs"]
    # a lower share of MAPPO's final: 0.4 * 0.6 = 0.24, which m1 reaches at 100k (0.3) and n1 at 200k (0.4)
    lower = stats.convergence(convergence_rows(), fraction=0.4)
    assert lower["mprs"].steps == (100_000.0, 100_000.0) and lower["none"].steps == (100_000.0, 200_000.0)


def test_convergence_without_the_reference_gives_the_auc_only():
    out = stats.convergence([r for r in convergence_rows() if r["method"] != "none"])
    assert out["mprs"].threshold is None and out["mprs"].steps == (None, None) and out["mprs"].steps_stats is None
    assert out["mprs"].aucs == pytest.approx((0.45, 0.35))


def test_convergence_rejects_mixed_scenarios_and_bad_fractions():
    rows = convergence_rows() + [row("x", "mprs", 0, 0.1, scenario="2v3")]
    with pytest.raises(ValueError, match="one scenario"):
        stats.convergence(rows)
    for fraction in (0.0, 1.5):
        with pytest.raises(ValueError, match="fraction"):
            stats.convergence(convergence_rows(), fraction=fraction)


# ------------------------------------------------------------------------------ rliable
def test_iqm_is_rliables_trimmed_mean_with_a_reproducible_ci():
    pytest.importorskip("rliable")
    # 8 runs: the 2 lowest and 2 highest go, (2 + 3 + 4 + 5) / 4 remains
    iqm, low, high, n = stats.iqm_stats([0.0, 1.0, 2.0, 3.0, 100.0, 4.0, 5.0, 6.0], reps=300)
    assert (iqm, n) == (3.5, 8)
    assert 0.0 <= low <= iqm <= high <= 100.0
    assert stats.iqm_stats([1.0, 2.0, 3.0, 4.0, 50.0], reps=50)[0] == 3.0  # 5 runs: one dropped at each end
    assert stats.iqm_stats([1.0, 2.0, 9.0], reps=50)[0] == 4.0  # 3 runs: none dropped, the mean
    assert stats.iqm_stats([2.0, 2.0, 2.0, 2.0], reps=50) == (2.0, 2.0, 2.0, 4)
    assert stats.iqm_stats([0.3]) == (0.3, 0.3, 0.3, 1)
    # (n_runs, n_tasks): over every run and task, 0 1 2 3 10 11 12 13 -> (2 + 3 + 10 + 11) / 4
    assert stats.iqm_stats(np.array([[0, 10], [1, 11], [2, 12], [3, 13]]), reps=50)[0] == 6.5
    x = np.random.default_rng(0).random(10)
    assert stats.iqm_stats(x, reps=200) == stats.iqm_stats(x, reps=200)
    assert stats.iqm_stats(x, reps=200, seed=1) != stats.iqm_stats(x, reps=200, seed=2)


def test_rliable_bootstraps_leave_numpys_global_generator_alone():
    pytest.importorskip("rliable")
    np.random.seed(123)  # noqa: NPY002 - the state rliable's bootstrap would otherwise move
    expected = np.random.rand()  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002
    stats.iqm_stats([0.1, 0.5, 0.2, 0.9], reps=50)
    stats.improvement_probability([0.1, 0.5], [0.2, 0.3], reps=50)
    assert np.random.rand() == expected  # noqa: NPY002


def test_probability_of_improvement_counts_pairs_and_ties():
    pytest.importorskip("rliable")
    # pairs with x > y: 2>1; 3>1, 3=3 (half); 5>1, 5>3, 5>4 -> 5.5 of 9
    p, low, high = stats.improvement_probability([2.0, 3.0, 5.0], [1.0, 3.0, 4.0], reps=300)
    assert p == pytest.approx(5.5 / 9)
    assert 0.0 <= low <= high <= 1.0
    # every run of X beats every run of Y, and so does every resample
    assert stats.improvement_probability([5.0, 6.0, 7.0], [1.0, 2.0, 3.0], reps=100) == (1.0, 1.0, 1.0)
    assert stats.improvement_probability([1.0, 2.0], [1.0, 2.0], reps=100)[0] == 0.5
    a, b = [0.2, 0.4, 0.5, 0.7], [0.3, 0.35, 0.6]
    assert stats.improvement_probability(a, b, reps=200) == stats.improvement_probability(a, b, reps=200)


def test_rliable_wrappers_reject_bad_scores():
    pytest.importorskip("rliable")
    with pytest.raises(ValueError, match="values"):
        stats.iqm_stats([])
    with pytest.raises(ValueError, match="finite"):
        stats.iqm_stats([0.1, float("nan")])
    with pytest.raises(ValueError, match="shape"):
        stats.iqm_stats(np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="same tasks"):
        stats.improvement_probability(np.zeros((3, 2)), np.zeros((3, 1)))
    with pytest.raises(ValueError, match="reps"):
        stats.iqm_stats([0.1, 0.2], reps=0)


def test_without_rliable_the_reason_is_one_line(monkeypatch):
    for name in ("rliable", "rliable.library", "rliable.metrics"):
        monkeypatch.setitem(sys.modules, name, None)  # import rliable -> ImportError
    assert stats.rliable_unavailable() == stats.RLIABLE_MISSING
    assert "rliable not installed" in stats.RLIABLE_MISSING
    with pytest.raises(ImportError):
        stats.iqm_stats([0.1, 0.2])
    with pytest.raises(ImportError):
        stats.improvement_probability([0.1, 0.2], [0.3])


def test_a_broken_rliable_is_reported_not_raised(monkeypatch):
    def broken():
        raise TypeError("deprecate_kwarg() missing 1 required positional argument: 'new_arg_name'")

    monkeypatch.setattr(stats, "import_rliable", broken)
    reason = stats.rliable_unavailable()
    assert reason is not None and reason.startswith("rliable failed to import (TypeError: deprecate_kwarg()")
