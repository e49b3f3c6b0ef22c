"""Print a table of every baseline on a scenario: random, Scanline, greedy belief planner, and learned models.

    python examples/compare_baselines.py                        # 4v6, 100 episodes
    python examples/compare_baselines.py --models outputs/train/model.zip --episodes 50

Learned models are read from ``--models`` (``MPRSPPO`` zips, e.g. from ``examples/train.py``);
paths that do not exist are skipped with a note.  Every policy plays the same seeded episodes;
each cell is the mean with its 95% bootstrap confidence interval.
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import torch

from sb3_mprs import MPRSPPO
from sb3_mprs.baselines import GreedyBeliefPolicy, RandomPolicy, ScanlinePolicy
from sb3_mprs.evaluation import EvaluationResult, evaluate

COLUMNS = ("detection_rate", "global_return", "episode_length")


@dataclass
class Args:
    scenario: str = "4v6"
    """scenario name"""
    episodes: int = 100
    """evaluation episodes per policy (seeds seed .. seed + episodes - 1)"""
    seed: int = 0
    """first episode seed"""
    models: list[str] = field(default_factory=list)
    """saved MPRSPPO models to include"""


def parse_args(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in dataclasses.fields(Args):
        if f.name == "models":
            parser.add_argument("--models", nargs="*", default=[])
        else:
            parser.add_argument(f"--{f.name}", type=type(f.default), default=f.default)
    return Args(**vars(parser.parse_args(argv)))


def compare(args: Args) -> dict[str, EvaluationResult]:
    torch.set_num_threads(1)
    policies: dict[str, object] = {
        "random": RandomPolicy(args.scenario, seed=args.seed),
        "scanline": ScanlinePolicy(args.scenario),
        "greedy belief": GreedyBeliefPolicy(args.scenario),
    }
    for path in args.models:
        if Path(path).exists():
            policies[f"MPRSPPO {Path(path).stem}"] = MPRSPPO.load(path, device="cpu")
        else:
            print(f"(skipping {path}: not found)")
    return {
        name: evaluate(policy, args.scenario, n_episodes=args.episodes, seed=args.seed)
        for name, policy in policies.items()
    }


def main(argv: list[str] | None = None) -> dict[str, EvaluationResult]:
    args = parse_args(argv)
    results = compare(args)
    print(f"{args.scenario}, {args.episodes} episodes (seeds {args.seed}..{args.seed + args.episodes - 1})")
    print(f"| policy | {' | '.join(COLUMNS)} |")
    print(f"|---|{'---|' * len(COLUMNS)}")
    for name, res in results.items():
        print(f"| {name} | {' | '.join(res.row(c) for c in COLUMNS)} |")
    return results


if __name__ == "__main__":
    main()
