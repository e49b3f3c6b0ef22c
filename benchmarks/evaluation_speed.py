"""Evaluation one episode at a time against many at once (``evaluate``'s ``n_envs``), in one run: speed and rows.

For each model (``--models``: run folders' ``model.zip``; without any, one 4v6 MAPPO model trained here for
``--timesteps`` agent-steps), evaluates ``--episodes`` episodes from seed 10,000 both ways, with one torch
thread, and prints each one's seconds, the ratio, and whether the per-episode rows are the same:

    python benchmarks/evaluation_speed.py [--models results/.../model.zip ...] [--episodes 50] [--timesteps 8192]

Compare only the ratios of one run: the machine is shared and its speed varies between days.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from sb3_mprs import MPRSPPO, make_vec_env
from sb3_mprs.envs import make_config
from sb3_mprs.evaluation import evaluate
from sb3_mprs.experiments import methods
from sb3_mprs.experiments.spec import RunSpec


def models(paths: list[str], timesteps: int):
    """``(name, model, world)`` of each model file (the world from its run's ``spec.json``), or one trained here."""
    if not paths:
        config = make_config("4v6")
        model = MPRSPPO("MlpPolicy", make_vec_env(config, n_envs=8, seed=0), shaping="none", seed=0)
        yield f"MAPPO 4v6 trained {timesteps} agent-steps here", model.learn(timesteps), config
    for path in paths:
        spec = RunSpec.from_dict(json.loads((Path(path).parent / "spec.json").read_text()))
        yield path, methods.load_model(path), spec.search_config()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="*", default=[])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--timesteps", type=int, default=8192)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"{'model':<70} {'one at a time':>14} {'together':>9} {'ratio':>6}  same rows")
    for name, model, config in models(args.models, args.timesteps):
        start = time.perf_counter()
        one = evaluate(model, config, n_episodes=args.episodes, seed=10_000, n_envs=1)
        alone = time.perf_counter() - start
        start = time.perf_counter()
        together = evaluate(model, config, n_episodes=args.episodes, seed=10_000)
        batched = time.perf_counter() - start
        same = one.episodes == together.episodes
        print(f"{name[-70:]:<70} {alone:>13.1f}s {batched:>8.1f}s {alone / batched:>6.1f}  {same}")


if __name__ == "__main__":
    main()
