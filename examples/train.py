"""Train MPRS-MAPPO on a search scenario, save the model, score it, and render one episode.

    python examples/train.py                           # 4v6, 200k agent-steps, preset "mprs"
    python examples/train.py --timesteps 2000000 --preset none --out-dir outputs/mappo_4v6

Writes under ``--out-dir``: ``model.zip``, SB3 logs (``progress.csv`` and TensorBoard events),
``episode.gif`` and ``trajectory.png`` of one evaluation episode, and prints the evaluation
summary (detection rate, global return, episode length with 95% bootstrap CIs).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from dataclasses import dataclass
from pathlib import Path

import torch
from stable_baselines3.common.logger import configure

from sb3_mprs import MPRSPPO, make_vec_env
from sb3_mprs.evaluation import evaluate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from evaluate_and_render import render_model  # noqa: E402  (the sibling example)


@dataclass
class Args:
    scenario: str = "4v6"
    """scenario name: 2v3, 4v6, 6v9 or field"""
    preset: str = "mprs"
    """shaping preset: mprs, no_warmup, fixed, edge, pmax, pcov, none (MAPPO), ippo"""
    timesteps: int = 200_000
    """training budget in agent-steps (one step of one UAV)"""
    n_envs: int = 8
    """parallel copies of the world (each holds every UAV)"""
    seed: int = 0
    """seed of the training run (evaluation episodes are seeded from 10_000)"""
    eval_episodes: int = 50
    """evaluation episodes after training"""
    out_dir: str = "outputs/train"
    """where the model, logs, GIF and PNG go"""


def parse_args() -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in dataclasses.fields(Args):
        parser.add_argument(f"--{f.name.replace('_', '-')}", type=type(f.default), default=f.default)
    return Args(**vars(parser.parse_args()))


def main(args: Args | None = None) -> dict:
    args = args or parse_args()
    torch.set_num_threads(1)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    env = make_vec_env(args.scenario, n_envs=args.n_envs, seed=args.seed)
    model = MPRSPPO("MlpPolicy", env, shaping=args.preset, seed=args.seed, verbose=0)
    model.set_logger(configure(str(out), ["stdout", "csv", "tensorboard"]))
    model.learn(args.timesteps, progress_bar=False)
    model.save(out / "model.zip")
    result = evaluate(model, args.scenario, n_episodes=args.eval_episodes, seed=10_000)
    print(f"\n{args.preset} on {args.scenario} after {args.timesteps} agent-steps, {args.eval_episodes} episodes:")
    for metric in ("detection_rate", "global_return", "episode_length"):
        print(f"  {metric:<16} {result.row(metric)}")
    print(f"  fusion weights   {model.fusion_weights()}")

    metrics = render_model(model, args.scenario, out, seed=10_000)
    print(f"rendered episode: detection rate {metrics['detection_rate']:.2f}; files in {out}/")
    return result.summary


if __name__ == "__main__":
    main()
