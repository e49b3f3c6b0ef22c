"""BenchMARL's QMIX, MASAC and MAPPO on our search world, scored with our ``evaluate``.

Trains each algorithm once for ``--agent-steps`` agent-steps (SB3's unit; BenchMARL's frames are
``agent_steps / n_uavs``) with BenchMARL's default hyperparameters, then prints detection rate and
global return (mean and 95% bootstrap CI over ``--episodes`` seeded evaluation episodes, the same
for every policy, beside the random policy) and the training wall time. Needs the optional extra
(``pip install sb3_mprs[benchmarl]``).

    python benchmarks/benchmarl_smoke.py --scenario 2v3 --agent-steps 50000
    python benchmarks/benchmarl_smoke.py --agent-steps 10000 --experiment off_policy_n_optimizer_steps=200
"""

from __future__ import annotations

import argparse
import ast
import logging
import time

import numpy as np
import torch

from sb3_mprs.baselines.benchmarl_bridge import BENCHMARL_ALGORITHMS, benchmarl_available, train_benchmarl
from sb3_mprs.evaluation import evaluate


def key_values(items: list[str]) -> dict:
    """``["lr=1e-4", "num_cells=[64, 64]"]`` -> ``{"lr": 1e-4, "num_cells": [64, 64]}``."""
    out = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep:
            raise SystemExit(f"expected key=value, got {item!r}")
        try:
            out[key] = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            out[key] = raw
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="2v3")
    parser.add_argument("--agent-steps", type=int, default=50_000)
    parser.add_argument("--algorithms", nargs="+", default=list(BENCHMARL_ALGORITHMS), choices=BENCHMARL_ALGORITHMS)
    parser.add_argument("--seed", type=int, default=0, help="training seed")
    parser.add_argument("--episodes", type=int, default=50, help="evaluation episodes")
    parser.add_argument("--eval-seed", type=int, default=10_000, help="first evaluation episode seed")
    parser.add_argument("--world", nargs="*", default=[], metavar="KEY=VALUE", help="SearchConfig overrides")
    parser.add_argument("--experiment", nargs="*", default=[], metavar="KEY=VALUE", help="ExperimentConfig overrides")
    parser.add_argument("--model", nargs="*", default=[], metavar="KEY=VALUE", help="MlpConfig overrides")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if benchmarl_available():  # imports torchrl, which sets its logger's level when imported
        logging.getLogger("torchrl").setLevel(logging.WARNING)  # its replay-buffer INFO lines
    world = key_values(args.world)
    scoring = {"n_episodes": args.episodes, "seed": args.eval_seed, **world}

    rng = np.random.default_rng(0)
    rnd = evaluate(lambda local: rng.integers(5, size=len(local)), args.scenario, **scoring)
    where = f"{args.scenario} {world}" if world else args.scenario
    print(
        f"{where}, {args.agent_steps} agent-steps, training seed {args.seed}, "
        f"{args.episodes} eval episodes from seed {args.eval_seed}"
    )
    print(f"{'policy':<8}{'agent-steps':>12}{'detection rate':>26}{'global return':>32}{'train s':>9}")
    print(f"{'random':<8}{'-':>12}{rnd.row('detection_rate'):>26}{rnd.row('global_return'):>32}{'-':>9}")
    for algorithm in args.algorithms:
        start = time.perf_counter()
        policy = train_benchmarl(
            algorithm,
            args.scenario,
            agent_steps=args.agent_steps,
            seed=args.seed,
            experiment_overrides=key_values(args.experiment),
            model_overrides=key_values(args.model),
            **world,
        )
        train_s = time.perf_counter() - start
        result = evaluate(policy, args.scenario, **scoring)
        print(
            f"{algorithm:<8}{policy.agent_steps:>12}{result.row('detection_rate'):>26}"
            f"{result.row('global_return'):>32}{train_s:>9.1f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
