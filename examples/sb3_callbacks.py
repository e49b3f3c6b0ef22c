"""MPRSPPO in ordinary SB3 workflows: EvalCallback, CheckpointCallback, a custom callback, TensorBoard, resuming.

    python examples/sb3_callbacks.py                                   # 2v3 on 8x8, 8k + 4k agent-steps
    python examples/sb3_callbacks.py --timesteps 100000 --resume-timesteps 50000 --out-dir outputs/cb

:class:`sb3_mprs.MPRSPPO` is an SB3 ``PPO``: its ``learn`` takes the usual callbacks (it installs its
own fusion-shaping callback *first*, so a user callback's ``on_rollout_end`` sees this rollout's
weight update and rollout count).  This script trains with a ``CallbackList`` of

- :class:`sb3_mprs.TeamEvalCallback` (SB3's ``EvalCallback`` on team episodes) on an eval VecEnv
  ``make_vec_env(config, n_envs=1)`` (one world copy = ``n_uavs``
  slots), writing ``eval/evaluations.npz`` and ``best/best_model.zip``;
- ``CheckpointCallback``, one ``checkpoints/mprs_<agent-steps>_steps.zip`` every ``--checkpoint-every``;
- ``FusionWeightsRecorder``, a small custom callback that reads ``model.fusion_weights()`` at every rollout
  end and logs ``custom/fusion_entropy``;

with ``tensorboard_log=`` (events in ``tb/MPRSPPO_1/``).  Then it loads the last checkpoint with
``MPRSPPO.load`` and continues with ``learn(..., reset_num_timesteps=False)``: the fusion state
(Dirichlet parameters, rollout counter) is saved in the zip, so the resumed run does not repeat the
warm-up (its first rollout is already shaped), ``model.fusion_state.rollouts`` continues from the
checkpoint's value, and TensorBoard continues the same run folder at the same step count.
CheckpointCallback saves from ``on_step``, i.e. inside a rollout (with ``--checkpoint-every`` a
multiple of the rollout: at its last step, before its PPO update), so a checkpoint holds the
parameters and counter of the rollouts *finished* before it while ``num_timesteps`` already counts the
current one; that rollout's data is not saved and the resumed run collects a fresh one.

Units: SB3 counts ``num_timesteps`` in agent-steps (one step of one UAV slot), but ``eval_freq`` and
``save_freq`` count *calls*, one per step of the whole VecEnv (``num_envs = n_envs * n_uavs`` agent-steps),
so the script divides the agent-step periods by ``num_envs``.

What SB3's ``EvalCallback`` would report here, and what ``TeamEvalCallback`` reports
-----------------------------------------------------------------------------------
SB3's ``EvalCallback`` calls ``evaluate_policy``, which treats every VecEnv *slot* as an environment: one
"episode" is one UAV's own base return (``find_reward`` for its finds + the coverage reward of its cells; the
fusion shaping is added to the *training* rewards by the callback, never by the env), and ``n_eval_episodes``
is split over the slots, so ``n_eval_episodes = k * n_uavs`` plays **k** team episodes and ``mean_reward`` is
their team return divided by ``n_uavs`` (the slot VecEnv warns once when SB3 asks).
:class:`sb3_mprs.TeamEvalCallback` is the same callback on team episodes: ``n_eval_episodes`` team episodes,
``eval/mean_reward`` their team return (``global_return``), the same as ``rollout/ep_rew_mean``'s records.
Its episodes are the eval VecEnv's ongoing stream (a reset without a new seed continues each copy's
generator), so every evaluation plays different episodes; this script re-seeds the eval env after each
evaluation (``callback_after_eval=ReseedEvalEnv``) so all evaluations play the same ones.

For numbers to report use :func:`sb3_mprs.evaluate`: team metrics (detection rate, global return, episode
length, false confirmations) on episodes seeded ``seed, seed + 1, ...`` (comparable across models and runs)
with bootstrap CIs.  The script checks the three against each other on episode 10000:
:func:`sb3_mprs.evaluate_policy` with one team episode, SB3's ``evaluate_policy`` with ``n_uavs`` slot-episodes
times ``n_uavs``, and ``evaluate(model, config, n_episodes=1, seed=10000)``'s global return are equal.

Writes under ``--out-dir``: ``checkpoints/``, ``eval/evaluations.npz``, ``best/best_model.zip``,
``tb/MPRSPPO_1/events.out.tfevents.*``, ``model.zip`` (after the first run) and ``resumed.zip``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import tyro
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.evaluation import evaluate_policy as sb3_evaluate_policy
from stable_baselines3.common.vec_env import VecEnv

from sb3_mprs import MPRSPPO, ShapingConfig, TeamEvalCallback, evaluate, evaluate_policy, make_vec_env
from sb3_mprs.envs import make_config

EVAL_SEED = 10_000


@dataclass
class Args:
    scenario: str = "2v3"
    """scenario name (2v3, 4v6, 6v9, field)"""
    grid_size: int = 8
    """cells per side of the search area (a small world for a short run)"""
    max_steps: int = 50
    """episode length"""
    timesteps: int = 8_192
    """first training run, in agent-steps"""
    resume_timesteps: int = 4_096
    """agent-steps trained after resuming from the last checkpoint"""
    n_envs: int = 2
    """training copies of the world (each holds every UAV)"""
    n_steps: int = 32
    """steps per slot per rollout (a rollout is n_steps * n_envs * n_uavs agent-steps)"""
    warmup_rollouts: int = 8
    """rollouts on the base reward before the fusion shaping starts (the paper: 40)"""
    eval_every: int = 2_048
    """agent-steps between TeamEvalCallback evaluations"""
    eval_episodes: int = 2
    """team episodes per evaluation (TeamEvalCallback's n_eval_episodes)"""
    checkpoint_every: int = 2_048
    """agent-steps between checkpoints (a multiple of the rollout keeps them at rollout ends)"""
    seed: int = 0
    """seed of the training run"""
    out_dir: str = "outputs/sb3_callbacks"
    """where checkpoints, evaluations, TensorBoard events and models go"""


def parse_args(argv: list[str] | None = None) -> Args:
    """``--help`` and flags from the dataclass fields and their docstrings (tyro)."""
    return tyro.cli(Args, args=argv, description=__doc__)


class FusionWeightsRecorder(BaseCallback):
    """Records the fusion weights at every rollout end and whether that rollout was shaped.

    ``MPRSPPO.learn`` runs its shaping callback before this one, so at ``on_rollout_end`` the weights
    already include this rollout's update and ``fusion_state.rollouts`` counts this rollout.
    """

    def __init__(self, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.records: list[dict[str, Any]] = []
        self._shaped = False

    def _on_rollout_start(self) -> None:
        self._shaped = self.model.fusion_state.warmup_done(self.model.shaping)  # type: ignore[attr-defined]

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        weights = self.model.fusion_weights()  # type: ignore[attr-defined]
        w = np.array([v for v in weights.values() if v > 0])
        self.logger.record("custom/fusion_entropy", float(-(w * np.log(w)).sum()))
        rollouts = self.model.fusion_state.rollouts  # type: ignore[attr-defined]
        self.records.append({"timesteps": self.num_timesteps, "rollouts": rollouts, "shaped": self._shaped, **weights})


class ReseedEvalEnv(BaseCallback):
    """``EvalCallback(callback_after_eval=...)``: re-seed the eval env so all evaluations play the same episodes."""

    def __init__(self, eval_env: VecEnv, seed: int) -> None:
        super().__init__()
        self.eval_env, self.seed = eval_env, seed

    def _on_step(self) -> bool:
        self.eval_env.seed(self.seed)
        return True


def tensorboard_scalars(folder: Path) -> dict[str, int]:
    """Scalar tag -> number of points, over every events file under ``folder``."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    counts: dict[str, int] = {}
    for events in sorted(folder.glob("events.out.tfevents.*")):
        acc = EventAccumulator(str(events))
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            counts[tag] = counts.get(tag, 0) + len(acc.Scalars(tag))
    return counts


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    torch.set_num_threads(1)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    config = make_config(args.scenario, grid_size=args.grid_size, max_steps=args.max_steps)
    n_uavs = config.n_uavs
    env = make_vec_env(config, n_envs=args.n_envs, seed=args.seed)
    eval_env = make_vec_env(config, n_envs=1, seed=EVAL_SEED)
    rollout = args.n_steps * env.num_envs
    model = MPRSPPO(
        "MlpPolicy",
        env,
        shaping=ShapingConfig(warmup_rollouts=args.warmup_rollouts),
        n_steps=args.n_steps,
        batch_size=max(2, rollout // 2),
        seed=args.seed,
        tensorboard_log=str(out / "tb"),
    )
    print(
        f"{args.scenario} on {args.grid_size}x{args.grid_size}: {env.num_envs} slots ({args.n_envs} copies x "
        f"{n_uavs} UAVs); rollout {rollout} agent-steps; warm-up {args.warmup_rollouts} rollouts "
        f"({args.warmup_rollouts * rollout:,} agent-steps)"
    )

    # ---------------------------------------------------------------- first run: a CallbackList
    evaluator = TeamEvalCallback(
        eval_env,
        n_eval_episodes=args.eval_episodes,  # team episodes
        eval_freq=max(1, args.eval_every // env.num_envs),  # in calls, one per VecEnv step
        log_path=str(out / "eval"),
        best_model_save_path=str(out / "best"),
        callback_after_eval=ReseedEvalEnv(eval_env, EVAL_SEED),
        verbose=0,
    )
    checkpoints = CheckpointCallback(
        save_freq=max(1, args.checkpoint_every // env.num_envs), save_path=str(out / "checkpoints"), name_prefix="mprs"
    )
    recorder = FusionWeightsRecorder()
    model.learn(args.timesteps, callback=CallbackList([evaluator, checkpoints, recorder]), tb_log_name="MPRSPPO")
    model.save(out / "model.zip")
    print(
        f"trained {model.num_timesteps:,} agent-steps, {model.fusion_state.rollouts} rollouts; "
        f"first shaped rollout: {next((r['rollouts'] for r in recorder.records if r['shaped']), None)}; "
        f"fusion weights { {k: round(v, 3) for k, v in model.fusion_weights().items()} }"
    )

    # ---------------------------------------------------------------- what EvalCallback reported
    npz = np.load(out / "eval" / "evaluations.npz")
    team = evaluate(model, config, n_episodes=args.eval_episodes, seed=EVAL_SEED)
    print(
        f"\nTeamEvalCallback: {len(npz['timesteps'])} evaluations at {npz['timesteps'].tolist()}; each "
        f"{npz['results'].shape[1]} team episodes"
    )
    print(f"  eval/mean_reward (team return)   {evaluator.last_mean_reward:8.2f}")
    print(f"  sb3_mprs.evaluate global_return  {team.row('global_return')}   (seeds {EVAL_SEED}.., team)")
    print(f"  sb3_mprs.evaluate detection_rate {team.row('detection_rate')}")
    team_mean, _ = evaluate_policy(model, make_vec_env(config, n_envs=1, seed=EVAL_SEED), n_eval_episodes=1)
    sb3_mean, _ = sb3_evaluate_policy(model, make_vec_env(config, n_envs=1, seed=EVAL_SEED), n_uavs, warn=False)
    per_uav = float(sb3_mean)  # type: ignore[arg-type]
    one = evaluate(model, config, n_episodes=1, seed=EVAL_SEED).episodes[0]["global_return"]
    print(
        f"  check, episode {EVAL_SEED}: sb3_mprs.evaluate_policy = {team_mean:.3f}, SB3's evaluate_policy mean "
        f"x {n_uavs} = {per_uav * n_uavs:.3f}, evaluate global_return = {one:.3f}"
    )

    # ---------------------------------------------------------------- resume from the last checkpoint
    def steps_of(path: Path) -> int:
        return int(re.search(r"_(\d+)_steps", path.name).group(1))  # type: ignore[union-attr]

    saved = sorted((out / "checkpoints").glob("mprs_*_steps.zip"), key=steps_of)
    last = saved[-1]
    resumed = MPRSPPO.load(
        last,
        env=make_vec_env(config, n_envs=args.n_envs, seed=args.seed + 1),
        tensorboard_log=str(out / "tb"),
        device="cpu",
    )
    start_rollouts, start_steps = resumed.fusion_state.rollouts, resumed.num_timesteps
    print(f"\n{len(saved)} checkpoints: {[p.name for p in saved]}")
    print(
        f"loaded {last.name}: num_timesteps {start_steps:,}, fusion_state.rollouts {start_rollouts}, "
        f"warm-up done: {resumed.fusion_state.warmup_done(resumed.shaping)}"
    )
    resumed_recorder = FusionWeightsRecorder()
    resumed.learn(args.resume_timesteps, callback=resumed_recorder, reset_num_timesteps=False, tb_log_name="MPRSPPO")
    resumed.save(out / "resumed.zip")
    print(
        f"resumed run: num_timesteps {start_steps:,} -> {resumed.num_timesteps:,}, fusion_state.rollouts "
        f"{start_rollouts} -> {resumed.fusion_state.rollouts}; every resumed rollout shaped: "
        f"{all(r['shaped'] for r in resumed_recorder.records)}"
    )

    runs = sorted(p.name for p in (out / "tb").iterdir())
    scalars = tensorboard_scalars(out / "tb" / runs[0])
    keys = [
        k
        for k in (
            "rollout/ep_rew_mean",
            "eval/mean_reward",
            "shaping/weight_pmax",
            "custom/fusion_entropy",
            "search/detection_rate",
        )
        if k in scalars
    ]
    examples = ", ".join(f"{k} ({scalars[k]} points)" for k in keys)
    print(f"\nTensorBoard runs {runs}: {len(scalars)} scalar tags, e.g. {examples}")
    env.close()
    eval_env.close()
    resumed.get_env().close()  # type: ignore[union-attr]
    return {
        "checkpoints": saved,
        "checkpoint_rollouts": start_rollouts,
        "checkpoint_timesteps": start_steps,
        "rollouts": resumed.fusion_state.rollouts,
        "timesteps": resumed.num_timesteps,
        "records": recorder.records,
        "resumed_records": resumed_recorder.records,
        "eval_mean_reward": evaluator.last_mean_reward,
        "evaluate": team,
        "check": (per_uav * n_uavs, float(one), float(team_mean)),
        "tensorboard_runs": runs,
        "tensorboard_scalars": scalars,
    }


if __name__ == "__main__":
    main()
