"""Train MPRS-MAPPO on a search scenario, save the model, score it, and render one episode.

    python examples/train.py                           # 4v6, 200k agent-steps, preset "mprs"
    python examples/train.py --timesteps 2000000 --preset none --out-dir outputs/mappo_4v6

Writes under ``--out-dir``: ``model.zip``, SB3 logs (``progress.csv`` and TensorBoard events),
``episode.gif`` and ``trajectory.png`` of one evaluation episode, and prints the evaluation summary
(detection rate, global return, episode length with 95% bootstrap CIs) beside a random team's on the
same seeded episodes, and what the team did in the rendered episode (targets found and escaped).

Which episode is rendered: ``--render-seed`` if given; by default the first evaluation episode in
which the team found a target (the first one if it found none), and the script says which it took
and in how many of the evaluation episodes the team (and the random team) found at least one.  In
this world targets drift outwards and escape, so after a short run many episodes find nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import tyro
from stable_baselines3.common.logger import configure

from sb3_mprs import MPRSPPO, make_vec_env, parallel_env
from sb3_mprs.baselines import RandomPolicy
from sb3_mprs.evaluation import evaluate
from sb3_mprs.rollout import record_episode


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
    """seed of the training run"""
    eval_episodes: int = 50
    """evaluation episodes after training (seeds eval_seed ..)"""
    eval_seed: int = 10_000
    """first evaluation seed (episodes eval_seed .. eval_seed + eval_episodes - 1)"""
    render_seed: int | None = None
    """seed of the rendered episode (None: the first evaluation episode in which the team found a target)"""
    log_stdout: bool = True
    """print SB3's training table after every rollout"""
    out_dir: str = "outputs/train"
    """where the model, logs, GIF and PNG go"""


def parse_args(argv: list[str] | None = None) -> Args:
    """``--help`` and flags from the dataclass fields and their docstrings (tyro)."""
    return tyro.cli(Args, args=argv, description=__doc__)


def train(args: Args) -> dict[str, Any]:
    """Train, save, evaluate and render: a pure function of ``args``.

    :return: ``summary`` and ``random`` (the evaluation's means and CIs, of the model and of a random team),
        ``evaluation`` (the model's :class:`~sb3_mprs.evaluation.EvaluationResult`), ``episodes_with_finds``,
        ``render_seed`` and ``rendered`` (the rendered episode's metrics)
    """
    torch.set_num_threads(1)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    env = make_vec_env(args.scenario, n_envs=args.n_envs, seed=args.seed)
    model = MPRSPPO("MlpPolicy", env, shaping=args.preset, seed=args.seed, verbose=0)
    model.set_logger(configure(str(out), ["stdout"] * args.log_stdout + ["csv", "tensorboard"]))
    n_uavs = env.num_envs // args.n_envs
    print(
        f"training {args.preset} on {args.scenario} for {args.timesteps:,} agent-steps: {env.num_envs} slots "
        f"({args.n_envs} copies x {n_uavs} UAVs), logs in {out}/",
        flush=True,
    )
    model.learn(args.timesteps, progress_bar=False)
    model.save(out / "model.zip")
    env.close()
    result = evaluate(model, args.scenario, n_episodes=args.eval_episodes, seed=args.eval_seed)
    random = evaluate(
        RandomPolicy(args.scenario, seed=args.seed), args.scenario, n_episodes=args.eval_episodes, seed=args.eval_seed
    )
    print(
        f"\n{args.preset} on {args.scenario} after {model.num_timesteps:,} agent-steps, {args.eval_episodes} "
        f"episodes (seeds {args.eval_seed}..), beside a random team on the same episodes:"
    )
    for metric in ("detection_rate", "global_return", "episode_length"):
        print(f"  {metric:<16} {result.row(metric):<26} random {random.row(metric)}")
    print(f"  fusion weights   { {k: round(v, 3) for k, v in model.fusion_weights().items()} }")

    finds = [e["seed"] for e in result.episodes if e["n_found"] > 0]
    n_random = sum(e["n_found"] > 0 for e in random.episodes)
    if args.render_seed is not None:
        seed, why = args.render_seed, "given by --render-seed"
    elif finds:
        seed, why = finds[0], "the first evaluation episode in which the team found a target"
    else:
        seed, why = args.eval_seed, "the first evaluation episode: the team found no target in any"
    render_env = parallel_env(args.scenario, render_mode="rgb_array")
    rendered = record_episode(
        render_env, model, path_gif=out / "episode.gif", path_png=out / "trajectory.png", seed=seed
    ).metrics
    render_env.close()
    print(f"  episodes with a find: {len(finds)} of {args.eval_episodes} (random team: {n_random})")
    print(
        f"rendered episode {seed} ({why}): found {rendered['n_found']} of {render_env.config.n_targets} targets "
        f"({rendered['n_escaped']} escaped) in {rendered['episode_length']} steps, global return "
        f"{rendered['global_return']:.1f}; files in {out}/"
    )
    return {
        "summary": result.summary,
        "random": random.summary,
        "episodes_with_finds": len(finds),
        "render_seed": seed,
        "rendered": rendered,
        "evaluation": result,
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    return train(parse_args(argv))


if __name__ == "__main__":
    main()
