"""Throughput of the search world: agent-steps/s, raw and through SuperSuit's flattening.

Prints, in one run, agent-steps per second for the 2v3, 4v6 and 6v9 scenarios

- raw: the PettingZoo ParallelEnv stepped with random actions (resets included);
- flattened: ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` (8 copies, one process),

beside PettingZoo's MPE ``simple_spread_v4`` (package mpe2, 3 agents) through the same
flattening, and the ratio of each figure to that reference.

    python benchmarks/env_throughput.py [--seconds 3]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
import supersuit as ss
import torch

from sb3_mprs.envs import parallel_env


def raw_rate(make: Callable, seconds: float) -> float:
    env = make()
    rng = np.random.default_rng(0)
    agent_steps, episode = 0, 0
    env.reset(seed=0)
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        if not env.agents:
            episode += 1
            env.reset(seed=episode)
        n = env.action_space(env.agents[0]).n
        actions = {a: int(rng.integers(n)) for a in env.agents}
        env.step(actions)
        agent_steps += len(actions)
    return agent_steps / (time.perf_counter() - start)


def flattened_rate(make: Callable, seconds: float, n_copies: int = 8) -> float:
    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(make()), n_copies, num_cpus=1, base_class="gymnasium")
    rng = np.random.default_rng(0)
    vec.reset(seed=0)
    n_actions = vec.action_space.n
    agent_steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        vec.step(rng.integers(n_actions, size=vec.num_envs))
        agent_steps += vec.num_envs
    rate = agent_steps / (time.perf_counter() - start)
    vec.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="measuring time per figure")
    args = parser.parse_args()
    torch.set_num_threads(1)
    from mpe2 import simple_spread_v4

    def spread():
        return simple_spread_v4.parallel_env(max_cycles=25)

    reference = flattened_rate(spread, args.seconds)
    print(f"{'env':<28}{'agent-steps/s':>15}{'ratio to ref':>14}")
    print(f"{'simple_spread_v4 flattened':<28}{reference:>15,.0f}{1.0:>14.2f}   (reference)")
    for scenario in ("2v3", "4v6", "6v9"):
        for label, fn in (("raw", raw_rate), ("flattened", flattened_rate)):
            rate = fn(lambda s=scenario: parallel_env(s), args.seconds)
            print(f"{scenario + ' ' + label:<28}{rate:>15,.0f}{rate / reference:>14.2f}")


if __name__ == "__main__":
    main()
