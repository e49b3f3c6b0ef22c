"""Load a saved MPRSPPO model, score it, and render one of its episodes to a GIF and a trajectory still.

    python examples/train.py --out-dir outputs/train           # makes outputs/train/model.zip
    python examples/evaluate_and_render.py --model outputs/train/model.zip --scenario 4v6

Each UAV acts on its own ``"local"`` observation only (the ``"state"`` entry, which only the
critic reads, is zeroed).  Writes ``episode.gif`` and ``trajectory.png`` under ``--out-dir``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
import tyro

from sb3_mprs import MPRSPPO
from sb3_mprs.envs import parallel_env
from sb3_mprs.evaluation import EvaluationResult, evaluate
from sb3_mprs.rollout import record_episode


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
    """``--help`` and flags from the dataclass fields and their docstrings (tyro)."""
    return tyro.cli(Args, args=argv, description=__doc__)


def render_model(model: MPRSPPO, scenario: str, out_dir: str | Path, seed: int) -> dict:
    """Fly one episode with ``model`` (local observations only) and save ``episode.gif`` / ``trajectory.png``."""
    env = parallel_env(scenario, render_mode="rgb_array")
    out = Path(out_dir)
    episode = record_episode(env, model, path_gif=out / "episode.gif", path_png=out / "trajectory.png", seed=seed)
    env.close()
    return episode.metrics


def main(argv: list[str] | None = None) -> EvaluationResult:
    args = parse_args(argv)
    torch.set_num_threads(1)
    model = MPRSPPO.load(args.model, device="cpu")
    result = evaluate(model, args.scenario, n_episodes=args.episodes, seed=args.seed)
    print(f"{args.model} on {args.scenario}, {args.episodes} episodes:")
    for metric in ("detection_rate", "global_return", "episode_length", "objective"):
        print(f"  {metric:<16} {result.row(metric)}")
    metrics = render_model(model, args.scenario, args.out_dir, seed=args.seed)
    print(
        f"rendered episode {args.seed}: found {metrics['n_found']} targets ({metrics['n_escaped']} escaped) in "
        f"{metrics['episode_length']} steps; files in {args.out_dir}/"
    )
    return result


if __name__ == "__main__":
    main()
