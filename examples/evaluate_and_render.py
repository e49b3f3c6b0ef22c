"""Load a saved MPRSPPO model, score it, and render one of its episodes to a GIF and a trajectory still.

    python examples/train.py --out-dir outputs/train           # makes outputs/train/model.zip
    python examples/evaluate_and_render.py --model outputs/train/model.zip --scenario 4v6

Each UAV acts on its own ``"local"`` observation only (the ``"state"`` entry, which only the
critic reads, is zeroed).  Writes ``episode.gif`` and ``trajectory.png`` under ``--out-dir``.
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from sb3_mprs import MPRSPPO
from sb3_mprs.envs import parallel_env
from sb3_mprs.envs.render import record_episode
from sb3_mprs.evaluation import EvaluationResult, evaluate


@dataclass
class Args:
    model: str = "outputs/train/model.zip"
    """path of a model saved by MPRSPPO.save"""
    scenario: str = "4v6"
    """scenario the model was trained on"""
    episodes: int = 50
    """evaluation episodes (seeds seed .. seed + episodes - 1)"""
    seed: int = 10_000
    """first evaluation seed; the rendered episode uses it too"""
    out_dir: str = "outputs/evaluate_and_render"
    """where episode.gif and trajectory.png go"""


def parse_args(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in dataclasses.fields(Args):
        parser.add_argument(f"--{f.name.replace('_', '-')}", type=type(f.default), default=f.default)
    return Args(**vars(parser.parse_args(argv)))


def render_model(model: MPRSPPO, scenario: str, out_dir: str | Path, seed: int) -> dict:
    """Fly one episode with ``model`` (local observations only) and save ``episode.gif`` / ``trajectory.png``."""
    env = parallel_env(scenario, render_mode="rgb_array")
    zeros = np.zeros((env.config.n_uavs, env.state_space.shape[0]), dtype=np.float32)

    def act(obs: dict, _env) -> dict:
        local = np.stack([obs[a]["local"] for a in env.possible_agents])
        actions, _ = model.predict({"local": local, "state": zeros}, deterministic=True)
        return {a: int(u) for a, u in zip(env.possible_agents, actions, strict=True)}

    out = Path(out_dir)
    return record_episode(env, act, path_gif=out / "episode.gif", path_png=out / "trajectory.png", seed=seed)


def main(argv: list[str] | None = None) -> EvaluationResult:
    args = parse_args(argv)
    torch.set_num_threads(1)
    model = MPRSPPO.load(args.model, device="cpu")
    result = evaluate(model, args.scenario, n_episodes=args.episodes, seed=args.seed)
    print(f"{args.model} on {args.scenario}, {args.episodes} episodes:")
    for metric in ("detection_rate", "global_return", "episode_length", "objective"):
        print(f"  {metric:<16} {result.row(metric)}")
    metrics = render_model(model, args.scenario, args.out_dir, seed=args.seed)
    print(f"rendered episode {args.seed}: detection rate {metrics['detection_rate']:.2f}; files in {args.out_dir}/")
    return result


if __name__ == "__main__":
    main()
