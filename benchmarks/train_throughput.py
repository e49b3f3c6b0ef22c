"""Training fps of MPRSPPO with and without fusion shaping, against a zero-cost env; latency of one joint decision.

Prints, in one run (``torch.set_num_threads(1)``):

- SB3 fps (agent-steps/s over the whole ``learn``, PPO updates included) on 4v6 with 8 env
  copies (``make_vec_env``'s default backend, ``--backend`` to choose) for the presets ``"mprs"``
  (shaping active from the first rollout: ``warmup_rollouts=0``, so the shaping cost is measured)
  and ``"none"`` (MAPPO), and their ratio, best of ``--repeats`` interleaved runs and the median of
  the interleaved pairs' ratios (each configuration runs once untimed first, to warm up); and the share of
  the ``"mprs"`` runs' wall time spent inside the shaping callback (timed around its hooks), which
  is less sensitive to a busy machine than the ratio;
- the zero-cost-env ceiling: the same MPRSPPO configurations on a VecEnv with the same spaces,
  slots and ``config`` whose ``step`` returns constant observations and no episode ends
  (:class:`ConstantVecEnv`), i.e. the fps if the world cost nothing, and real / ceiling;
- the latency of one joint decision of the 4 UAVs: SB3's ``model.predict`` on the 4 local+state
  observations of one env copy, and the actor alone (``get_distribution`` on the ``"local"``
  batch, argmax), median over ``--decisions`` calls.

    python benchmarks/train_throughput.py [--timesteps 32768] [--repeats 3] [--backend batched|supersuit]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecEnv

from sb3_mprs import MPRSPPO, ShapingConfig, make_vec_env
from sb3_mprs.envs import SearchConfig, make_config
from sb3_mprs.envs.engine import spaces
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


class ConstantVecEnv(VecEnv):
    """A VecEnv with the search world's spaces, slots and ``config`` that costs nothing to step.

    Every observation is the first reset observation of the real world (so the shaping decodes a
    valid state), rewards are 0, and no episode ever ends.
    """

    def __init__(self, config: SearchConfig, n_envs: int) -> None:
        self.config = config
        self.n_agents = config.n_uavs
        self.n_copies = n_envs
        obs_space, _, action_space = spaces(config)
        self.render_mode = None
        super().__init__(n_envs * config.n_uavs, obs_space, action_space)
        real = make_vec_env(config, n_envs=n_envs, seed=0)
        self._obs = real.reset()
        real.close()
        self._rewards = np.zeros(self.num_envs, dtype=np.float32)
        self._dones = np.zeros(self.num_envs, dtype=bool)

    def reset(self):
        return {key: value.copy() for key, value in self._obs.items()}

    def step_async(self, actions: np.ndarray) -> None:
        pass

    def step_wait(self):
        obs = {key: value.copy() for key, value in self._obs.items()}
        return obs, self._rewards.copy(), self._dones.copy(), [{} for _ in range(self.num_envs)]

    def close(self) -> None:
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name, value, indices=None) -> None:
        pass

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        raise NotImplementedError(method_name)

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._get_indices(indices)]

    def seed(self, seed=None):
        return [seed for _ in range(self.num_envs)]


def fps(preset: str, timesteps: int, seed: int, env: str) -> tuple[float, float]:
    """SB3 fps of one learn() run and the fraction of its wall time spent in the shaping callback.

    :param env: a ``make_vec_env`` backend (``"batched"``, ``"supersuit"``) or ``"constant"`` (the ceiling)
    """
    shaping = ShapingConfig(warmup_rollouts=0) if preset == "mprs" else preset
    if env == "constant":
        venv: VecEnv = ConstantVecEnv(make_config("4v6"), n_envs=8)
    else:
        venv = make_vec_env("4v6", n_envs=8, seed=seed, backend=env)
    model = MPRSPPO("MlpPolicy", venv, shaping=shaping, seed=seed)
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
    parser.add_argument("--backend", choices=("batched", "supersuit"), default="batched", help="the real env's backend")
    args = parser.parse_args()
    torch.set_num_threads(1)
    runs = [(preset, env) for preset in ("mprs", "none") for env in (args.backend, "constant")]
    results: dict[tuple[str, str], list[float]] = {run: [] for run in runs}
    shares = []
    for preset, env in runs:  # warm-up, not timed: imports, numba's cached kernels, torch's first calls
        fps(preset, 4096, seed=1000, env=env)
    for r in range(args.repeats):
        order = runs if r % 2 == 0 else runs[::-1]  # alternate, so drift hits every configuration
        for preset, env in order:
            rate, share = fps(preset, args.timesteps, seed=r, env=env)
            results[(preset, env)].append(rate)
            if preset == "mprs" and env != "constant":
                shares.append(share)
    best = {k: max(v) for k, v in results.items()}
    print(
        f"4v6, 8 copies x 4 UAVs, {args.timesteps} agent-steps per run, best of {args.repeats}, {args.backend} backend"
    )
    for (preset, env), values in results.items():
        label = f"{preset} {'zero-cost env' if env == 'constant' else env}"
        print(f"  fps {label:<24} {best[(preset, env)]:>8,.0f}   (runs: {', '.join(f'{v:,.0f}' for v in values)})")
    for preset in ("mprs", "none"):
        ratio = best[(preset, args.backend)] / best[(preset, "constant")]
        print(f"  real / zero-cost ceiling, {preset}: {ratio:.3f}")
    real = args.backend
    paired = [m / n for m, n in zip(results[("mprs", real)], results[("none", real)], strict=True)]
    print(
        f"  ratio mprs / none: {best[('mprs', real)] / best[('none', real)]:.3f} (best of each), "
        f"{statistics.median(paired):.3f} (median of the {args.repeats} interleaved pairs)"
    )
    print(
        f"  shaping callback share of mprs wall time: {statistics.median(shares):.1%} (median), "
        f"i.e. ratio {1 - statistics.median(shares):.3f} if nothing else differed"
    )
    predict_s, actor_s = decision_latency(args.decisions)
    print(f"joint decision of 4 UAVs, one thread (median of {args.decisions}):")
    print(f"  model.predict (SB3, obs dict of 4 slots): {predict_s * 1e3:.3f} ms")
    print(f"  actor only (local obs -> argmax):         {actor_s * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
