"""This plugin's MAPPO against the alternatives on a foreign PettingZoo env, MPE2's ``simple_spread_v4``, in one run.

Three learners, the same agent-step budget, several seeds, scored on the same team episodes:

- ``sb3_mprs MAPPO``: ``MPRSPPO("MultiInputPolicy", make_vec_env(env_fn), shaping="none")``: a centralised critic on
  ``env.state()``, one shared actor, the package's defaults (input normalisation on);
- ``SuperSuit + SB3 PPO``: the usual recipe, ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1(...,
  base_class="stable_baselines3")`` + SB3's ``PPO("MlpPolicy")``: parameter-shared IPPO, with the same PPO
  hyperparameters as ours (SuperSuit's adaptor cannot take ``PPO(seed=...)`` or ``reset(seed=...)``: torch is seeded
  by hand and the env copies through the adaptor's inner ``ConcatVecEnv``);
- ``BenchMARL MAPPO``: BenchMARL's MAPPO with its own YAML defaults over TorchRL's ``PettingZooWrapper`` of the same
  env (BenchMARL's own ``simple_spread`` task needs ``pettingzoo.mpe``, gone from PettingZoo 1.28).

Each final policy plays the same 50 team episodes (seeds 10000...; :func:`sb3_mprs.evaluate_policy`: the team
return is the sum of the three agents' rewards over the 25 steps); the table gives the mean over seeds with a 95%
bootstrap CI, and the training agent-steps per second (wall time of the training alone, one torch thread).  One
line per (learner, seed) is appended to ``--out`` as it finishes, and a rerun skips the lines already there.

    python benchmarks/foreign_env.py --budget 600000 --seeds 0 1 2 --out results/benchmarks/foreign_env.jsonl

Compare only figures of one run: the machine is shared and its speed varies between days.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sb3_mprs import MPRSPPO, evaluate_policy, make_vec_env, pettingzoo_to_vec_env
from sb3_mprs.evaluation import bootstrap_ci

N_AGENTS, MAX_CYCLES, EVAL_SEED = 3, 25, 10_000
PPO_KWARGS = dict(learning_rate=5e-4, n_steps=128, batch_size=512, n_epochs=5, ent_coef=0.01)
"""The PPO hyperparameters of both SB3 learners (MPRSPPO's defaults)."""


def simple_spread() -> Any:
    from mpe2 import simple_spread_v4

    return simple_spread_v4.parallel_env(max_cycles=MAX_CYCLES)


# ------------------------------------------------------------------------------------------ the learners
def train_ours(budget: int, seed: int) -> tuple[Any, float, Callable[[], Any]]:
    venv = make_vec_env(simple_spread, n_envs=8, seed=seed)
    model = MPRSPPO("MultiInputPolicy", venv, shaping="none", seed=seed, **PPO_KWARGS)  # type: ignore[arg-type]
    start = time.perf_counter()
    model.learn(budget)
    return model, time.perf_counter() - start, lambda: make_vec_env(simple_spread, n_envs=10, seed=EVAL_SEED)


def train_supersuit(budget: int, seed: int) -> tuple[Any, float, Callable[[], Any]]:
    import supersuit as ss
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    set_random_seed(seed)
    venv = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(simple_spread()), 8, num_cpus=1, base_class="stable_baselines3"
    )
    venv.venv.reset(seed=seed)  # the adaptor's own reset(seed=...) fails too (ConcatVecEnv has no seed()): seed inside
    model = PPO("MlpPolicy", venv, **PPO_KWARGS)  # type: ignore[arg-type]
    start = time.perf_counter()
    model.learn(budget)
    return model, time.perf_counter() - start, lambda: pettingzoo_to_vec_env(simple_spread, n_envs=10, seed=EVAL_SEED)


try:  # BenchMARL pickles the task: its class lives at the top of the module (the benchmarl extra is optional)
    from benchmarl.environments.pettingzoo.common import PettingZooClass
    from torchrl.envs import PettingZooWrapper
    from torchrl.envs.libs.pettingzoo import MarlGroupMapType
except ImportError:  # pragma: no cover - the other learners run without it
    PettingZooClass = object


class SimpleSpreadV4(PettingZooClass):  # type: ignore[misc,valid-type]
    """``simple_spread_v4`` as a BenchMARL task: TorchRL's ``PettingZooWrapper``, one group, the env's state."""

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any) -> Any:
        from sb3_mprs.baselines.benchmarl_bridge.env import env_seeds

        counter = iter(range(1 << 30))

        def make() -> Any:  # BenchMARL builds every copy with one seed: give each its own, as the bridge does
            k = next(counter)
            return PettingZooWrapper(
                env=simple_spread(),
                categorical_actions=True,
                return_state=True,
                group_map=MarlGroupMapType.ALL_IN_ONE_GROUP,
                seed=env_seeds(seed or 0, k + 1)[k],
                device=device,
            )

        return make

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def has_state(self) -> bool:
        return True

    def has_render(self, env: Any) -> bool:
        return False

    def max_steps(self, env: Any) -> int:
        return MAX_CYCLES

    @staticmethod
    def env_name() -> str:
        return "mpe2"


class _BenchMARLTeam:
    """SB3's ``predict`` for BenchMARL's policy on a slot VecEnv (each copy's agents as one team)."""

    def __init__(self, module: Any, act: Callable[..., np.ndarray]) -> None:
        self.module, self.act = module, act

    def predict(self, obs: dict, state: Any = None, episode_start: Any = None, deterministic: bool = True) -> tuple:
        act = self.act
        local = np.asarray(obs["local"], dtype=np.float32)
        teams = local.reshape(-1, N_AGENTS, local.shape[-1])
        return act(self.module, teams, deterministic=deterministic).reshape(-1), None


def train_benchmarl(budget: int, seed: int) -> tuple[Any, float, Callable[[], Any]]:
    import copy

    import benchmarl.algorithms
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    from sb3_mprs.baselines.benchmarl_bridge.backend import act  # now, not after an hour of training

    exp = ExperimentConfig.get_from_yaml()
    exp.sampling_device = exp.train_device = exp.buffer_device = "cpu"
    exp.evaluation = exp.render = exp.create_json = exp.checkpoint_at_end = False
    exp.loggers, exp.checkpoint_interval = [], 0
    frames = budget // N_AGENTS
    exp.on_policy_collected_frames_per_batch = min(exp.on_policy_collected_frames_per_batch, frames)
    exp.max_n_iters, exp.max_n_frames = None, frames
    with tempfile.TemporaryDirectory() as folder:
        exp.save_folder = folder
        experiment = Experiment(
            task=SimpleSpreadV4(name="SIMPLE_SPREAD_V4", config={}),
            algorithm_config=benchmarl.algorithms.MappoConfig.get_from_yaml(),
            model_config=MlpConfig.get_from_yaml(),
            seed=seed,
            config=exp,
        )
        start = time.perf_counter()
        experiment.run()
        seconds = time.perf_counter() - start
    team = _BenchMARLTeam(copy.deepcopy(experiment.policy).eval(), act)
    return team, seconds, lambda: make_vec_env(simple_spread, n_envs=10, seed=EVAL_SEED)


LEARNERS: dict[str, Callable[[int, int], tuple[Any, float, Callable[[], Any]]]] = {
    "sb3_mprs MAPPO": train_ours,
    "SuperSuit + SB3 PPO": train_supersuit,
    "BenchMARL MAPPO": train_benchmarl,
}


# ------------------------------------------------------------------------------------------ the run
def done_lines(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def table(lines: Sequence[dict[str, Any]]) -> str:
    out = ["| learner | seeds | final team return | agent-steps/s | vs BenchMARL |", "|---|---|---|---|---|"]
    speed = {
        n: float(np.mean([r["agent_steps_per_s"] for r in lines if r["learner"] == n]))
        for n in LEARNERS
        if any(r["learner"] == n for r in lines)
    }
    for name in LEARNERS:
        rows = [r for r in lines if r["learner"] == name]
        if not rows:
            continue
        returns = np.array([r["team_return"] for r in rows])
        low, high = bootstrap_ci(returns)
        ratio = (
            speed[name] / speed["BenchMARL MAPPO"]
            if "BenchMARL MAPPO" in {r["learner"] for r in lines}
            else float("nan")
        )
        seeds = ",".join(str(r["seed"]) for r in rows)
        out.append(
            f"| {name} | {seeds} | {returns.mean():.2f} [{low:.2f}, {high:.2f}] | {speed[name]:,.0f} | {ratio:.2f}x |"
        )
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=600_000, help="agent-steps per run")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--episodes", type=int, default=50, help="team episodes of the final evaluation")
    parser.add_argument("--learners", nargs="+", default=list(LEARNERS), choices=list(LEARNERS))
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks/foreign_env.jsonl"))
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for seed in args.seeds:
        for name in args.learners:
            done = {(r["learner"], r["seed"], r["budget"]) for r in done_lines(args.out)}
            if (name, seed, args.budget) in done:
                continue
            model, seconds, eval_env = LEARNERS[name](args.budget, seed)
            mean, _ = evaluate_policy(model, eval_env(), n_eval_episodes=args.episodes)
            line = dict(learner=name, seed=seed, budget=args.budget, team_return=float(mean), train_seconds=seconds)
            line["agent_steps_per_s"] = args.budget / seconds
            with args.out.open("a") as f:
                f.write(json.dumps(line) + "\n")
            print(
                f"{name}, seed {seed}: team return {mean:.2f}, {line['agent_steps_per_s']:,.0f} agent-steps/s",
                flush=True,
            )
    text = table([r for r in done_lines(args.out) if r["budget"] == args.budget])
    print(text)
    return text


if __name__ == "__main__":
    main()
