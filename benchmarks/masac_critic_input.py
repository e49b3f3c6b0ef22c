"""Discrete MASAC (BenchMARL) with a chosen critic input, scored as the experiment runner scores a run.

Trains ``train_benchmarl("masac", ...)`` with ``--critic-input`` (``state``: the global state, the runs of
Table 3 so far; ``observations``: the agents' local observations; ``augmented``: the global state followed by
every UAV's local observation), evaluating every ``--eval-every`` agent-steps on ``--eval-episodes`` episodes
and at the end on ``--final-episodes`` episodes, all seeded from ``--eval-seed`` (the runner's protocol:
``eval_every=150000``, 50 episodes, a final 200, seed 10000), beside the random team on the same final
episodes (seeded as the runner seeds the random method's run 0). Writes ``curve.csv`` and ``final.json`` to
``--out`` (with ``--keep-benchmarl``, BenchMARL's own CSV logs, e.g. the critic's loss and the policy's
entropy, and its checkpoint under ``OUT/benchmarl``) and prints the final rows and whether MASAC's CI lies
above the random team's.

    python benchmarks/masac_critic_input.py --critic-input observations --agent-steps 1000000 \\
        --experiment lr=0.0003 --algorithm alpha_init=0.05 --out results-scratch/masac_obs
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import time
from pathlib import Path

import torch

from sb3_mprs.baselines import RandomPolicy
from sb3_mprs.baselines.benchmarl_bridge import benchmarl_available, train_benchmarl
from sb3_mprs.baselines.benchmarl_bridge.options import CRITIC_INPUTS
from sb3_mprs.evaluation import evaluate
from sb3_mprs.experiments.overrides import parse_overrides


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="4v6")
    parser.add_argument("--critic-input", default="observations", choices=CRITIC_INPUTS)
    parser.add_argument("--agent-steps", type=int, default=1_000_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-every", type=int, default=150_000)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--final-episodes", type=int, default=200)
    parser.add_argument("--eval-seed", type=int, default=10_000)
    parser.add_argument("--experiment", nargs="*", default=[], metavar="KEY=VALUE", help="ExperimentConfig fields")
    parser.add_argument("--algorithm", nargs="*", default=[], metavar="KEY=VALUE", help="MasacConfig fields")
    parser.add_argument("--reward-scale", type=float, default=1.0)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--keep-benchmarl", action="store_true", help="keep BenchMARL's CSV logs and checkpoint under OUT/benchmarl"
    )
    args = parser.parse_args()
    if not benchmarl_available():
        raise SystemExit("needs the benchmarl extra (pip install 'sb3_mprs[benchmarl]')")
    torch.set_num_threads(1)
    logging.getLogger("torchrl").setLevel(logging.WARNING)
    args.out.mkdir(parents=True, exist_ok=True)
    curve_path = args.out / "curve.csv"
    fields = ["agent_steps", "n_episodes", "detection_rate", "ci_low", "ci_high", "global_return", "seconds"]
    with curve_path.open("w", newline="") as f:
        csv.writer(f).writerow(fields)
    start = time.perf_counter()

    def on_eval(policy: object, agent_steps: int) -> None:
        s = evaluate(policy, args.scenario, n_episodes=args.eval_episodes, seed=args.eval_seed).summary
        d = s["detection_rate"]
        row = [agent_steps, args.eval_episodes, d["mean"], d["ci_low"], d["ci_high"], s["global_return"]["mean"]]
        with curve_path.open("a", newline="") as f:
            csv.writer(f).writerow([*row, round(time.perf_counter() - start, 1)])
        print(
            f"{agent_steps:>9} agent-steps: detection {d['mean']:.3f} [{d['ci_low']:.3f}, {d['ci_high']:.3f}]",
            flush=True,
        )

    policy = train_benchmarl(
        "masac",
        args.scenario,
        agent_steps=args.agent_steps,
        seed=args.seed,
        experiment_overrides=parse_overrides(args.experiment, "--experiment"),
        algorithm_overrides=parse_overrides(args.algorithm, "--algorithm"),
        reward_scale=args.reward_scale,
        critic_input=args.critic_input,
        on_eval=on_eval,
        eval_every=args.eval_every,
        save_dir=args.out / "benchmarl" if args.keep_benchmarl else None,
    )
    final = evaluate(policy, args.scenario, n_episodes=args.final_episodes, seed=args.eval_seed)
    rnd = evaluate(
        RandomPolicy(args.scenario, seed=0), args.scenario, n_episodes=args.final_episodes, seed=args.eval_seed
    )
    m, r = final.summary["detection_rate"], rnd.summary["detection_rate"]
    report = {
        "command": vars(args) | {"out": str(args.out)},
        "agent_steps": policy.agent_steps,
        "train_seconds": policy.train_seconds,
        "masac": final.summary,
        "random": rnd.summary,
        "above_random_non_overlapping": m["ci_low"] > r["ci_high"],
    }
    (args.out / "final.json").write_text(json.dumps(report, indent=2, default=str) + "\n", encoding="utf-8")
    print(f"MASAC ({args.critic_input}) {policy.agent_steps} agent-steps: detection {final.row('detection_rate')}")
    print(f"random team, same {args.final_episodes} episodes: detection {rnd.row('detection_rate')}")
    print(f"above random with non-overlapping 95% CIs: {report['above_random_non_overlapping']}")


if __name__ == "__main__":
    main()
