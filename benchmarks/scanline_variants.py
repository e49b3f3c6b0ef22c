"""Scanline's variants beside the random team, in one run: detection rate with 95% CIs (issue 27, item 4).

For each scenario, every policy flies the same seeded episodes (``--seed``, ``--seed + 1``, ...; the
tables' final evaluation is ``--seed 10000 --episodes 200``) through :func:`sb3_mprs.evaluate`, and
the script prints a Markdown table with

- the detection rate, mean [95% percentile bootstrap CI over episodes], and the episode length;
- the paired difference to the random team of ``--random-seed`` (the same episodes, the per-episode
  difference of detection rates, mean [95% bootstrap CI]);
- whether the variant's CI lies above the random team's (``non-overlapping``).

Variants (``--variants``, default all): ``rows`` (the sweep before 0.2: one strip of rows per UAV,
one-cell lanes), ``rings-inset0`` .. ``rings-inset3`` (concentric rings one footprint apart, the
outermost ``k`` cells in from the edge; ``rings-inset2`` is the default for the 3 x 3 footprint),
plus the random team (``RandomPolicy(seed=random_seed)``) and, with ``--random-seeds``, the mean
of several random teams as Table 3 reports it.

    python benchmarks/scanline_variants.py                                   # the tables' 200 episodes
    python benchmarks/scanline_variants.py --seed 0 --episodes 400           # a development set
    python benchmarks/scanline_variants.py --scenarios 4v6 --variants rows rings-inset2
    python benchmarks/scanline_variants.py --diagnose --scenarios 4v6      # why: timing, edge, start

``--diagnose`` prints, instead, what the baselines page reads the causes from, for rows, rings, random and
the oracle on the same episodes: the share of targets found and escaped by step 10 / 20 / 30 and in all;
the share of the map's cells in some UAV's footprint by those steps; the detection rate by the inset of
a target's start cell (its distance to the nearest edge); each Scanline UAV's lap and the steps it
takes to join its route (median and 90th percentile).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from sb3_mprs import evaluate
from sb3_mprs.baselines import OraclePolicy, RandomPolicy, ScanlinePolicy
from sb3_mprs.baselines.heuristics.rings import cycle_states
from sb3_mprs.envs import UAVSearchEnv
from sb3_mprs.envs.kinematics import N_HEADINGS
from sb3_mprs.evaluation import bootstrap_ci
from sb3_mprs.rollout import run_episode

STEPS = (10, 20, 30)
"""The steps at which ``--diagnose`` reports finds, escapes and the map seen."""

VARIANTS: dict[str, dict[str, Any]] = {
    "rows": {"pattern": "rows"},
    **{f"rings-inset{k}": {"pattern": "rings", "inset": k} for k in range(4)},
}
"""Variant name -> ``ScanlinePolicy`` keyword arguments."""


def _fmt(mean: float, low: float, high: float) -> str:
    return f"{100 * mean:.1f} [{100 * low:.1f}, {100 * high:.1f}]"


def diagnose(scenario: str, n_episodes: int, seed: int) -> None:
    """Print the diagnostics of ``--diagnose`` for one scenario (see the module docstring)."""
    policies: dict[str, Any] = {
        "Scanline rows": ScanlinePolicy(scenario, pattern="rows"),
        "Scanline rings": ScanlinePolicy(scenario),
        "random (seed 0)": RandomPolicy(scenario, seed=0),
        "oracle": OraclePolicy(scenario),
    }
    env = UAVSearchEnv(scenario)
    g, nt = env.config.grid_size, env.config.n_targets
    print(f"\n{scenario}, episodes {seed}..{seed + n_episodes - 1}\n")
    print("| policy | found by " + " / ".join(map(str, STEPS)) + " / all | escaped by the same | map seen by the same "
          "| detection by start inset 0, 1, 2, ... |")  # fmt: skip
    print("|---|---|---|---|---|")
    for name, policy in policies.items():
        found_at, escaped_at, seen_at, by_inset = [], [], np.zeros(len(STEPS)), {}
        joins: list[int] = []
        routes = [{s for s, _ in cycle_states(r, g) or []} for r in getattr(policy, "routes", [])]
        for e in range(n_episodes):
            frames: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

            def record(env: UAVSearchEnv, frames: list = frames) -> None:
                frames.append((env.uav_positions.copy(), env.uav_headings.copy(), env.target_active.copy()))

            run_episode(env, policy, seed + e, on_step=record)
            metrics = env.episode_metrics()
            first = np.array(metrics["first_detection_steps"])
            found_at += first[first >= 0].tolist()
            active = np.array([f[2] for f in frames])  # (T + 1, n_t)
            lost = ~active & (first < 0)[None, :]
            escaped_at += [int(np.argmax(lost[:, j])) for j in range(nt) if lost[:, j].any()]
            seen = np.zeros((g, g), dtype=bool)
            for t, (pos, _, _) in enumerate(frames[1:], start=1):
                for x, y in pos:
                    seen[max(0, x - 1) : x + 2, max(0, y - 1) : y + 2] = True  # the 3 x 3 footprint
                if t in STEPS:
                    seen_at[STEPS.index(t)] += seen.mean()
            for t in STEPS:  # an episode that ended early keeps what it had seen
                if t >= len(frames):
                    seen_at[STEPS.index(t)] += seen.mean()
            starts = np.asarray(env.target_starts)
            inset = np.minimum(starts, g - 1 - starts).min(axis=1)
            for j in range(nt):
                by_inset.setdefault(int(inset[j]), []).append(first[j] >= 0)
            for k, route in enumerate(routes):
                states = [(int(p[k, 0]) * g + int(p[k, 1])) * N_HEADINGS + int(h[k]) for p, h, _ in frames]
                joins += [t for t, s in enumerate(states) if s in route][:1]
        total = n_episodes * nt
        found = " / ".join(f"{100 * np.sum(np.array(found_at) <= t) / total:.1f}" for t in STEPS)
        escaped = " / ".join(f"{100 * np.sum(np.array(escaped_at) <= t) / total:.1f}" for t in STEPS)
        inset_row = ", ".join(f"{np.mean(by_inset[i]):.2f}" for i in sorted(by_inset))
        map_seen = " / ".join(f"{100 * v / n_episodes:.0f}" for v in seen_at)
        found += f" / {100 * len(found_at) / total:.1f}"
        escaped += f" / {100 * len(escaped_at) / total:.1f}"
        print(f"| {name} | {found} | {escaped} | {map_seen} | {inset_row} |")
        if routes:
            laps = [len(r) for r in policy.routes]
            print(f"|  | laps {laps}; joins its route after a median {np.median(joins):.0f} steps "
                  f"(90%: {np.percentile(joins, 90):.0f}) | | | |")  # fmt: skip
    counts = [len(by_inset[i]) for i in sorted(by_inset)]
    print(f"\ntargets per start inset: {counts}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=["2v3", "4v6", "6v9"])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=10_000, help="first episode seed (the tables': 10000)")
    parser.add_argument("--random-seed", type=int, default=0, help="seed of the random team compared against")
    parser.add_argument("--random-seeds", type=int, default=1, help="random teams 0..k-1 for the mean row")
    parser.add_argument("--diagnose", action="store_true", help="print the causes' measurements instead")
    args = parser.parse_args()
    if args.diagnose:
        for scenario in args.scenarios:
            diagnose(scenario, args.episodes, args.seed)
        return

    print(f"episodes {args.seed}..{args.seed + args.episodes - 1}, deterministic actions; detection rate in %\n")
    print("| scenario | policy | detection rate | episode length | minus random (paired) | CI above random's |")
    print("|---|---|---|---|---|---|")
    for scenario in args.scenarios:
        start = time.perf_counter()
        base = evaluate(RandomPolicy(scenario, seed=args.random_seed), scenario, args.episodes, seed=args.seed)
        base_rates = np.array([e["detection_rate"] for e in base.episodes])
        b = base.summary["detection_rate"]
        length = base.summary["episode_length"]["mean"]
        print(f"| {scenario} | random (seed {args.random_seed}) | {_fmt(b['mean'], b['ci_low'], b['ci_high'])} "
              f"| {length:.1f} | — | — |")  # fmt: skip
        if args.random_seeds > 1:
            means = [base_rates.mean()] + [
                evaluate(RandomPolicy(scenario, seed=s), scenario, args.episodes, seed=args.seed).summary[
                    "detection_rate"
                ]["mean"]
                for s in range(1, args.random_seeds)
            ]
            low, high = bootstrap_ci(np.array(means))
            print(f"| {scenario} | random, mean of seeds 0..{args.random_seeds - 1} "
                  f"| {_fmt(float(np.mean(means)), low, high)} (CI over seeds) | — | — | — |")  # fmt: skip
        for name in args.variants:
            result = evaluate(ScanlinePolicy(scenario, **VARIANTS[name]), scenario, args.episodes, seed=args.seed)
            s = result.summary["detection_rate"]
            rates = np.array([e["detection_rate"] for e in result.episodes])
            d_low, d_high = bootstrap_ci(rates - base_rates)
            above = "yes" if s["ci_low"] > b["ci_high"] else "no"
            print(
                f"| {scenario} | Scanline {name} | {_fmt(s['mean'], s['ci_low'], s['ci_high'])} "
                f"| {result.summary['episode_length']['mean']:.1f} "
                f"| {_fmt(float((rates - base_rates).mean()), d_low, d_high)} | {above} |"
            )
        print(f"<!-- {scenario}: {time.perf_counter() - start:.0f} s -->")


if __name__ == "__main__":
    main()
