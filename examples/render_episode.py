"""Run one episode of a simple policy and save what it looks like.

Writes, under ``--out-dir`` (default ``outputs/render_episode``):

- ``frame.png``: the last frame, as ``env.render()`` returns it in ``"rgb_array"`` mode;
- ``episode.gif``: every step of the episode;
- ``trajectory.png``: a higher-resolution still of the whole episode, with arrows along the paths.

Policies (no learning), in the two forms every episode loop of sb3_mprs takes:

- ``greedy``: each UAV takes the action whose next cell has the highest coverage
  ``C(g) = sum_j b_j(g)`` (a one-step look-ahead through the UAV kinematics, ties broken at random).
  It reads the env (the UAVs' cells and the team's coverage map), so it is a policy with SB3's
  ``predict`` and ``attach_env(env)``, which the episode loop calls after the reset
  (:class:`sb3_mprs.rollout.EnvAwarePolicy`);
- ``random``: uniform random actions, a plain callable ``local (N, L) -> actions (N,)``.

Run it with ``python examples/render_episode.py --scenario 4v6 --policy greedy --seed 0``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
import tyro

from sb3_mprs.envs import UAVSearchEnv, parallel_env
from sb3_mprs.envs.kinematics import N_ACTIONS, step_uavs
from sb3_mprs.envs.render import render_frame, save_frame
from sb3_mprs.rollout import record_episode

PolicyName = Literal["greedy", "random"]
POLICIES: tuple[str, ...] = get_args(PolicyName)


@dataclass(frozen=True)
class Args:
    scenario: str = "4v6"
    """scenario name: 2v3, 4v6, 6v9 or field"""
    seed: int = 0
    """seed of the env and of the policy"""
    out_dir: str = "outputs/render_episode"
    """where frame.png, episode.gif and trajectory.png go"""
    policy: PolicyName = "greedy"
    """greedy (one-step look-ahead on the coverage map) or random"""
    max_steps: int | None = None
    """override the scenario's episode length (None: the scenario's)"""


class CoverageGreedy:
    """One-step greedy on the coverage map: the next cell with the most belief, ties at random.

    :param seed: seed of the tie-breaking generator
    """

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.env: UAVSearchEnv | None = None

    def attach_env(self, env: UAVSearchEnv) -> None:
        """Fly in ``env`` (the episode loop calls this after each reset)."""
        self.env = env

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        """``(actions (N,), state)``: every UAV's action, in agent order, read from the attached env."""
        env = self.env
        if env is None:
            raise RuntimeError("CoverageGreedy reads the env: fly it with sb3_mprs.rollout.record_episode")
        n = env.config.n_uavs
        actions = np.tile(np.arange(N_ACTIONS), n)
        cells, _ = step_uavs(
            np.repeat(env.uav_positions, N_ACTIONS, axis=0),
            np.repeat(env.uav_headings, N_ACTIONS),
            actions,
            env.config.grid_size,
        )
        value = env.coverage[cells[:, 0], cells[:, 1]].reshape(n, N_ACTIONS)
        best = value >= value.max(axis=1, keepdims=True) - 1e-12
        return np.where(best, self.rng.random(best.shape), -1.0).argmax(axis=1), state


def greedy_policy(seed: int) -> CoverageGreedy:
    """One-step greedy on the coverage map (:class:`CoverageGreedy`)."""
    return CoverageGreedy(seed)


def random_policy(seed: int) -> Any:
    """Uniform random actions from a seeded generator: a callable ``local (N, L) -> actions (N,)``."""
    rng = np.random.default_rng(seed)
    return lambda local: rng.integers(N_ACTIONS, size=len(local))


def run(args: Args) -> dict[str, Any]:
    """Run and save one episode: a pure function of ``args``.

    :return: the episode metrics, plus the paths written (``paths``)
    """
    if args.policy not in POLICIES:
        raise ValueError(f"policy must be one of {POLICIES}, got {args.policy!r}")
    overrides = {} if args.max_steps is None else {"max_steps": args.max_steps}
    env = parallel_env(args.scenario, render_mode="rgb_array", **overrides)
    policy = (greedy_policy if args.policy == "greedy" else random_policy)(args.seed)
    out = Path(args.out_dir)
    paths = {"frame": out / "frame.png", "gif": out / "episode.gif", "trajectory": out / "trajectory.png"}
    episode = record_episode(env, policy, path_gif=paths["gif"], path_png=paths["trajectory"], seed=args.seed)
    save_frame(render_frame(env), paths["frame"])
    env.close()
    return {**episode.metrics, "paths": {k: str(p) for k, p in paths.items()}}


def parse_args(argv: Sequence[str] | None = None) -> Args:
    """``--help`` and flags from the dataclass fields and their docstrings (tyro)."""
    return tyro.cli(Args, args=argv, description=__doc__)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Parse the command line, run one episode, print its metrics and the files written."""
    args = parse_args(argv)
    result = run(args)
    print(f"{args.scenario}, policy={args.policy}, seed={args.seed}")
    for key, value in result.items():
        if key != "paths":
            print(f"  search/{key}: {value}")
    for name, path in result["paths"].items():
        print(f"  wrote {name}: {path}")
    return result


if __name__ == "__main__":
    main()
