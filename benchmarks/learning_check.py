"""Does MPRSPPO learn here, and which options help?  Train configurations, score each with ``evaluate``.

Each configuration is trained ``--seeds`` times for ``--timesteps`` agent-steps on a scenario
and scored over ``--episodes`` seeded evaluation episodes (the same for every configuration),
beside the random policy.  Prints one line per configuration: detection rate and global return
(mean and 95% bootstrap CI over all evaluation episodes of all seeds) and the training wall time.

    python benchmarks/learning_check.py --scenario 2v3 --timesteps 100000 --configs none mprs
    python benchmarks/learning_check.py --configs none none:n_steps=512 none:normalize_advantage=False

A configuration is a preset name, optionally followed by ``:key=value,...`` overrides of
MPRSPPO arguments (``n_steps``, ``learning_rate``, ``ent_coef``, ``normalize_advantage``,
``value_norm``) or ShapingConfig fields (``warmup_rollouts``, ``advantage``, ``scale``, ``eta``...).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import time

import numpy as np
import torch

from sb3_mprs import MPRSPPO, make_vec_env
from sb3_mprs.evaluation import evaluate, summarise
from sb3_mprs.shaping.config import ShapingConfig, resolve_preset

SHAPING_FIELDS = {f.name for f in dataclasses.fields(ShapingConfig)}


def parse(spec: str) -> tuple[ShapingConfig, bool | None, dict]:
    preset, _, rest = spec.partition(":")
    shaping, critic = resolve_preset(preset)
    algo: dict = {}
    shaping_over: dict = {}
    for item in filter(None, rest.split(",")):
        key, _, raw = item.partition("=")
        value = ast.literal_eval(raw) if raw not in ("shaped", "base") else raw
        (shaping_over if key in SHAPING_FIELDS else algo)[key] = value
    return shaping.replace(**shaping_over), critic, algo


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="2v3")
    parser.add_argument("--timesteps", type=int, default=100_000)
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--configs", nargs="+", default=["none", "mprs"])
    args = parser.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    rnd = evaluate(lambda local: rng.integers(5, size=len(local)), args.scenario, n_episodes=args.episodes, seed=10_000)
    print(f"{args.scenario}, {args.timesteps} agent-steps x {args.seeds} seeds, {args.episodes} eval episodes each")
    print(f"{'config':<44}{'detection rate':>26}{'global return':>30}{'train s':>9}")
    print(f"{'random':<44}{rnd.row('detection_rate'):>26}{rnd.row('global_return'):>30}{'-':>9}")
    for spec in args.configs:
        shaping, critic, algo = parse(spec)
        episodes, wall = [], 0.0
        for seed in range(args.seeds):
            env = make_vec_env(args.scenario, n_envs=8, seed=seed)
            model = MPRSPPO("MlpPolicy", env, shaping=shaping, centralised_critic=critic, seed=seed, **algo)
            start = time.perf_counter()
            model.learn(args.timesteps)
            wall += time.perf_counter() - start
            episodes += evaluate(model, args.scenario, n_episodes=args.episodes, seed=10_000).episodes
        res = summarise(episodes)
        d, r = res["detection_rate"], res["global_return"]
        det = f"{d['mean']:.3f} [{d['ci_low']:.3f}, {d['ci_high']:.3f}]"
        ret = f"{r['mean']:.1f} [{r['ci_low']:.1f}, {r['ci_high']:.1f}]"
        print(f"{spec:<44}{det:>26}{ret:>30}{wall:>9.0f}", flush=True)


if __name__ == "__main__":
    main()
