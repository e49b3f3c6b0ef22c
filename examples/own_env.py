"""Your own PettingZoo env: MAPPO with a centralised critic, and MAPPO with fusion shaping of your own potentials.

    pip install "sb3_mprs[mpe]"                       # MPE2's simple_spread_v4
    python examples/own_env.py                        # 2 x 30k agent-steps, about a minute
    python examples/own_env.py --timesteps 1000000    # a real budget

The env is MPE2's ``simple_spread_v4`` (3 agents cover 3 landmarks; a shared reward for the landmarks'
distance to their nearest agent and a penalty per collision).  The whole of the plugin's part is::

    venv = make_vec_env(lambda: simple_spread_v4.parallel_env(max_cycles=25), n_envs=8, seed=0)
    model = MPRSPPO("MultiInputPolicy", venv, shaping="none", seed=0).learn(1_000_000)       # MAPPO

:func:`sb3_mprs.make_vec_env` flattens copies of the env into one VecEnv slot per agent (SuperSuit), each
agent observing ``{"local": its own observation, "state": env.state()}``; ``"MultiInputPolicy"`` (also
``"MlpPolicy"``) is :class:`~sb3_mprs.policies.CentralisedCriticPolicy`, actor on ``"local"``, critic on
``"state"``: parameter-shared MAPPO.

The second model fuses two potentials of the global state with the paper's adaptive Dirichlet weights
(:class:`~sb3_mprs.shaping.Potential`; ``simple_spread``'s state is the three agents' observations
concatenated, each ``[vel(2), pos(2), landmark offsets(6), other agents' offsets(4), comm(4)]``):

- ``cover``: for each landmark, ``exp(-distance)`` to its nearest agent, averaged (in ``(0, 1]``);
- ``apart``: the agents' mean distance to each other, squashed by ``tanh`` (in ``[0, 1)``).

Both are evaluated with :func:`sb3_mprs.evaluate_policy`, SB3's function counting *team* episodes (the
return of an episode is the sum of the agents' rewards), against a random team on the same episodes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import tyro

from sb3_mprs import MPRSPPO, ShapingConfig, evaluate_policy, make_vec_env
from sb3_mprs.shaping import Potential

N_AGENTS, OBS = 3, 18


def cover(states: np.ndarray) -> np.ndarray:
    """Mean over the landmarks of ``exp(-distance to the nearest agent)``, from ``(B, 54)`` states."""
    offsets = states.reshape(len(states), N_AGENTS, OBS)[:, :, 4:10].reshape(len(states), N_AGENTS, 3, 2)
    nearest = np.linalg.norm(offsets, axis=-1).min(axis=1)  # (B, landmarks)
    return np.exp(-nearest).mean(axis=1)


def apart(states: np.ndarray) -> np.ndarray:
    """``tanh`` of the agents' mean distance to the other agents, from ``(B, 54)`` states."""
    offsets = states.reshape(len(states), N_AGENTS, OBS)[:, :, 10:14].reshape(len(states), N_AGENTS, 2, 2)
    return np.tanh(np.linalg.norm(offsets, axis=-1).mean(axis=(1, 2)))


def simple_spread() -> Any:
    from mpe2 import simple_spread_v4

    return simple_spread_v4.parallel_env(max_cycles=25)


class RandomTeam:
    """SB3's ``predict`` for a team acting at random (the reference line)."""

    def __init__(self, action_space: Any, seed: int) -> None:
        self.space, self.rng = action_space, np.random.default_rng(seed)

    def predict(self, obs: dict, state: Any = None, episode_start: Any = None, deterministic: bool = False) -> tuple:
        return self.rng.integers(self.space.n, size=len(obs["local"])), None


@dataclass
class Args:
    timesteps: int = 30_000
    """agent-steps per model"""
    n_envs: int = 8
    """env copies (3 agent slots each)"""
    episodes: int = 20
    """team episodes of the final evaluation"""
    seed: int = 0
    """seed of the training runs"""


def parse_args(argv: Sequence[str] | None = None) -> Args:
    """``--help`` and flags from the dataclass fields and their docstrings (tyro)."""
    return tyro.cli(Args, args=argv, description=__doc__)


def main(argv: Sequence[str] | None = None) -> dict[str, tuple[float, float]]:
    args = parse_args(None if argv is None else list(argv))
    torch.set_num_threads(1)

    models = {
        "MAPPO": dict(shaping="none"),
        "MAPPO + own potentials": dict(
            shaping=ShapingConfig(
                potentials=(Potential("cover", cover), Potential("apart", apart)), warmup_rollouts=5, scale=1.0
            )
        ),
    }
    results: dict[str, tuple[float, float]] = {}
    for name, kwargs in models.items():
        venv = make_vec_env(simple_spread, n_envs=args.n_envs, seed=args.seed)
        model = MPRSPPO("MultiInputPolicy", venv, n_steps=64, batch_size=384, seed=args.seed, **kwargs)
        model.learn(args.timesteps)
        eval_env = make_vec_env(simple_spread, n_envs=4, seed=10_000)
        results[name] = evaluate_policy(model, eval_env, n_eval_episodes=args.episodes)  # type: ignore[assignment]
        weights = model.fusion_weights() if model.shaping.enabled else {}
        extra = ", ".join(f"{k} {v:.2f}" for k, v in weights.items())
        print(f"{name:<24} team return {results[name][0]:8.2f} +/- {results[name][1]:.2f}  {extra}")
    eval_env = make_vec_env(simple_spread, n_envs=4, seed=10_000)
    results["random"] = evaluate_policy(RandomTeam(eval_env.action_space, args.seed), eval_env, args.episodes)  # type: ignore[assignment]
    print(f"{'random':<24} team return {results['random'][0]:8.2f} +/- {results['random'][1]:.2f}")
    return results


if __name__ == "__main__":
    main()
