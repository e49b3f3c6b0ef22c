"""Training throughput of MPRSPPO with fusion shaping vs. without, and the latency of one joint decision.

Prints, in one run (``torch.set_num_threads(1)``):

- SB3 fps (agent-steps/s over the whole ``learn``, PPO updates included) on 4v6 with 8 env
  copies for the presets ``"mprs"`` (shaping active from the first rollout: ``warmup_rollouts=0``,
  so the shaping cost is measured) and ``"none"`` (MAPPO), and their ratio, best of ``--repeats``
  interleaved runs; and the share of the ``"mprs"`` runs' wall time spent inside the shaping
  callback (timed around its hooks), which is less sensitive to a busy machine than the ratio;
- the latency of one joint decision of the 4 UAVs: SB3's ``model.predict`` on the 4 local+state
  observations of one env copy, and the actor alone (``get_distribution`` on the ``"local"``
  batch, argmax), median over ``--decisions`` calls.

    python benchmarks/train_throughput.py [--timesteps 32768] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from sb3_mprs import MPRSPPO, ShapingConfig, make_vec_env
from sb3_mprs.shaping.callback import FusionShapingCallback

CALLBACK_SECONDS = [0.0]


def _timed(method):
    def wrapper(self, *args, **kwargs):
        start = time.perf_counter()
        try:
            return method(self, *args, **kwargs)
        finally:
            CALLBACK_SECONDS[0] += time.perf_counter() - start

    return wrapper


# time spent inside the shaping callback (its per-step and per-rollout work)
FusionShapingCallback._on_step = _timed(FusionShapingCallback._on_step)  # type: ignore[method-assign]
FusionShapingCallback._on_rollout_end = _timed(FusionShapingCallback._on_rollout_end)  # type: ignore[method-assign]


def fps(preset: str, timesteps: int, seed: int) -> tuple[float, float]:
    """SB3 fps of one learn() run and the fraction of its wall time spent in the shaping callback."""
    shaping = ShapingConfig(warmup_rollouts=0) if preset == "mprs" else preset
    model = MPRSPPO("MlpPolicy", make_vec_env("4v6", n_envs=8, seed=seed), shaping=shaping, seed=seed)
    CALLBACK_SECONDS[0] = 0.0
    start = time.perf_counter()
    model.learn(timesteps)
    wall = time.perf_counter() - start
    return model.num_timesteps / wall, CALLBACK_SECONDS[0] / wall


def decision_latency(n_calls: int) -> tuple[float, float]:
    env = make_vec_env("4v6", n_envs=1, seed=0)
    model = MPRSPPO("MlpPolicy", env, seed=0)
    obs = env.reset()
    policy = model.policy
    local = torch.as_tensor(obs["local"])
    predict_t, actor_t = [], []
    for _ in range(n_calls):
        t0 = time.perf_counter()
        model.predict(obs, deterministic=True)
        t1 = time.perf_counter()
        with torch.no_grad():
            latent = policy.mlp_extractor.forward_actor(policy.pi_features_extractor({"local": local}))
            policy.action_net(latent).argmax(dim=1)
        t2 = time.perf_counter()
        predict_t.append(t1 - t0)
        actor_t.append(t2 - t1)
    return statistics.median(predict_t), statistics.median(actor_t)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=32_768, help="agent-steps per learn() run")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved runs per preset (best is kept)")
    parser.add_argument("--decisions", type=int, default=2000, help="calls timed for the latency")
    args = parser.parse_args()
    torch.set_num_threads(1)
    results: dict[str, list[float]] = {"mprs": [], "none": []}
    shares = []
    for r in range(args.repeats):
        order = ["mprs", "none"] if r % 2 == 0 else ["none", "mprs"]  # alternate, so drift hits both
        for preset in order:
            rate, share = fps(preset, args.timesteps, seed=r)
            results[preset].append(rate)
            if preset == "mprs":
                shares.append(share)
    best = {k: max(v) for k, v in results.items()}
    print(f"4v6, 8 copies x 4 UAVs, {args.timesteps} agent-steps per run, best of {args.repeats}")
    for preset, values in results.items():
        print(f"  fps {preset:<5} {best[preset]:>8,.0f}   (runs: {', '.join(f'{v:,.0f}' for v in values)})")
    print(f"  ratio mprs / none: {best['mprs'] / best['none']:.3f} (best of each)")
    print(f"  shaping callback share of mprs wall time: {statistics.median(shares):.1%} (median), "
          f"i.e. ratio {1 - statistics.median(shares):.3f} if nothing else differed")
    predict_s, actor_s = decision_latency(args.decisions)
    print(f"joint decision of 4 UAVs, one thread (median of {args.decisions}):")
    print(f"  model.predict (SB3, obs dict of 4 slots): {predict_s * 1e3:.3f} ms")
    print(f"  actor only (local obs -> argmax):         {actor_s * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
