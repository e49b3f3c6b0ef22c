"""What SB3's evaluation tools report on a VecEnv with one slot per agent, beside this package's, on the same episodes.

For a model (briefly trained, or untrained with ``--timesteps 0``) on the search world and on MPE2's
``simple_spread_v4``, prints, on the same seeded episodes:

- SB3's ``evaluate_policy`` with ``n_eval_episodes = k * n_agents``: its mean (one agent's return) and the number
  of "episodes" it counts;
- :func:`sb3_mprs.evaluate_policy` with ``k`` team episodes: the team return and the count;
- the team return recomputed from ``info["episode"]`` records, and ``rollout/ep_rew_mean``'s records after
  training (one per team episode);
- SB3's ``EvalCallback`` and :class:`sb3_mprs.TeamEvalCallback`: ``last_mean_reward`` after one evaluation.

    python benchmarks/sb3_tools_meaning.py [--timesteps 20000] [--episodes 10]
"""

from __future__ import annotations

import argparse
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy as sb3_evaluate_policy

from sb3_mprs import MPRSPPO, TeamEvalCallback, evaluate_policy, make_vec_env


def simple_spread() -> Any:
    from mpe2 import simple_spread_v4

    return simple_spread_v4.parallel_env(max_cycles=25)


WORLDS: dict[str, tuple[Callable[[int, int], Any], str]] = {
    "search world 2v3": (lambda n, seed: make_vec_env("2v3", n_envs=n, seed=seed), "none"),
    "simple_spread_v4": (lambda n, seed: make_vec_env(simple_spread, n_envs=n, seed=seed), "none"),
}


def one_evaluation(callback_class: type, model: MPRSPPO, make: Callable[[int, int], Any], episodes: int) -> float:
    env = make(1, 10_000)
    n = episodes * env.n_agents if callback_class is EvalCallback else episodes
    callback = callback_class(env, n_eval_episodes=n, eval_freq=1, warn=False, verbose=0)
    callback.init_callback(model)
    callback.on_step()
    return float(callback.last_mean_reward)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=20_000)
    parser.add_argument("--episodes", type=int, default=10, help="team episodes (k)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    warnings.simplefilter("ignore", UserWarning)
    for name, (make, shaping) in WORLDS.items():
        train_env = make(4, 0)
        model = MPRSPPO("MultiInputPolicy", train_env, shaping=shaping, seed=0)
        if args.timesteps:
            model.learn(args.timesteps)
        n_agents = train_env.n_agents
        k = args.episodes
        per_slot, _ = sb3_evaluate_policy(
            model, make(1, 10_000), n_eval_episodes=k * n_agents, return_episode_rewards=True
        )
        team, _ = evaluate_policy(model, make(1, 10_000), n_eval_episodes=k, return_episode_rewards=True)
        records = [e["r"] for e in model.ep_info_buffer]
        print(f"{name} ({n_agents} agents, {args.timesteps:,} agent-steps trained), episodes seeded 10000..:")
        print(f"  SB3 evaluate_policy({k * n_agents})    mean {np.mean(per_slot):9.2f} over {len(per_slot)} 'episodes'")
        print(f"  sb3_mprs.evaluate_policy({k})      mean {np.mean(team):9.2f} over {len(team)} team episodes")
        print(f"  SB3's mean x {n_agents}                  {np.mean(per_slot) * n_agents:9.2f}")
        if records:
            print(
                f"  rollout/ep_rew_mean records        mean {np.mean(records):9.2f} over {len(records)} team episodes"
            )
        sb3_cb = one_evaluation(EvalCallback, model, make, k)
        team_cb = one_evaluation(TeamEvalCallback, model, make, k)
        print(f"  EvalCallback eval/mean_reward           {sb3_cb:9.2f}   TeamEvalCallback {team_cb:9.2f}")


if __name__ == "__main__":
    main()
