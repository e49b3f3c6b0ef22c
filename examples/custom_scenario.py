"""Define a custom search scenario, inspect it as a raw PettingZoo env, train MPRS-MAPPO on it, compare with baselines.

    python examples/custom_scenario.py                                 # 20x20 grid, 3 UAVs, 5 targets
    python examples/custom_scenario.py --timesteps 200000 --n-targets 8 --motion outward

The scenario is a :class:`sb3_mprs.envs.SearchConfig` built with ``make_config("4v6", ...)``: the 4v6
world of the paper's Table 2 with our overrides (any field of ``SearchConfig``; each is validated,
with a message naming the field and its range).  By default: a 20 x 20 grid, 3 UAVs, 5 targets with
the ``uniform`` motion kernel (a moving target steps to any of its 8 neighbours), a wider sensor
(``sensor_lambda=1.0, p_min=0.3``: ``pD(d) = 0.95 exp(-d)`` keeps the 4 edge neighbours, pD 0.35, besides
the UAV's own cell, where 4v6 sees its own cell only) and a stricter confirmation threshold
(``eta_exist=0.6``).

Then: (1) the raw PettingZoo ``ParallelEnv`` (``parallel_env(config)``): agents, spaces, the sensor
footprint, PettingZoo's own API test and one random episode; (2) :class:`sb3_mprs.MPRSPPO` trained
briefly on ``make_vec_env(config, ...)`` (one VecEnv slot per UAV, parameter sharing); the warm-up is
shortened (``--warmup-rollouts``) so the shaping is on for most of this short budget; (3)
:func:`sb3_mprs.evaluate` of the model beside :class:`~sb3_mprs.baselines.GreedyBeliefPolicy` and
:class:`~sb3_mprs.baselines.RandomPolicy` on the same seeded episodes (seeds 10000 ..), each cell the
mean with its 95% bootstrap CI.  At the default 30k agent-steps (about 20 s) the learned team is not
yet better than random on this 400-cell map (measured: detection rate 0.03 vs random 0.06 and greedy
0.51 over 20 episodes); it shows the workflow, for a useful policy give ``--timesteps`` in the millions.

Writes under ``--out-dir``: ``model.zip`` and ``results.md`` (the printed table).
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import tyro

from sb3_mprs import MPRSPPO, ShapingConfig, evaluate, make_vec_env, parallel_env
from sb3_mprs.baselines import GreedyBeliefPolicy, RandomPolicy
from sb3_mprs.envs import SCENARIOS, SearchConfig, belief, make_config
from sb3_mprs.evaluation import EvaluationResult

COLUMNS = ("detection_rate", "global_return", "episode_length", "false_confirmations")
EVAL_SEED = 10_000


@dataclass
class Args:
    grid_size: int = 20
    """cells per side of the search area"""
    n_uavs: int = 3
    """UAVs in the team"""
    n_targets: int = 5
    """moving targets"""
    motion: str = "uniform"
    """target motion kernel: uniform (8 neighbours) or outward (never back towards the start)"""
    sensor_lambda: float = 1.0
    """sensor attenuation: pD(d) = p_max * exp(-d / sensor_lambda), d in cells"""
    p_min: float = 0.3
    """cells with pD below this are outside the footprint"""
    eta_exist: float = 0.6
    """posterior a true detection must reach to confirm a find"""
    max_steps: int = 200
    """episode length (truncation)"""
    timesteps: int = 30_720
    """training budget in agent-steps (one step of one UAV)"""
    n_envs: int = 4
    """parallel copies of the world (each holds every UAV)"""
    n_steps: int = 64
    """steps per slot per rollout (a rollout is n_steps * n_envs * n_uavs agent-steps)"""
    warmup_rollouts: int = 10
    """rollouts on the base reward before the fusion shaping starts (the paper: 40, sized for longer runs)"""
    eval_episodes: int = 20
    """evaluation episodes per policy (seeds 10000 ..)"""
    seed: int = 0
    """seed of the training run"""
    out_dir: str = "outputs/custom_scenario"
    """where model.zip and results.md go"""


def parse_args(argv: list[str] | None = None) -> Args:
    """``--help`` and flags from the dataclass fields and their docstrings (tyro)."""
    return tyro.cli(Args, args=argv, description=__doc__)


def scenario(args: Args) -> SearchConfig:
    """The custom world: 4v6 with the overrides of ``args``."""
    return make_config(
        "4v6",
        grid_size=args.grid_size,
        n_uavs=args.n_uavs,
        n_targets=args.n_targets,
        motion=args.motion,
        sensor_lambda=args.sensor_lambda,
        p_min=args.p_min,
        eta_exist=args.eta_exist,
        max_steps=args.max_steps,
    )


def show_env(config: SearchConfig, seed: int) -> dict:
    """Print the raw PettingZoo env, run PettingZoo's API test and one random episode; return its metrics."""
    env = parallel_env(config)
    agent = env.possible_agents[0]
    obs_space = env.observation_space(agent)
    offsets, p_detect = belief.sensor_footprint(config.sensor_lambda, config.p_max, config.p_min)
    print(f"agents {env.possible_agents}; action space {env.action_space(agent)}")
    print(
        f"observation: local {obs_space['local'].shape}, state {obs_space['state'].shape} "
        f"(the critic's input, {config.critic_state!r}: env.state_space {env.state_space.shape} and the agent's part)"
    )
    cells = ", ".join(f"{tuple(int(v) for v in o)}: {p:.2f}" for o, p in zip(offsets, p_detect, strict=True))
    print(f"sensor footprint ({len(offsets)} cells, offset: pD): {cells}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # pettingzoo.test imports its classic envs, which warn
        from pettingzoo.test import parallel_api_test
    parallel_api_test(env, num_cycles=min(50, config.max_steps))
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    infos: dict = {}
    while env.agents:
        _, _, _, _, infos = env.step({a: int(rng.integers(env.action_space(a).n)) for a in env.agents})
    metrics = infos[agent]["search"]
    print(
        f"one random episode (seed {seed}): found {metrics['n_found']} of {config.n_targets}, escaped "
        f"{metrics['n_escaped']}, global return {metrics['global_return']:.1f} in {metrics['episode_length']} steps"
    )
    env.close()
    return metrics


def main(argv: list[str] | None = None) -> dict[str, EvaluationResult]:
    args = parse_args(argv)
    torch.set_num_threads(1)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    config = scenario(args)
    base = SCENARIOS["4v6"]
    changed = {
        f.name: getattr(config, f.name)
        for f in dataclasses.fields(config)
        if getattr(config, f.name) != getattr(base, f.name)
    }
    print(f"custom scenario: 4v6 with {changed}\n")
    show_env(config, args.seed)

    env = make_vec_env(config, n_envs=args.n_envs, seed=args.seed)
    rollout = args.n_steps * env.num_envs
    model = MPRSPPO(
        "MlpPolicy",
        env,
        shaping=ShapingConfig(warmup_rollouts=args.warmup_rollouts),
        n_steps=args.n_steps,
        batch_size=max(2, rollout // 2),
        seed=args.seed,
    )
    print(
        f"\ntraining MPRSPPO for {args.timesteps:,} agent-steps on {env.num_envs} slots ({args.n_envs} copies x "
        f"{config.n_uavs} UAVs), rollouts of {rollout} agent-steps, warm-up {args.warmup_rollouts} rollouts"
    )
    model.learn(args.timesteps)
    model.save(out / "model.zip")
    env.close()
    print(
        f"fusion weights after {model.fusion_state.rollouts} rollouts ({model.fusion_state.updates} updates): "
        f"{ {k: round(v, 3) for k, v in model.fusion_weights().items()} }"
    )

    policies = {
        "MPRSPPO": model,
        "greedy belief": GreedyBeliefPolicy(config),
        "random": RandomPolicy(config, seed=args.seed),
    }
    results = {name: evaluate(p, config, n_episodes=args.eval_episodes, seed=EVAL_SEED) for name, p in policies.items()}
    lines = [
        f"{config.grid_size}x{config.grid_size}, {config.n_uavs} UAVs, {config.n_targets} targets ({config.motion}), "
        f"{args.eval_episodes} episodes (seeds {EVAL_SEED}..{EVAL_SEED + args.eval_episodes - 1})",
        f"| policy | {' | '.join(COLUMNS)} |",
        f"|---|{'---|' * len(COLUMNS)}",
        *(f"| {name} | {' | '.join(res.row(c) for c in COLUMNS)} |" for name, res in results.items()),
    ]
    table = "\n".join(lines)
    (out / "results.md").write_text(table + "\n")
    print(f"\n{table}\nfiles in {out}/")
    return results


if __name__ == "__main__":
    main()
