"""Cost per agent-step of the learner's options, and the latency of the exported actor, measured in one run.

Prints, with ``torch.set_num_threads(1)``, for MAPPO (``shaping="none"``) on 4v6 with 8 env copies:

- SB3 training fps (agent-steps/s over a whole ``learn``, PPO updates included) of each learner
  configuration: the learner before the options (``legacy``: ``feature_norm=False, action_prior=0``);
  each option alone on it (``feature_norm``, ``action_prior=2``, the map encoder, the warm start from the
  greedy planner: its recurring cost, the planner's labels and the imitation pass after each update);
  ``feature_norm`` under the prior (today's default), the map encoder and the warm start; and the map
  encoder on the paper observation (beside the MLP on the paper observation); best of ``--repeats``
  interleaved runs, and each one's cost per agent-step relative to ``legacy`` (``legacy fps / fps``: 2.0
  means twice as expensive);
- the one-off cost of a warm start: the seconds to fly ``--demo-steps`` agent-steps of the greedy planner
  and to clone it (10 epochs), and that time in agent-steps of ``legacy`` training;
- the median latency of one joint decision of the 4 UAVs by the exported ONNX actor of each configuration
  (``onnxruntime``, one thread; needs the ``deploy`` extra).

    python benchmarks/learner_cost.py [--timesteps 16384] [--repeats 3] [--demo-steps 100000]
                                      [--configs NAME ...] [--fps-only]

Compare only the ratios of one run: the machine is shared and its speed varies between days.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from sb3_mprs import MPRSPPO, make_vec_env
from sb3_mprs.baselines import GreedyBeliefPolicy
from sb3_mprs.envs import make_config
from sb3_mprs.mprs_ppo.defaults import LEGACY
from sb3_mprs.mprs_ppo.warm_start import WarmStartConfig, behaviour_clone, collect_demonstrations

CONFIGS: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    # name: (MPRSPPO arguments over LEGACY, SearchConfig overrides)
    "legacy": ({}, {}),
    # each option alone on today's MLP (the rows of the learner table) ...
    "feature_norm": ({"feature_norm": True}, {}),
    "prior": ({"action_prior": 2.0}, {}),
    "map (rich)": ({"features_extractor": "map"}, {}),
    "warm start": ({"warm_start": "greedy"}, {}),
    # ... and with the normalisation under it
    "norm + prior (default)": ({"feature_norm": True, "action_prior": 2.0}, {}),
    "norm + map (rich)": ({"feature_norm": True, "features_extractor": "map"}, {}),
    # the warm start's recurring cost: the planner labels every rollout and one imitation pass follows each update
    # (its one-off demonstrations are timed separately below; here 1,024 demonstration steps, critic_rollouts=0)
    "norm + warm start": ({"feature_norm": True, "warm_start": "greedy"}, {}),
    "legacy (paper obs)": ({}, {"local_obs": "paper"}),
    "norm + map (paper obs)": ({"feature_norm": True, "features_extractor": "map"}, {"local_obs": "paper"}),
}


def build(name: str, seed: int) -> MPRSPPO:
    # every option is spelled out: what a configuration leaves out is the legacy learner's value, not today's
    # default (MPRSPPO resolves feature_norm and action_prior from the world when they are not given)
    kwargs, env_overrides = {**LEGACY, **CONFIGS[name][0]}, CONFIGS[name][1]
    if kwargs.get("warm_start") == "greedy":
        kwargs["warm_start"] = GreedyBeliefPolicy("4v6")
        kwargs["warm_start_kwargs"] = {"steps": 1024, "epochs": 1, "critic_rollouts": 0, "decay_steps": 10**9}
    env = make_vec_env("4v6", n_envs=8, seed=seed, **env_overrides)
    return MPRSPPO("MlpPolicy", env, shaping="none", seed=seed, **kwargs)


def fps(name: str, timesteps: int, seed: int) -> float:
    model = build(name, seed)
    start = time.perf_counter()
    model.learn(timesteps)
    return model.num_timesteps / (time.perf_counter() - start)


def warm_start_seconds(demo_steps: int) -> tuple[float, float]:
    env = make_vec_env("4v6", n_envs=8, seed=0)
    model = MPRSPPO("MlpPolicy", env, shaping="none", seed=0, feature_norm=True)
    start = time.perf_counter()
    obs, actions, steps = collect_demonstrations(env, GreedyBeliefPolicy("4v6"), demo_steps)
    middle = time.perf_counter()
    behaviour_clone(model.policy, obs, actions, WarmStartConfig(steps=steps), seed=0)
    return middle - start, time.perf_counter() - middle


def onnx_latency(name: str, calls: int, folder: Path) -> float | None:
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return None
    from sb3_mprs.deploy import export_actor, load_actor

    model = build(name, 0)
    model.learn(2048)
    env_overrides = CONFIGS[name][1]
    path = export_actor(model, folder / "actor.onnx", format="onnx", config=make_config("4v6", **env_overrides))
    actor = load_actor(path)
    local = model.get_env().reset()["local"][:4]  # type: ignore[index]
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        actor.predict(local)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=16_384, help="agent-steps per learn() run")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved runs per configuration (best is kept)")
    parser.add_argument(
        "--demo-steps", type=int, default=100_000, help="agent-steps of the warm start's demonstrations"
    )
    parser.add_argument("--decisions", type=int, default=2000, help="ONNX calls timed per configuration")
    parser.add_argument(
        "--configs", nargs="+", choices=list(CONFIGS), help="configurations to time (default: all; legacy always)"
    )
    parser.add_argument("--fps-only", action="store_true", help="only the training fps: no warm start, no ONNX")
    args = parser.parse_args()
    torch.set_num_threads(1)
    names = ["legacy", *[n for n in args.configs if n != "legacy"]] if args.configs else list(CONFIGS)
    for name in names:  # warm-up, not timed: imports, numba's cached kernels, torch's first calls
        fps(name, 2048, seed=1000)
    results: dict[str, list[float]] = {name: [] for name in names}
    for r in range(args.repeats):
        for name in names if r % 2 == 0 else names[::-1]:  # alternate, so drift hits every configuration
            results[name].append(fps(name, args.timesteps, seed=r))
    best = {name: max(v) for name, v in results.items()}
    print(f"4v6, MAPPO, 8 copies x 4 UAVs, {args.timesteps} agent-steps per run, best of {args.repeats}, one thread")
    print(f"  {'configuration':<24} {'fps':>8} {'cost / legacy':>14}   runs")
    for name in names:
        runs = ", ".join(f"{v:,.0f}" for v in results[name])
        print(f"  {name:<24} {best[name]:>8,.0f} {best['legacy'] / best[name]:>14.2f}   ({runs})")
    if args.fps_only:
        return
    fly, clone = warm_start_seconds(args.demo_steps)
    print(
        f"warm start, {args.demo_steps:,} demonstration agent-steps (greedy planner): flying {fly:.1f} s, cloning "
        f"(10 epochs) {clone:.1f} s = {(fly + clone) * best['legacy']:,.0f} agent-steps of legacy training"
    )
    with tempfile.TemporaryDirectory() as tmp:
        print(f"exported ONNX actor, one joint decision of 4 UAVs (median of {args.decisions} calls):")
        for name in names:
            latency = onnx_latency(name, args.decisions, Path(tmp))
            if latency is None:
                print("  onnxruntime is not installed (pip install 'sb3_mprs[deploy]')")
                break
            print(f"  {name:<24} {latency * 1e6:8.1f} us")


if __name__ == "__main__":
    main()
