"""What each ``sb3-mprs`` subcommand does with its options: build the spec or the policy, call the library, print.

One function per subcommand (:data:`HANDLERS`), each ``handler(options, argv) -> exit status``.  The library
is imported inside them, once the command line has been parsed.  A mistake found only now (a model file
that does not fit the world, an ``--out-dir`` another ``train`` holds) is a :class:`UsageError`, or the
library's :class:`~sb3_mprs.experiments.model_file.ModelFileError`; :func:`sb3_mprs.cli.main` prints either
as one line and exits 2.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from sb3_mprs.cli.options import Bench, Evaluate, Render, Reproduce, Train, heuristic_options, world_config
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.experiments import methods
from sb3_mprs.experiments.spec import HEURISTIC_METHODS, experiment


class UsageError(ValueError):
    """A mistake in the command line or in the files it names; ``main`` prints it as one line and exits 2."""


def load_policy(
    policy: str,
    config: SearchConfig,
    seed: int,
    scenario: str,
    env: Sequence[str] = (),
    heuristic: Sequence[str] = (),
) -> Any:
    """A heuristic of the registry, built for ``config``, or the saved SB3 model at path ``policy``.

    A model is checked before it is loaded (:func:`~sb3_mprs.experiments.methods.load_model`), so a bad file
    or a model of another scenario is a :class:`~sb3_mprs.experiments.model_file.ModelFileError` naming both
    sides rather than an error deep inside SB3.

    :param policy: a heuristic's name or a model zip
    :param config: the world of ``--scenario`` and ``--env``
    :param seed: the heuristic's seed
    :param scenario: ``--scenario``, for the messages
    :param env: the ``--env`` pairs, for the messages
    :param heuristic: the ``--heuristic`` pairs, options of the heuristic
    """
    if policy in HEURISTIC_METHODS:
        return methods.get(policy).make(config, seed=seed, **heuristic_options(policy, heuristic))
    world = "scenario " + scenario + (" --env " + " ".join(env) if env else "")
    return methods.load_model(Path(policy), config, world)


# ------------------------------------------------------------------------------ subcommands
TRAIN_LOCK = ".sb3-mprs-train.lock"
"""Lock file that ``sb3-mprs train`` holds in its ``--out-dir`` while it writes there."""


def train(args: Train, argv: Sequence[str]) -> int:
    """``sb3-mprs train``: one run into ``--out-dir``, which it holds a lock on while it writes there."""
    from sb3_mprs.experiments.lock import Claimed, RunLock, UnreadableLock
    from sb3_mprs.experiments.runner import execute

    spec = args.run_spec()
    args.out_dir.mkdir(parents=True, exist_ok=True)
    try:
        lock = RunLock(args.out_dir / TRAIN_LOCK).acquire()
    except Claimed as claimed:
        who = claimed.owner.describe() if claimed.owner is not None else "another process"
        raise UsageError(
            f"--out-dir {str(args.out_dir)!r} is being written by another sb3-mprs train ({who}); "
            f"wait for it to finish, or give another --out-dir"
        ) from claimed
    except UnreadableLock as err:  # not the lock of a live train: said at once
        raise UsageError(f"--out-dir {str(args.out_dir)!r}: {err}") from err
    try:
        rows = execute(spec, args.out_dir, tensorboard=args.tensorboard, progress=args.progress)
    finally:
        lock.release()
    final = rows[-1]
    print(
        f"{spec.method} on {spec.scenario}, {final['timesteps']:,} agent-steps, seed {spec.seed}; "
        f"{final['n_episodes']} evaluation episodes:"
    )
    for metric in ("detection_rate", "global_return", "episode_length"):
        print(f"  {metric:<16} {final[metric]:.3f} [{final[metric + '_ci_low']:.3f}, {final[metric + '_ci_high']:.3f}]")
    if final.get("weight_edge") is not None:
        print(
            f"  fusion weights   edge {final['weight_edge']:.3f}, pmax {final['weight_pmax']:.3f}, "
            f"pcov {final['weight_pcov']:.3f}"
        )
        note = shaping_note(spec, args.out_dir)
        if note:
            print(f"  {note}")
    print(f"wrote {args.out_dir}/ (model.zip, progress.csv, results.csv)")
    return 0


def shaping_note(spec: Any, run_dir: Path) -> str | None:
    """A line saying that the run's shaping never became active (it ended inside the warm-up), or ``None``.

    Read from the run's ``progress.csv`` (SB3's logger: ``shaping/active`` after every rollout).
    """
    from sb3_mprs.experiments import progress_log

    shaping, _ = spec.shaping_config()
    if not shaping.enabled:
        return None
    try:
        rows = progress_log.read_progress(run_dir)
    except (FileNotFoundError, ValueError):
        return None
    active = [float(r["shaping/active"]) for r in rows if r.get("shaping/active") not in (None, "")]
    if any(a > 0 for a in active):
        return None
    return (
        f"shaping never became active: the run ended after {len(active)} rollouts, inside the warm-up of "
        f"{shaping.warmup_rollouts} (warmup_rollouts); the fusion weights above are the initial ones and the "
        f"run trained on the base reward only"
    )


def evaluate(args: Evaluate, argv: Sequence[str]) -> int:
    """``sb3-mprs evaluate``: the metrics of a policy on fixed episodes, optionally their rows as a CSV."""
    from sb3_mprs.baselines import MixedTeamPolicy
    from sb3_mprs.evaluation import METRICS, evaluate
    from sb3_mprs.experiments.storage import write_rows

    config = world_config(args.scenario, args.env)
    policy = load_policy(args.policy, config, args.seed, args.scenario, args.env, args.heuristic)
    if args.cooperative is not None:
        policy = MixedTeamPolicy(policy, args.cooperative, config, seed=args.seed)
    result = evaluate(policy, config, n_episodes=args.episodes, seed=args.seed, deterministic=not args.stochastic)
    who = args.policy if args.cooperative is None else f"{args.policy} ({args.cooperative} of {config.n_uavs} UAVs)"
    print(f"{who} on {args.scenario}, {args.episodes} episodes from seed {args.seed}:")
    for metric in METRICS:
        if metric in result.summary:
            print(f"  {metric:<22} {result.row(metric)}")
    if args.out is not None:
        fields = list(result.episodes[0])
        write_rows(args.out, result.episodes, fields)
        print(f"wrote {args.out}")
    return 0


def render(args: Render, argv: Sequence[str]) -> int:
    """``sb3-mprs render``: one episode of a policy, as a GIF and/or a still."""
    from sb3_mprs.experiments import trajectory

    config = world_config(args.scenario, args.env)
    policy = load_policy(args.policy, config, args.seed, args.scenario, args.env, args.heuristic)
    flown = trajectory.record(policy, config, args.seed)  # fly once, then draw the recorded episode
    metrics = trajectory.render(flown, path_gif=args.gif, path_png=args.png)
    print(
        f"{args.policy} on {args.scenario}, episode {args.seed}: {metrics['n_found']} of {config.n_targets} found "
        f"in {metrics['episode_length']} steps; wrote {', '.join(str(p) for p in (args.gif, args.png) if p)}"
    )
    return 0


def reproduce(args: Reproduce, argv: Sequence[str]) -> int:
    """``sb3-mprs reproduce``: the runs of an experiment (resumable), then its report."""
    from sb3_mprs.experiments.report import write_report
    from sb3_mprs.experiments.runner import collect, has_runs, run_experiment

    spec = args.experiment_spec()
    if args.report_only and not has_runs(spec, args.out_dir):  # a typo, or another command's folder
        raise UsageError(
            f"--out-dir {str(args.out_dir)!r} holds no runs of {spec.name} (none of its {len(spec.runs())} run "
            f"folders, finished or not, is in {args.out_dir / 'runs'}): --report-only reports the runs a reproduce "
            f"made there; give that --out-dir (nothing was written)"
        )
    if args.report_only:
        rows = collect(spec, args.out_dir, keep_damaged=args.keep_damaged)
        print(f"{spec.name}: {len(rows)} row(s) from the finished runs in {args.out_dir / spec.name / 'results.csv'}")
    else:
        result = run_experiment(
            spec,
            args.out_dir,
            backend=args.backend,
            workers=args.workers,
            address=args.address,
            progress=args.progress,
            tensorboard=args.tensorboard,
            wait=args.wait,
            on_wait=lambda line: print(f"sb3-mprs: {line}", file=sys.stderr),
            checkpoint_every=args.checkpoint_every,
            keep_damaged=args.keep_damaged,
        )
        others = f"{len(result.by_others)} by another runner, " if result.by_others else ""
        # the spec's own runs this call did not run (a cooperation run's training run may be run too, not counted)
        done_now = {*result.executed, *result.by_others, *result.pending}
        rest = sum(1 for run in spec.runs() if run.run_id not in done_now)
        print(
            f"{spec.name}: {len(result.executed)} run(s) executed, {others}{rest} already finished or skipped; "
            f"rows in {args.out_dir / spec.name / 'results.csv'}"
        )
        for note in sorted(set(result.skipped.values())):
            print(f"  skipped: {note}")
        if result.pending:
            print(
                f"  {len(result.pending)} run(s) still running in other processes (their rows are missing; rerun, "
                f"or --report-only, once they finish):"
            )
            for run_id, who in result.pending.items():
                print(f"    {run_id}: {who}")
    if args.report or args.report_only:
        path = write_report(spec, args.out_dir, args.report_dir, command="sb3-mprs " + " ".join(argv))
        print(f"report: {path}")
    return 0


def bench(args: Bench, argv: Sequence[str]) -> int:
    """``sb3-mprs bench``: the measured speeds, and the wall times of experiments they give."""
    from sb3_mprs.experiments.bench import estimate, measure

    specs = [experiment(name, quick=not args.full) for name in args.experiments]
    scenarios = sorted({run.scenario for spec in specs for run in spec.runs()})
    speeds = {}
    for scenario in scenarios:
        speed = measure(scenario, args.timesteps, args.episodes, args.workers)
        speeds[scenario] = speed
        print(
            f"{scenario}: {speed.fps:,.0f} agent-steps/s per worker ({args.workers} at once), evaluation "
            f"{speed.eval_s_per_episode * 1e3:.0f} ms/episode, greedy planner "
            f"{speed.heuristic_s_per_episode * 1e3:.0f} ms/episode"
        )
    est = estimate(specs, speeds, args.workers)
    for name, (n_runs, new, seconds) in est["per_experiment"].items():
        print(
            f"{name}: {n_runs} runs, {new} to run (a run shared with an experiment above counts once), "
            f"about {seconds / 3600:.2f} h with {args.workers} workers"
        )
    print(f"total: about {est['total_seconds'] / 3600:.2f} h")
    if est["not_estimated"]:
        print(f"not estimated (BenchMARL): {len(est['not_estimated'])} run(s)")
    return 0


HANDLERS: dict[type, Callable[[Any, Sequence[str]], int]] = {
    Train: train,
    Evaluate: evaluate,
    Render: render,
    Reproduce: reproduce,
    Bench: bench,
}
"""Options dataclass -> the function that runs its subcommand."""
