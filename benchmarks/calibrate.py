"""Calibrate what the paper leaves open to what it reports, with heuristic teams only (issue 13).

Hong et al. (2025) state Table 2's values but not the confirmation threshold ``eta_exist``, how
strongly targets move away from their start (Sec. 2.2.1: "a tendency to move away", while its
transition equation is uniform), nor the grading of the footprint (Fig. 2, ``sensor_lambda`` and
``p_min``).  This script grid-searches those three, keeping every Table 2 value, against the
paper's own 4v6 numbers:

======================================================  ==================  ==========================
anchor                                                  paper               team flown here
======================================================  ==================  ==========================
untrained policy: detection / return                    41.52 % / 232.47    random (Sec. 4.2, Fig. 9)
Scanline: detection / return / return std               49.13 % / 240.91    Scanline (Table 3)
episode length, 4 / 3 / 2 / 1 trained UAVs, rest random  40 / 44 / 46 / 47   greedy UAVs + random ones
======================================================  ==================  ==========================

The "trained" UAVs of Table 6 are flown by :class:`~sb3_mprs.baselines.GreedyBeliefPolicy` (the
best heuristic that only observes), the rest by :class:`~sb3_mprs.baselines.RandomPolicy`, through
:class:`~sb3_mprs.baselines.MixedTeamPolicy`.  Table 3's return std is the rolling std of a training
curve, not a per-episode spread, so it is reported and not fitted.

**Loss** (a weighted sum of squared relative errors, :func:`loss`)::

    L = (d_rand/0.4152 - 1)^2 + (d_scan/0.4913 - 1)^2
        + 0.5 (R_rand/232.47 - 1)^2 + 0.5 (R_scan/240.91 - 1)^2
        + 0.25 sum_k (len_k/T6_k - 1)^2                     (k = 4, 3, 2, 1 greedy UAVs)
        + 1.0 [d_scan <= d_rand]                            (Scanline must beat random)

Detection weighs most (the paper's headline metric); our return's prior-reward part is the paper's
formula on our belief, so it is fitted at half weight; the four lengths share one unit of weight.

**Cost.** Each team flies ``--episodes`` seeded episodes (seeds ``0 ..``, the same starts for every
team and every point) as copies of one batched :class:`~sb3_mprs.envs.SearchEngine`, so a point is
six batched rollouts; the oracle (which needs the env) is flown through :func:`sb3_mprs.evaluate` in
``--final`` only.  Every point is appended to ``results/calibration/search.csv`` as it finishes, and
a rerun skips the points already there (resumable).

**Choice.** At 100 episodes the loss of neighbouring points differs by less than its noise (a
detection rate's standard error is about 0.02, an episode length's about 4 steps), so the
``confirm`` stage measures the 6 points of least loss again on 300 episodes (``confirm.csv``).
``--final`` flies each of them on 200 episodes with 95% CIs (the oracle too) and checks the issue's
goals (:func:`goals`); the default world is the confirmed point of least loss among those meeting
every goal, or of least loss if none does (:func:`choose`).  It is then tabled with CIs beside the
least-loss point, the best own-cell point, the paper-literal world and the hard world.

    python benchmarks/calibrate.py --stage coarse           # the coarse grid
    python benchmarks/calibrate.py --stage refine           # a finer grid around the best coarse point
    python benchmarks/calibrate.py --stage confirm          # the 6 best points again, 300 episodes: the default
    python benchmarks/calibrate.py --final                  # CIs of the chosen worlds, oracle included
    python benchmarks/calibrate.py --report                 # search.md (+ loss.png) from the CSV
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_mprs.baselines import GreedyBeliefPolicy, MixedTeamPolicy, OraclePolicy, RandomPolicy, ScanlinePolicy
from sb3_mprs.envs import SearchConfig, SearchEngine, hard_world, make_config
from sb3_mprs.envs.belief import sensor_footprint
from sb3_mprs.evaluation import bootstrap_ci, evaluate

OUT = Path(__file__).resolve().parents[1] / "results" / "calibration"

ANCHORS: dict[str, float] = {
    "random_detection": 0.4152,
    "random_return": 232.47,
    "scanline_detection": 0.4913,
    "scanline_return": 240.91,
    "scanline_return_std": 21.94,
    "length_4": 40.0,
    "length_3": 44.0,
    "length_2": 46.0,
    "length_1": 47.0,
}
"""The paper's 4v6 numbers (Sec. 4.2, Tables 3 and 6); ``length_k``: ``k`` trained UAVs, the rest random."""

WEIGHTS: dict[str, float] = {
    "random_detection": 1.0,
    "scanline_detection": 1.0,
    "random_return": 0.5,
    "scanline_return": 0.5,
    "length_4": 0.25,
    "length_3": 0.25,
    "length_2": 0.25,
    "length_1": 0.25,
}
"""Weights of the squared relative errors in :func:`loss` (``scanline_return_std`` is not fitted)."""

ORDER_PENALTY = 1.0
"""Added to the loss when Scanline does not beat random on detection."""

FOOTPRINTS: dict[str, tuple[float, float]] = {
    "own": (0.5, 0.2),
    "plus": (1.0, 0.3),
    "3x3": (1.0, 0.2),
    "3x3_strong": (2.0, 0.45),
}
"""Named footprints ``(sensor_lambda, p_min)``: the own cell only (today's default, the literal 1 km x 1 km
coverage); the own cell and its 4 edge neighbours at ``pD = 0.35``; the 3 x 3 block at ``pD = 0.35`` / ``0.23``
(edge / corner); the 3 x 3 block at ``0.58`` / ``0.47``."""

STAGES: dict[str, dict[str, Sequence[Any]]] = {
    "coarse": {
        "footprint": ("own", "plus", "3x3"),
        "outward_bias": (0.0, 0.25, 0.5, 0.75, 1.0),
        "eta_exist": (0.02, 0.05, 0.1, 0.2, 0.5),
    },
}
"""The grids; ``refine`` is built around the best coarse point (:func:`refine_grid`)."""

OPEN_FIELDS = ("outward_bias", "eta_exist", "sensor_lambda", "p_min")
"""The :class:`SearchConfig` fields the search sets (every other field keeps the scenario's Table 2 value)."""

TEAMS = ("random", "scanline", "greedy", "mixed_3", "mixed_2", "mixed_1")
"""The teams of one point: ``mixed_k`` is ``k`` greedy UAVs and ``4 - k`` random ones (``greedy`` is ``k = 4``)."""


def point_config(footprint: str, outward_bias: float, eta_exist: float, scenario: str = "4v6") -> SearchConfig:
    """The world of one grid point: the scenario (Table 2's values) with the three open parameters set."""
    sensor_lambda, p_min = FOOTPRINTS[footprint]
    return make_config(
        scenario, sensor_lambda=sensor_lambda, p_min=p_min, outward_bias=float(outward_bias), eta_exist=float(eta_exist)
    )


def team_policy(team: str, config: SearchConfig, seed: int) -> Any:
    """The heuristic team ``team`` (one of :data:`TEAMS`) for ``config``."""
    if team == "random":
        return RandomPolicy(config, seed=seed)
    if team == "scanline":  # the sweep the calibration was fitted with (results/calibration/), before the rings
        return ScanlinePolicy(config, pattern="rows")
    if team == "greedy":
        return GreedyBeliefPolicy(config)
    if team.startswith("mixed_"):
        return MixedTeamPolicy(GreedyBeliefPolicy(config), int(team.split("_")[1]), config, seed=seed)
    raise ValueError(f"unknown team {team!r}; choose one of {TEAMS}")


def rollout_batched(policy: Any, config: SearchConfig, n_episodes: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Fly ``n_episodes`` episodes (seeds ``seed ..``) at once, one copy of a batched engine each.

    Copy ``c`` seeded ``seed + c`` runs the episode that ``evaluate(..., seed=seed)`` runs as its episode
    ``c`` (same starts, same target moves and sensor noise for the same actions; a deterministic policy
    flies it identically).  The policy sees the copies still running only; a copy that has ended keeps
    being stepped (straight ahead, its rows ignored) until every copy has ended.

    :return: per-episode ``detection_rate``, ``global_return`` and ``episode_length``, arrays ``(n_episodes,)``
    """
    engine = SearchEngine(config, n_episodes)
    engine.seed(range(n_episodes), [seed + e for e in range(n_episodes)])
    engine.reset()
    n = config.n_uavs
    out = {key: np.zeros(n_episodes) for key in ("detection_rate", "global_return", "episode_length")}
    done = np.zeros(n_episodes, dtype=bool)
    actions = np.zeros((n_episodes, n), dtype=np.int64)
    while not done.all():
        live = np.flatnonzero(~done)
        local = engine.local_observations(live)
        actions[live] = np.asarray(policy.predict(local.reshape(len(live) * n, -1))[0]).reshape(len(live), n)
        step = engine.step(actions)
        ended = (step.terminated | step.truncated) & ~done
        for c in np.flatnonzero(ended).tolist():
            metrics = engine.episode_metrics(c)
            for key in out:
                out[key][c] = metrics[key]
        done |= ended
    return out


def loss(measured: dict[str, float]) -> float:
    """The calibration loss of one point (see the module docstring)."""
    total = sum(w * (measured[k] / ANCHORS[k] - 1.0) ** 2 for k, w in WEIGHTS.items())
    if measured["scanline_detection"] <= measured["random_detection"]:
        total += ORDER_PENALTY
    return float(total)


def measure_point(config: SearchConfig, n_episodes: int, seed: int = 0) -> dict[str, float]:
    """Every team of :data:`TEAMS` on ``config``: the means the loss reads (and the Scanline return std)."""
    row: dict[str, float] = {}
    for team in TEAMS:
        ep = rollout_batched(team_policy(team, config, seed), config, n_episodes, seed)
        row[f"{team}_detection"] = float(ep["detection_rate"].mean())
        row[f"{team}_return"] = float(ep["global_return"].mean())
        row[f"{team}_length"] = float(ep["episode_length"].mean())
        if team == "scanline":
            row["scanline_return_std"] = float(ep["global_return"].std(ddof=1))
    row["length_4"] = row["greedy_length"]
    for k in (3, 2, 1):
        row[f"length_{k}"] = row[f"mixed_{k}_length"]
    return row


# ------------------------------------------------------------------------------------------ the CSV
KEY = ("footprint", "outward_bias", "eta_exist")
COLUMNS = (
    "stage", *KEY, "sensor_lambda", "p_min", "footprint_cells", "n_episodes",
    *(f"{t}_{m}" for t in TEAMS for m in ("detection", "return", "length")), "scanline_return_std",
    "loss", "seconds",
)  # fmt: skip


def _key(footprint: str, outward_bias: float, eta_exist: float) -> tuple[str, str, str]:
    return footprint, f"{float(outward_bias):.4f}", f"{float(eta_exist):.4f}"


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The CSV's rows, numbers as floats (``[]`` when there is no file yet)."""
    if not path.exists():
        return []
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    for row in rows:
        for name, value in row.items():
            if name not in ("stage", "footprint"):
                row[name] = float(value)
    return rows


def run_grid(
    stage: str,
    points: Iterable[tuple[str, float, float]],
    path: Path,
    n_episodes: int,
    log: Callable[[str], None] = print,
) -> list[dict[str, Any]]:
    """Measure every point not yet in ``path`` and append it there as it finishes (resumable)."""
    done = {_key(r["footprint"], r["outward_bias"], r["eta_exist"]) for r in read_rows(path)}
    path.parent.mkdir(parents=True, exist_ok=True)
    new_rows = []
    for footprint, bias, eta in points:
        if _key(footprint, bias, eta) in done:
            continue
        config = point_config(footprint, bias, eta)
        start = time.perf_counter()
        measured = measure_point(config, n_episodes)
        row: dict[str, Any] = {
            "stage": stage, "footprint": footprint, "outward_bias": bias, "eta_exist": eta,
            "sensor_lambda": config.sensor_lambda, "p_min": config.p_min,
            "footprint_cells": len(sensor_footprint(config.sensor_lambda, config.p_max, config.p_min)[0]),
            "n_episodes": n_episodes, **{c: measured[c] for c in COLUMNS if c in measured},
            "loss": loss(measured), "seconds": time.perf_counter() - start,
        }  # fmt: skip
        fresh = not path.exists()
        with path.open("a", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=COLUMNS)
            if fresh:
                writer.writeheader()
            writer.writerow({c: (f"{row[c]:.6g}" if isinstance(row[c], float) else row[c]) for c in COLUMNS})
        done.add(_key(footprint, bias, eta))
        new_rows.append(row)
        log(
            f"{footprint:>10} b={bias:.3f} eta={eta:.3f}  random {row['random_detection']:.3f} scan "
            f"{row['scanline_detection']:.3f} greedy {row['greedy_detection']:.3f}  lengths "
            f"{row['greedy_length']:.0f}/{row['mixed_3_length']:.0f}/{row['mixed_2_length']:.0f}/"
            f"{row['mixed_1_length']:.0f}  loss {row['loss']:.4f}  ({row['seconds']:.1f} s)"
        )
    return new_rows


def best_row(rows: Sequence[dict[str, Any]], footprint: str | None = None) -> dict[str, Any]:
    """The row of least loss (of one footprint if given)."""
    pool = [r for r in rows if footprint is None or r["footprint"] == footprint]
    if not pool:
        raise ValueError(f"no rows{'' if footprint is None else f' for footprint {footprint!r}'} in the search")
    return min(pool, key=lambda r: r["loss"])


def refine_grid(rows: Sequence[dict[str, Any]]) -> list[tuple[str, float, float]]:
    """A finer grid around the best coarse point of each footprint within 2x of the best loss.

    Bias in steps of 0.05 within +-0.2 of the best (clipped to [0, 1]); ``eta_exist`` the best and its
    neighbours on a finer ladder.
    """
    coarse = [r for r in rows if r["stage"] == "coarse"]
    overall = best_row(coarse)["loss"]
    ladder = (0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3, 0.5)
    points: list[tuple[str, float, float]] = []
    for footprint in dict.fromkeys(r["footprint"] for r in coarse):
        best = best_row(coarse, footprint)
        if best["loss"] > 2.0 * overall:
            continue
        b0, e0 = best["outward_bias"], best["eta_exist"]
        biases = [round(b, 2) for b in np.arange(b0 - 0.2, b0 + 0.2001, 0.05) if -1e-9 <= b <= 1.0 + 1e-9]
        i = min(range(len(ladder)), key=lambda k: abs(ladder[k] - e0))
        etas = ladder[max(0, i - 1) : i + 2]
        points += [(footprint, abs(b), e) for b, e in itertools.product(biases, etas)]
    return points


# ------------------------------------------------------------------------------ final CIs and report
FINAL_TEAMS = ("random", "scanline", "greedy", "oracle", "mixed_3", "mixed_2", "mixed_1")


def final_table(config: SearchConfig, n_episodes: int, seed: int = 0) -> dict[str, dict[str, list[float]]]:
    """Mean and 95% bootstrap CI of detection, return and length for every team of :data:`FINAL_TEAMS`.

    The oracle is flown through :func:`sb3_mprs.evaluate` (it reads the env), the others batched; both
    use episode seeds ``seed .. seed + n_episodes - 1``.
    """
    table: dict[str, dict[str, list[float]]] = {}
    for team in FINAL_TEAMS:
        if team == "oracle":
            episodes = evaluate(OraclePolicy(config), config, n_episodes=n_episodes, seed=seed).episodes
            ep = {
                k: np.array([e[k] for e in episodes], dtype=float)
                for k in ("detection_rate", "global_return", "episode_length")
            }
        else:
            ep = rollout_batched(team_policy(team, config, seed), config, n_episodes, seed)
        table[team] = {}
        for key, values in ep.items():
            low, high = bootstrap_ci(values, seed=seed)
            table[team][key] = [float(values.mean()), low, high]
        table[team]["return_std"] = [float(ep["global_return"].std(ddof=1))]
    return table


def _fmt_ci(cell: Sequence[float], scale: float = 1.0, digits: int = 1) -> str:
    mean, low, high = (v * scale for v in cell)
    return f"{mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def anchors_markdown(worlds: dict[str, dict[str, Any]]) -> str:
    """Ours beside the paper's anchors, one column per world (``worlds``: name -> final_table + config)."""
    names = list(worlds)
    lines = ["| quantity | paper | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]

    def row(label: str, paper: str, cells: list[str]) -> None:
        lines.append(f"| {label} | {paper} | " + " | ".join(cells) + " |")

    t = {n: worlds[n]["table"] for n in names}
    row("random: detection %", "41.52", [_fmt_ci(t[n]["random"]["detection_rate"], 100) for n in names])
    row("random: return", "232.47", [_fmt_ci(t[n]["random"]["global_return"]) for n in names])
    row("Scanline: detection %", "49.13", [_fmt_ci(t[n]["scanline"]["detection_rate"], 100) for n in names])
    row("Scanline: return", "240.91", [_fmt_ci(t[n]["scanline"]["global_return"]) for n in names])
    row("Scanline: return std", "21.94 (training curve)",
        [f"{t[n]['scanline']['return_std'][0]:.1f} (episodes)" for n in names])  # fmt: skip
    row("greedy: detection %", "71.02 (MAPPO, trained)",
        [_fmt_ci(t[n]["greedy"]["detection_rate"], 100) for n in names])  # fmt: skip
    row("oracle: detection %", "78.89 (MPRS-MAPPO)", [_fmt_ci(t[n]["oracle"]["detection_rate"], 100) for n in names])
    for k, paper in ((4, 40), (3, 44), (2, 46), (1, 47)):
        team = "greedy" if k == 4 else f"mixed_{k}"
        row(f"length, {k} greedy + {4 - k} random", str(paper),
            [_fmt_ci(t[n][team]["episode_length"]) for n in names])  # fmt: skip
    for k, paper in ((3, "69.33"), (2, "59.49"), (1, "54.09")):
        row(f"detection %, {k} greedy + {4 - k} random", f"{paper} (trained)",
            [_fmt_ci(t[n][f"mixed_{k}"]["detection_rate"], 100) for n in names])  # fmt: skip
    return "\n".join(lines)


def goals(table: dict[str, dict[str, list[float]]]) -> dict[str, bool]:
    """The issue's goals for the calibrated 4v6 world, each met or not."""
    det = {team: table[team]["detection_rate"] for team in table}
    lengths = {4: table["greedy"], 3: table["mixed_3"], 2: table["mixed_2"], 1: table["mixed_1"]}

    def above(a: str, b: str) -> bool:  # non-overlapping 95% CIs, a above b
        return det[a][1] > det[b][2]

    return {
        "random detection in 36-47 %": 0.36 <= det["random"][0] <= 0.47,
        "Scanline detection in 44-54 %": 0.44 <= det["scanline"][0] <= 0.54,
        "Scanline above random": det["scanline"][0] > det["random"][0],
        "weak-team lengths within 10 steps of Table 6": all(
            abs(lengths[k]["episode_length"][0] - ANCHORS[f"length_{k}"]) <= 10.0 for k in lengths
        ),
        "oracle > greedy > Scanline (non-overlapping CIs)": above("oracle", "greedy") and above("greedy", "scanline"),
    }


def choose(candidates: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The default world: the confirmed point of least loss among those meeting every goal, else of least loss.

    :param candidates: ``{"point", "loss", "goals"}`` per confirmed point
    """
    meeting = [c for c in candidates if all(c["goals"].values())]
    return min(meeting or candidates, key=lambda c: c["loss"])


def candidates_markdown(candidates: Sequence[dict[str, Any]], chosen: dict[str, Any]) -> str:
    """The confirmed points: loss (300 episodes), goals met (200 episodes), the one chosen."""
    lines = ["| footprint | bias | eta | loss | goals met | missed | chosen |", "|---|---|---|---|---|---|---|"]
    for c in candidates:
        missed = [g for g, ok in c["goals"].items() if not ok]
        fp, b, e = c["point"]
        lines.append(f"| {fp} | {b:g} | {e:g} | {c['loss']:.4f} | {len(c['goals']) - len(missed)}/{len(c['goals'])} "
                     f"| {'; '.join(missed) or '-'} | {'**yes**' if c is chosen else ''} |")  # fmt: skip
    return "\n".join(lines)


def goals_markdown(worlds: dict[str, dict[str, Any]]) -> str:
    """Which goal each world meets (``worlds`` as in :func:`anchors_markdown`)."""
    names = list(worlds)
    lines = ["| goal | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for goal in next(iter(worlds.values()))["goals"]:
        lines.append(f"| {goal} | " + " | ".join("yes" if worlds[n]["goals"][goal] else "**no**" for n in names) + " |")
    return "\n".join(lines)


def search_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """Every point of the search, sorted by loss."""
    head = (
        "| stage | footprint | bias | eta | random det % | Scanline det % | greedy det % | random R | Scanline R "
        "| lengths 4/3/2/1 | loss | s |"
    )
    lines = [head, "|" + "---|" * 12]
    for r in sorted(rows, key=lambda r: r["loss"]):
        lines.append(
            f"| {r['stage']} | {r['footprint']} | {r['outward_bias']:.2f} | {r['eta_exist']:.3g} | "
            f"{100 * r['random_detection']:.1f} | {100 * r['scanline_detection']:.1f} | "
            f"{100 * r['greedy_detection']:.1f} | {r['random_return']:.0f} | {r['scanline_return']:.0f} | "
            f"{r['greedy_length']:.0f}/{r['mixed_3_length']:.0f}/{r['mixed_2_length']:.0f}/{r['mixed_1_length']:.0f} "
            f"| {r['loss']:.3f} | {r['seconds']:.0f} |"
        )
    return "\n".join(lines)


def loss_figure(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """Loss over (bias, eta) of the coarse grid, one panel per footprint (skipped without matplotlib)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - matplotlib is a dependency of the render extra
        return
    coarse = [r for r in rows if r["stage"] == "coarse"]
    footprints = list(dict.fromkeys(r["footprint"] for r in coarse))
    biases = sorted({r["outward_bias"] for r in coarse})
    etas = sorted({r["eta_exist"] for r in coarse})
    fig, axes = plt.subplots(1, len(footprints), figsize=(4 * len(footprints), 3.4), squeeze=False)
    for ax, fp in zip(axes[0], footprints, strict=True):
        grid = np.full((len(etas), len(biases)), np.nan)
        for r in coarse:
            if r["footprint"] == fp:
                grid[etas.index(r["eta_exist"]), biases.index(r["outward_bias"])] = math.log10(r["loss"])
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis_r")
        ax.set_xticks(range(len(biases)), [f"{b:g}" for b in biases])
        ax.set_yticks(range(len(etas)), [f"{e:g}" for e in etas])
        ax.set_xlabel("outward_bias")
        ax.set_ylabel("eta_exist")
        ax.set_title(f"footprint {fp}: log10 loss")
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stage", choices=("coarse", "refine", "confirm"))
    parser.add_argument("--confirm-top", type=int, default=6, help="points of least loss the confirm stage re-measures")
    parser.add_argument("--confirm-episodes", type=int, default=300)
    parser.add_argument("--episodes", type=int, default=100, help="episodes per team and point (seeds 0 ..)")
    parser.add_argument("--final", action="store_true", help="CIs of the chosen, the paper-literal and the hard world")
    parser.add_argument("--final-episodes", type=int, default=200)
    parser.add_argument("--report", action="store_true", help="write search.md and loss.png from the CSV")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    csv_path, confirm_path = args.out / "search.csv", args.out / "confirm.csv"
    if args.stage == "coarse":
        grid = STAGES["coarse"]
        run_grid("coarse", itertools.product(grid["footprint"], grid["outward_bias"], grid["eta_exist"]), csv_path,
                 args.episodes)  # fmt: skip
    elif args.stage == "refine":
        run_grid("refine", refine_grid(read_rows(csv_path)), csv_path, args.episodes)
    elif args.stage == "confirm":
        top = sorted(read_rows(csv_path), key=lambda r: r["loss"])[: args.confirm_top]
        points = [(r["footprint"], r["outward_bias"], r["eta_exist"]) for r in top]
        run_grid("confirm", points, confirm_path, args.confirm_episodes)
    if args.final:
        rows = read_rows(csv_path)
        confirmed = sorted(read_rows(confirm_path) or rows[:1], key=lambda r: r["loss"])
        candidates = []
        for r in confirmed:  # the goals of every confirmed point, on the final episodes
            table = final_table(point_config(r["footprint"], r["outward_bias"], r["eta_exist"]), args.final_episodes)
            candidates.append({"point": [r["footprint"], r["outward_bias"], r["eta_exist"]], "loss": r["loss"],
                               "goals": goals(table), "table": table})  # fmt: skip
            print("candidate", candidates[-1]["point"], f"loss {r['loss']:.4f}", json.dumps(candidates[-1]["goals"]),
                  flush=True)  # fmt: skip
        chosen = choose(candidates)
        own = best_row(rows, "own")
        worlds = {"calibrated (the default)": point_config(*chosen["point"])}
        if chosen is not candidates[0]:
            worlds["least loss"] = point_config(*candidates[0]["point"])
        worlds["best own-cell footprint"] = point_config("own", own["outward_bias"], own["eta_exist"])
        worlds["paper-literal (uniform, eta 0.05, own cell)"] = point_config("own", 0.0, 0.05)
        worlds["hard (the first default)"] = hard_world("4v6")
        result: dict[str, Any] = {}
        for name, config in worlds.items():
            start = time.perf_counter()
            table = final_table(config, args.final_episodes)
            result[name] = {
                "config": {k: getattr(config, k) for k in OPEN_FIELDS},
                "n_episodes": args.final_episodes, "table": table, "goals": goals(table),
                "seconds": time.perf_counter() - start,
            }  # fmt: skip
            print(name, json.dumps(result[name]["goals"]), f"({result[name]['seconds']:.0f} s)", flush=True)
        (args.out / "anchors.json").write_text(json.dumps(result, indent=1) + "\n")
        (args.out / "candidates.json").write_text(json.dumps(candidates, indent=1) + "\n")
        (args.out / "anchors.md").write_text(anchors_markdown(result) + "\n\n" + goals_markdown(result) + "\n\n"
                                             + candidates_markdown(candidates, chosen) + "\n")  # fmt: skip
    if args.report:
        rows = read_rows(csv_path)
        (args.out / "search.md").write_text(search_markdown(rows) + "\n")
        if confirm_path.exists():
            (args.out / "confirm.md").write_text(search_markdown(read_rows(confirm_path)) + "\n")
        loss_figure(rows, args.out / "loss.png")


if __name__ == "__main__":
    main()
