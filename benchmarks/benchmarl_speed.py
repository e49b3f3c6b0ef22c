"""BenchMARL's agent-steps per second on the search world: the one-copy PettingZoo path against the batched env.

For each algorithm (QMIX, discrete MASAC) trains ``train_benchmarl`` on both env backends, in one process, one
after the other, and prints agent-steps per second (the run's agent-steps over its ``train_seconds``, which
count BenchMARL's ``Experiment`` from its construction to the end of training) and the ratio to the
PettingZoo path, in two modes:

- ``collection``: ``off_policy_n_optimizer_steps=1``, so nearly all the time is BenchMARL collecting frames
  (env steps and the policy's forward passes): what the env backend changes;
- ``training``: BenchMARL's defaults (1,000 optimiser steps per 6,000-frame batch), the runs of Table 3: the
  optimiser steps cost the same on either backend.

The PettingZoo path runs BenchMARL's default 10 env copies (a ``SerialEnv``); the batched env runs each of
``--batched-envs`` copies (``off_policy_n_envs_per_worker``). Needs the ``benchmarl`` extra; on a shared
machine the figures move with its load, so both paths run in the same process, back to back.

    python benchmarks/benchmarl_speed.py                       # 4v6, QMIX and MASAC
    python benchmarks/benchmarl_speed.py --algorithms qmix --batched-envs 10 50 100
"""

from __future__ import annotations

import argparse
import logging
import os
import time

import torch

from sb3_mprs.baselines.benchmarl_bridge import benchmarl_available, train_benchmarl

MODES = {"collection": {"off_policy_n_optimizer_steps": 1}, "training": {}}
"""Mode -> the ``ExperimentConfig`` overrides it runs with."""


def measure(algorithm: str, scenario: str, agent_steps: int, backend: str, n_envs: int, overrides: dict) -> float:
    """Agent-steps per second of one ``train_benchmarl`` run (its agent-steps over its ``train_seconds``)."""
    experiment = {**overrides, "off_policy_n_envs_per_worker": n_envs}
    policy = train_benchmarl(
        algorithm, scenario, agent_steps=agent_steps, seed=0, env_backend=backend, experiment_overrides=experiment
    )
    return policy.agent_steps / policy.train_seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="4v6")
    parser.add_argument("--algorithms", nargs="+", default=["qmix", "masac"], choices=["qmix", "masac"])
    parser.add_argument("--modes", nargs="+", default=list(MODES), choices=list(MODES))
    parser.add_argument("--batched-envs", nargs="+", type=int, default=[10, 60], help="copies of the batched env")
    parser.add_argument("--collection-agent-steps", type=int, default=48_000, help="budget of a collection run")
    parser.add_argument("--training-agent-steps", type=int, default=24_000, help="budget of a training run")
    args = parser.parse_args()
    if not benchmarl_available():
        raise SystemExit("needs the benchmarl extra (pip install 'sb3_mprs[benchmarl]')")
    torch.set_num_threads(1)
    logging.getLogger("torchrl").setLevel(logging.WARNING)
    print(
        f"{args.scenario}, torch threads {torch.get_num_threads()}, {os.cpu_count()} CPUs, "
        f"load average {os.getloadavg()[0]:.1f} at the start, {time.strftime('%Y-%m-%d %H:%M:%S')}"
    )
    rows = []
    for mode in args.modes:
        steps = args.collection_agent_steps if mode == "collection" else args.training_agent_steps
        for algorithm in args.algorithms:
            old = measure(algorithm, args.scenario, steps, "pettingzoo", 10, MODES[mode])
            rows.append((mode, algorithm, "pettingzoo", 10, steps, old, 1.0))
            for n_envs in args.batched_envs:
                new = measure(algorithm, args.scenario, steps, "batched", n_envs, MODES[mode])
                rows.append((mode, algorithm, "batched", n_envs, steps, new, new / old))
            for row in rows[-1 - len(args.batched_envs) :]:
                print(f"{row[0]:<11}{row[1]:<7}{row[2]:<11}{row[3]:>5} envs {row[4]:>7} agent-steps "
                      f"{row[5]:>8.0f} agent-steps/s  x{row[6]:.2f}", flush=True)  # fmt: skip
    print(f"\nload average {os.getloadavg()[0]:.1f} at the end\n")
    print("| mode | algorithm | env | envs | agent-steps | agent-steps/s | vs PettingZoo |")
    print("|---|---|---|---:|---:|---:|---:|")
    for mode, algorithm, backend, n_envs, steps, speed, ratio in rows:
        print(f"| {mode} | {algorithm} | {backend} | {n_envs} | {steps} | {speed:.0f} | {ratio:.2f}x |")


if __name__ == "__main__":
    main()
