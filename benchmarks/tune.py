"""Tune MAPPO (``MPRSPPO(shaping="none")``) on the calibrated 4v6 with Optuna: resumable, pruned on its evaluations.

Each trial trains one seed for ``--budget`` agent-steps with the sampled arguments and is scored by the
mean detection rate of the last evaluation (``--eval-episodes`` fixed episodes, seeds from 20000: not
the experiment runner's 10000.., so the study does not tune on the episodes the tables report).  The
evaluation every ``--eval-every`` agent-steps is reported to Optuna, whose median pruner stops a trial
that sits below the median of the earlier trials at the same step.  The search space:

``--space learner`` (the default): the learner's input options and the PPO arguments they interact with,
at trials long enough (3M agent-steps by default) not to pick a configuration that is fast early and
low late (the 400k-step ``legacy`` study did exactly that):

- ``feature_norm``, ``action_prior`` (0 = no prior), ``warm_start`` (``none`` or ``greedy``: behaviour
  cloning of the greedy planner, its demonstrations counted in the budget);
- ``learning_rate`` (log-uniform), ``ent_coef`` (log-uniform), ``batch_size``, ``n_epochs``, ``n_steps``.

The map encoder is left out: it costs 4-6x the flat MLP per agent-step (docs/algorithm.md), beyond the
2x a default may cost. The first trial is the current default learner (enqueued), so every study holds
its baseline on the same seeds and episodes.

``--space legacy``: the first study's space, for the old learner (``feature_norm=False``, no prior):
``learning_rate``, ``n_steps``, ``batch_size``, ``n_epochs``, ``ent_coef``, ``gae_lambda``, ``clip_range``,
``net_arch`` (actor and critic MLPs of the same shape) and ``value_norm`` (PopArt).

The study lives in an SQLite file (Optuna's RDB storage), so a killed study resumes where it stopped
and several processes can work on one study at once (start the script again, on another core).
``--trials`` is the total over every process and session (complete plus pruned trials).  After each
trial the whole study is written, atomically, to ``--csv`` (one row per trial: number, state, value,
the parameters, each evaluation), and the best trial to ``--best`` (JSON).

    pip install "sb3_mprs[tune]"
    python benchmarks/tune.py [--space learner] [--trials 24] [--budget 3000000] [--eval-every 500000]
        [--eval-episodes 30] [--storage results/tuning/learner_4v6.db] [--env KEY=VALUE ...]
    python benchmarks/tune.py --space legacy --budget 400000 --eval-every 100000   # the first study

The SQLite file is not committed (``.gitignore``); the CSV and the JSON are.  Rerunning with the same
storage adds trials until ``--trials`` are done; ``--trials 0`` only rewrites the CSV and the JSON.  A
study whose SQLite file is gone (a fresh clone, another machine) is rebuilt from the committed CSV: its
finished trials go back into a new storage with their parameters, values and evaluations, so the
study goes on from them instead of training them again.  Rows that record another scenario, budget or
``--env`` than the command's (older rows: the ``--best`` JSON's) are refused, in one line.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sb3_mprs import MPRSPPO, make_vec_env
from sb3_mprs._files import atomic_write
from sb3_mprs.baselines import GreedyBeliefPolicy
from sb3_mprs.envs.config import make_config
from sb3_mprs.experiments.callbacks import PeriodicEvalCallback
from sb3_mprs.experiments.overrides import parse_overrides
from sb3_mprs.mprs_ppo.defaults import DEFAULT_ACTION_PRIOR, LEGACY
from sb3_mprs.mprs_ppo.warm_start import WarmStartConfig

try:
    import optuna
except ImportError as exc:  # pragma: no cover - exercised by hand
    raise SystemExit('benchmarks/tune.py needs Optuna: pip install "sb3_mprs[tune]"') from exc

EVAL_SEED = 20_000
NET_ARCHS = {"64x2": [64, 64], "128x2": [128, 128], "256x2": [256, 256], "256x3": [256, 256, 256]}


def sample_legacy(trial: optuna.Trial, budget: int) -> dict[str, Any]:
    """The MPRSPPO arguments of one trial of the first study (the old learner, ``--space legacy``)."""
    n_steps = trial.suggest_categorical("n_steps", [64, 128, 256])
    arch = trial.suggest_categorical("net_arch", list(NET_ARCHS))
    return {
        "learning_rate": trial.suggest_float("learning_rate", 5e-5, 2e-3, log=True),
        "n_steps": n_steps,
        "batch_size": trial.suggest_categorical("batch_size", [256, 512, 1024, 2048]),
        "n_epochs": trial.suggest_categorical("n_epochs", [3, 5, 10]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-4, 5e-2, log=True),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98]),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "value_norm": trial.suggest_categorical("value_norm", [False, True]),
        "policy_kwargs": {"net_arch": list(NET_ARCHS[arch])},
        **LEGACY,
    }


#: the default learner, the first trial of a ``learner`` study (its parameters as :func:`sample_learner` names them)
DEFAULT_LEARNER = {
    "feature_norm": True,
    "action_prior": DEFAULT_ACTION_PRIOR,
    "warm_start": "none",
    "learning_rate": 5e-4,
    "ent_coef": 0.01,
    "batch_size": 512,
    "n_epochs": 5,
    "n_steps": 128,
}


def sample_learner(trial: optuna.Trial, budget: int) -> dict[str, Any]:
    """The MPRSPPO arguments of one trial over the learner's options (``--space learner``).

    The warm start is a choice only where its demonstrations take at most half of ``budget``.
    """
    warm_starts = ["none", "greedy"] if 2 * WarmStartConfig().steps <= budget else ["none"]
    return {
        "feature_norm": trial.suggest_categorical("feature_norm", [False, True]),
        "action_prior": trial.suggest_categorical("action_prior", [0.0, 1.0, 2.0, 4.0]),
        "warm_start": trial.suggest_categorical("warm_start", warm_starts),
        "learning_rate": trial.suggest_float("learning_rate", 3e-5, 1e-3, log=True),
        "ent_coef": trial.suggest_float("ent_coef", 1e-4, 3e-2, log=True),
        "batch_size": trial.suggest_categorical("batch_size", [256, 512, 1024, 2048]),
        "n_epochs": trial.suggest_categorical("n_epochs", [3, 5, 10]),
        "n_steps": trial.suggest_categorical("n_steps", [128, 256]),
    }


SPACES = {"learner": sample_learner, "legacy": sample_legacy}


class ReportingEval(PeriodicEvalCallback):
    """The runner's periodic evaluation, each row reported to the trial; stops training once Optuna prunes."""

    def __init__(self, trial: optuna.Trial, **kwargs: Any) -> None:
        super().__init__(on_row=self._report, **kwargs)
        self.trial = trial
        self.pruned = False

    def _report(self, row: dict[str, Any]) -> None:
        if row["timesteps"] == 0:  # the untrained policy says nothing about the arguments
            return
        self.trial.report(float(row["detection_rate"]), int(row["timesteps"]))
        self.pruned = self.trial.should_prune()

    def _on_step(self) -> bool:
        return not self.pruned


def objective(trial: optuna.Trial, args: argparse.Namespace) -> float:
    """Train one seed with the trial's arguments; the mean detection rate of its last evaluation."""
    torch.set_num_threads(1)
    kwargs = SPACES[args.space](trial, args.budget)
    seed = 100 + trial.number  # fresh seeds, none of them the tables' 0..9
    config = make_config(args.scenario, **args.env_overrides)
    if kwargs.get("warm_start") == "none":
        kwargs["warm_start"] = None
    elif kwargs.get("warm_start") == "greedy":
        kwargs["warm_start"] = GreedyBeliefPolicy(config, seed=seed)
    env = make_vec_env(config, n_envs=8, seed=seed)
    model = MPRSPPO("MlpPolicy", env, shaping="none", seed=seed, **kwargs)
    evaluation = ReportingEval(
        trial,
        config=make_config(args.scenario, **args.env_overrides),
        eval_every=args.eval_every,
        n_episodes=args.eval_episodes,
        eval_seed=EVAL_SEED,
        identity={
            "run_id": f"{trial.study.study_name}-trial{trial.number}",
            "method": "none",
            "kind": "sb3",
            "scenario": args.scenario,
            "seed": seed,
            "budget": args.budget,
            "cooperative": None,
            "n_uavs": make_config(args.scenario).n_uavs,
        },
    )
    model.learn(args.budget, callback=evaluation)
    env.close()
    trial.set_user_attr("env_overrides", args.env_overrides)
    trial.set_user_attr("critic_state", env.config.critic_state)
    trial.set_user_attr("curve", [[int(r["timesteps"]), float(r["detection_rate"])] for r in evaluation.rows])
    trial.set_user_attr("final_return", float(evaluation.rows[-1]["global_return"]))
    if evaluation.pruned:
        raise optuna.TrialPruned(f"pruned at {model.num_timesteps} agent-steps")
    value = float(evaluation.rows[-1]["detection_rate"])
    if not np.isfinite(value):
        raise ValueError(f"trial {trial.number}: the detection rate is {value}")
    return value


def restore_from_csv(study: optuna.Study, args: argparse.Namespace) -> int:
    """Put the finished trials of ``args.csv`` into the empty ``study``; the number restored.

    The distributions are the search space's own (its sampler run once on a throwaway trial), so a cell
    goes back as the value the sampler proposed (``"True"`` as ``True``, ``"512"`` as ``512``).
    """
    if study.trials or not args.csv.exists():
        return 0
    with open(args.csv, newline="") as fh:
        rows = [row for row in csv.DictReader(fh) if row.get("state") in ("COMPLETE", "PRUNED")]
    if not rows:
        return 0
    recorded = json.loads(args.best.read_text()) if args.best.exists() else {}
    for row in rows:
        for name, wanted in (("scenario", args.scenario), ("budget", args.budget), ("space", args.space)):
            have = row.get(name) or recorded.get(name)
            if have is None or str(have) != str(wanted):
                raise SystemExit(
                    f"{args.csv}: trial {row['number']} was run with {name}={have} (the command: {wanted}); "
                    f"pass --csv and --storage of a new study, or the study's own arguments"
                )
        env = json.loads(row["env_overrides"]) if row.get("env_overrides") else recorded.get("env_overrides", {})
        if env != args.env_overrides:
            raise SystemExit(f"{args.csv}: trial {row['number']} was run with --env {env}, not {args.env_overrides}")
    probe = optuna.create_study().ask()
    SPACES[args.space](probe, args.budget)
    space = probe.distributions
    for row in rows:
        params, distributions = {}, {}
        for name, distribution in space.items():
            cell = row.get(f"params_{name}", "")
            if cell == "":
                continue
            if isinstance(distribution, optuna.distributions.CategoricalDistribution):
                matches = [c for c in distribution.choices if str(c) == cell]
                if not matches:
                    raise SystemExit(f"{args.csv}: trial {row['number']}: {name}={cell!r} is not in {distribution}")
                params[name] = matches[0]
            elif isinstance(distribution, optuna.distributions.IntDistribution):
                params[name] = int(cell)
            else:
                params[name] = float(cell)
            distributions[name] = distribution
        curve = json.loads(row.get("curve") or "[]")
        pruned = row["state"] == "PRUNED"
        study.add_trial(
            optuna.trial.create_trial(
                state=optuna.trial.TrialState.PRUNED if pruned else optuna.trial.TrialState.COMPLETE,
                value=None if pruned else float(row["value"]),
                params=params,
                distributions=distributions,
                intermediate_values={int(step): float(rate) for step, rate in curve if int(step) > 0},
                user_attrs={
                    "curve": curve,
                    "final_return": float(row["final_return"]) if row.get("final_return") else None,
                    "critic_state": row.get("critic_state") or "global",
                    "env_overrides": env,
                    "duration_s": float(row["duration_s"]) if row.get("duration_s") else None,
                },
            )
        )
    return len(rows)


def write_outputs(study: optuna.Study, csv_path: Path, best_path: Path, args: argparse.Namespace) -> None:
    """The study's trials as CSV and its best trial as JSON (both atomically)."""
    names = sorted({name for t in study.trials for name in t.params})
    rows = []
    for t in study.trials:
        duration = t.duration.total_seconds() if t.duration is not None else None
        duration = t.user_attrs.get("duration_s", duration)  # a trial restored from the CSV keeps its own
        row = {"number": t.number, "state": t.state.name, "value": t.value, "duration_s": duration}
        row.update({f"params_{name}": t.params.get(name) for name in names})
        row["final_return"] = t.user_attrs.get("final_return")
        row["critic_state"] = t.user_attrs.get("critic_state", "global")  # trials before the option ran "global"
        row["curve"] = json.dumps(t.user_attrs.get("curve", []))  # [[agent-steps, detection rate], ...]
        # what the trial was run under: a study rebuilt from this file (restore_from_csv) checks them
        row.update({"scenario": args.scenario, "budget": args.budget, "space": args.space})
        row["env_overrides"] = json.dumps(t.user_attrs.get("env_overrides", args.env_overrides))
        rows.append(row)

    def write(tmp: str) -> None:
        with open(tmp, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["number"])
            writer.writeheader()
            writer.writerows(rows)

    atomic_write(csv_path, write)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not done:
        return
    best = study.best_trial
    record = {
        "study": study.study_name,
        "scenario": args.scenario,
        "budget": args.budget,
        "eval_episodes": args.eval_episodes,
        "eval_seed": EVAL_SEED,
        "space": args.space,
        "objective": "mean detection rate of the last evaluation",
        "env_overrides": best.user_attrs.get("env_overrides", {}),
        "critic_state": best.user_attrs.get("critic_state", "global"),
        "n_complete": len(done),
        "n_pruned": sum(t.state == optuna.trial.TrialState.PRUNED for t in study.trials),
        "best_number": best.number,
        "best_value": best.value,
        "best_params": best.params,
        "best_curve": best.user_attrs.get("curve"),
    }
    atomic_write(best_path, lambda tmp: Path(tmp).write_text(json.dumps(record, indent=2) + "\n"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--space", choices=sorted(SPACES), default="learner", help="the search space (docstring)")
    parser.add_argument("--trials", type=int, default=24, help="trials in all (complete + pruned), every process")
    parser.add_argument("--budget", type=int, default=None, help="agent-steps per trial (learner 3M, legacy 400k)")
    parser.add_argument("--eval-every", type=int, default=None, help="agent-steps between evaluations (500k / 100k)")
    parser.add_argument("--eval-episodes", type=int, default=30, help="episodes per evaluation")
    parser.add_argument("--scenario", default="4v6")
    parser.add_argument("--study", default=None, help="study name inside the storage (learner-4v6 / mappo-4v6)")
    parser.add_argument("--storage", type=Path, default=None, help="results/tuning/<learner|mappo>_4v6.db")
    parser.add_argument("--csv", type=Path, default=None, help="results/tuning/<learner|mappo>_4v6_trials.csv")
    parser.add_argument("--best", type=Path, default=None, help="results/tuning/<learner|mappo>_4v6_best.json")
    parser.add_argument("--sampler-seed", type=int, default=0)
    parser.add_argument("--env", nargs="*", default=[], help="SearchConfig overrides KEY=VALUE for every trial")
    args = parser.parse_args()
    stem = "learner_4v6" if args.space == "learner" else "mappo_4v6"  # the legacy study keeps its files' names
    defaults = {
        "budget": 3_000_000 if args.space == "learner" else 400_000,
        "eval_every": 500_000 if args.space == "learner" else 100_000,
        "study": stem.replace("_", "-"),
        "storage": Path(f"results/tuning/{stem}.db"),
        "csv": Path(f"results/tuning/{stem}_trials.csv"),
        "best": Path(f"results/tuning/{stem}_best.json"),
    }
    for name, value in defaults.items():
        if getattr(args, name) is None:
            setattr(args, name, value)
    try:
        args.env_overrides = parse_overrides(args.env, "--env")
        make_config(args.scenario, **args.env_overrides)
    except (TypeError, ValueError) as err:
        parser.error(str(err))
    for name in ("trials", "budget", "eval_every", "eval_episodes"):
        value = getattr(args, name)
        if value < (0 if name == "trials" else 1):
            parser.error(f"--{name.replace('_', '-')} must be >= {0 if name == 'trials' else 1}, got {value}")
    if args.eval_every > args.budget:
        parser.error(f"--eval-every ({args.eval_every}) must be <= --budget ({args.budget}), or nothing is pruned")
    args.storage.parent.mkdir(parents=True, exist_ok=True)
    storage = f"sqlite:///{args.storage}"
    study = optuna.create_study(
        study_name=args.study,
        storage=storage,
        load_if_exists=True,
        direction="maximize",
        pruner=optuna.pruners.MedianPruner(n_startup_trials=5 if args.space == "legacy" else 3, n_warmup_steps=0),
    )
    restored = restore_from_csv(study, args)
    if restored:
        print(f"{args.storage} had no trials: {restored} finished trials restored from {args.csv}")
    # seeded by the trials already there: a resumed (or second) process does not repeat the first proposals
    study.sampler = optuna.samplers.TPESampler(seed=args.sampler_seed + len(study.trials), n_startup_trials=8)
    finished = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    if args.space == "learner" and not study.trials:
        study.enqueue_trial(DEFAULT_LEARNER)  # the baseline, on the study's own seeds and episodes
    remaining = args.trials - sum(t.state in finished for t in study.trials)
    if remaining > 0:
        study.optimize(
            lambda trial: objective(trial, args),
            callbacks=[
                optuna.study.MaxTrialsCallback(args.trials, states=finished),
                lambda study, _trial: write_outputs(study, args.csv, args.best, args),
            ],
            catch=(),
        )
    write_outputs(study, args.csv, args.best, args)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    print(f"{len(study.trials)} trials ({len(done)} complete) in {args.storage}; CSV {args.csv}")
    if done:
        print(f"best: trial {study.best_trial.number}, detection {study.best_value:.3f}, {study.best_params}")


if __name__ == "__main__":
    main()
