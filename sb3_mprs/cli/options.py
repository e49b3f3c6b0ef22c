"""The options of each ``sb3-mprs`` subcommand: one frozen dataclass per subcommand, which tyro turns into its parser.

Each field is an option and its docstring the option's ``--help`` (the tables of the docs' command-line
page are generated from them too).  ``__post_init__`` checks the values the moment tyro builds the
object, so a bad value is a usage error (exit 2) before anything runs, and the classes that make runs
build their spec here: :meth:`Train.run_spec` (a :class:`~sb3_mprs.experiments.RunSpec`) and
:meth:`Reproduce.experiment_spec` (an :class:`~sb3_mprs.experiments.ExperimentSpec`).  Their ``KEY=VALUE``
options are the fields of one base class, :class:`OverrideOptions`, read by
:mod:`sb3_mprs.experiments.overrides`.

No torch or Stable-Baselines3 import: parsing and checking the options loads neither.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, TypeVar

from tyro.conf import Positional

from sb3_mprs._validation import SEED_MAX, check_int
from sb3_mprs.cli.flags import as_flags
from sb3_mprs.cli.inputs import (
    check_folder_slot,
    check_no_folders,
    check_not_input,
    check_out_dir,
    check_out_file,
    check_policy,
)
from sb3_mprs.cli.overrides import OverrideOptions, heuristic_options, world_config
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.experiments import methods
from sb3_mprs.experiments.overrides import (
    parse_scenario_budgets,
)
from sb3_mprs.experiments.spec import (
    BENCHMARL_METHODS,
    EVAL_SEED,
    EXPERIMENTS,
    ExperimentSpec,
    RunSpec,
    experiment,
)
from sb3_mprs.experiments.spec.differences import first_differences, spec_differences

# The choices, spelled out for the type checker and the help; tests/test_cli.py checks that they match
# SCENARIOS, METHODS and TRAINABLE_METHODS.  The experiments' are the catalogue's names (EXPERIMENTS).
Scenario = Literal["2v3", "4v6", "6v9", "field"]
Method = Literal[
    "mprs",
    "no_warmup",
    "fixed",
    "edge",
    "pmax",
    "pcov",
    "none",
    "ippo",
    "qmix",
    "masac",
    "scanline",
    "greedy",
    "random",
    "oracle",
]
TrainableMethod = Literal["mprs", "no_warmup", "fixed", "edge", "pmax", "pcov", "none", "ippo", "qmix", "masac"]
if TYPE_CHECKING:
    ExperimentName = str
else:  # tyro reads the choices from the Literal
    ExperimentName = Literal[tuple(EXPERIMENTS)]

_F = TypeVar("_F", bound=Callable[..., Any])

TRAIN_FILES = (methods.MODEL, "spec.json", "results.csv", "progress.csv", "trajectory.json")
"""The files ``train`` writes into its ``--out-dir`` (the runner's names: tests/test_faults.py checks them)."""
EXPERIMENT_FILES = ("results.csv", "experiment.json")
"""The files ``reproduce`` writes into ``--out-dir/<experiment>/``, last (the runner's
:data:`~sb3_mprs.experiments.runner.resume.EXPERIMENT_FILES`: tests/test_faults.py checks them)."""


def _checks(method: _F) -> _F:
    """Wrap a ``__post_init__``: a ``TypeError`` of a check becomes a ``ValueError`` (tyro reports those as usage),
    and the library's names of the fields in its message the flags of these options (:func:`~.flags.as_flags`)."""

    @functools.wraps(method)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            return method(self, *args, **kwargs)
        except (TypeError, ValueError) as err:
            raise ValueError(as_flags(str(err), type(self))) from err

    return wrapper  # type: ignore[return-value]


def _check_copies_fit(config: SearchConfig, n_envs: int, n_steps: int | None = None) -> None:
    """A usage error when ``--n-envs`` copies of the world, or a rollout of ``--algo n_steps``, would not fit the
    memory limits the library applies (the VecEnv's, the rollout buffer's)."""
    from sb3_mprs.experiments.model_file import model_spaces
    from sb3_mprs.mprs_ppo.arguments import check_rollout_memory
    from sb3_mprs.vec_env.memory import DEFAULT_MAX_MEMORY_BYTES, estimate_nbytes, format_bytes

    if n_steps is not None:
        try:
            check_rollout_memory(n_steps, n_envs * config.n_uavs, model_spaces(config)[0])
        except ValueError as err:
            raise ValueError(f"--algo {err}") from None

    total = estimate_nbytes(config, n_envs)
    if total > DEFAULT_MAX_MEMORY_BYTES:
        fit = max(1, DEFAULT_MAX_MEMORY_BYTES // (total // n_envs))
        raise ValueError(
            f"--n-envs {n_envs} copies of this world would hold about {format_bytes(total)}, above the "
            f"{format_bytes(DEFAULT_MAX_MEMORY_BYTES)} a VecEnv may take; give --n-envs {fit} or fewer"
        )


# ------------------------------------------------------------------------------ the subcommands


@dataclass(frozen=True)
class Train(OverrideOptions):
    """Train one method on a scenario; write model.zip, SB3 logs (progress.csv) and results.csv to --out-dir."""

    method: TrainableMethod = "mprs"
    """method to train: a shaping preset (mprs, no_warmup, fixed, edge, pmax, pcov, none = MAPPO, ippo) or a BenchMARL algorithm (qmix, masac; needs the benchmarl extra)"""  # noqa: E501
    scenario: Scenario = "4v6"
    """task scale"""
    budget: int = 1_000_000
    """training budget in agent-steps (one step of one UAV)"""
    seed: int = 0
    """training seed"""
    n_envs: int = 8
    """env copies collected in parallel (each holds every UAV)"""
    eval_every: int = 0
    """agent-steps between evaluations during training (0: evaluate at the start and the end only)"""
    eval_episodes: int = 20
    """episodes per evaluation"""
    eval_seed: int = EVAL_SEED
    """seed of the first evaluation episode"""
    out_dir: Path = Path("outputs/train")
    """output folder"""
    tensorboard: bool = False
    """also write TensorBoard events"""
    progress: bool = True
    """show a progress bar"""
    final_eval_episodes: int | None = None
    """episodes of one more evaluation of the trained model after training (more than --eval-episodes); None: the last evaluation is the final one"""  # noqa: E501
    overwrite: bool = False
    """replace a run of another spec already in --out-dir (without it, that is a usage error)"""

    @_checks
    def __post_init__(self) -> None:
        spec = self.run_spec()  # validate every value now, so a bad one is a usage error (exit 2)
        _check_copies_fit(spec.search_config(), self.n_envs, spec.algo_overrides.get("n_steps"))
        check_out_dir("--out-dir", self.out_dir)
        check_no_folders("--out-dir", self.out_dir, TRAIN_FILES)
        recorded = self.out_dir / "spec.json"
        if not self.overwrite and recorded.is_file():
            try:
                old = json.loads(recorded.read_text())
            except (OSError, ValueError) as err:
                raise ValueError(
                    f"--out-dir {str(self.out_dir)!r} holds an unreadable {recorded.name} ({err}); give "
                    f"a new --out-dir, or --overwrite to replace what is there"
                ) from err
            diff = spec_differences(old if isinstance(old, dict) else {}, spec)
            if diff:
                raise ValueError(
                    f"--out-dir {str(self.out_dir)!r} holds a run of another spec ({first_differences(diff)}); "
                    f"give a new --out-dir, or --overwrite to replace it"
                )

    def run_spec(self) -> RunSpec:
        """The :class:`~sb3_mprs.experiments.RunSpec` of this run."""
        takes = methods.get(self.method).kind.overrides
        if (self.algo or self.shaping) and "algo_overrides" not in takes:
            raise ValueError(f"--algo and --shaping apply to the SB3 methods, not to {self.method!r}")
        self.check_shaping_applies((self.method,), f"--method {self.method}")
        option = self.benchmarl_option_given()
        if option is not None and "benchmarl_overrides" not in takes:
            raise ValueError(
                f"{option} applies to the BenchMARL methods ({', '.join(BENCHMARL_METHODS)}), not to {self.method!r}"
            )
        overrides = self.spec_overrides((self.method,))
        for name in ("benchmarl_algorithm_overrides", "benchmarl_task_overrides"):  # per algorithm: this run's entry
            overrides[name] = overrides[name].get(self.method, {})
        shared = {k: v for k, v in overrides["benchmarl_overrides"].items() if k not in BENCHMARL_METHODS}
        overrides["benchmarl_overrides"] = {**shared, **overrides["benchmarl_overrides"].get(self.method, {})}
        return RunSpec(
            method=self.method,
            scenario=self.scenario,
            seed=self.seed,
            budget=self.budget,
            eval_every=self.eval_every,
            eval_episodes=self.eval_episodes,
            n_envs=self.n_envs,
            eval_seed=self.eval_seed,
            final_eval_episodes=self.final_eval_episodes,
            **overrides,
        )


@dataclass(frozen=True)
class Evaluate:
    """Score a saved model or a heuristic on fixed episodes; print mean and 95% bootstrap CI of each metric."""

    policy: Positional[str]
    """a saved model (.zip from train or reproduce) or a heuristic: scanline, greedy, random, oracle (the ceiling)"""
    scenario: Scenario = "4v6"
    """task scale (must match the model's)"""
    episodes: int = 100
    """evaluation episodes"""
    seed: int = EVAL_SEED
    """seed of the first episode (episodes are seeded seed, seed + 1, ...)"""
    cooperative: int | None = None
    """fly only this many UAVs with the policy, the rest random (Table 6); None: all"""
    stochastic: bool = False
    """sample actions instead of taking the most likely one"""
    out: Path | None = None
    """also write the per-episode rows to this CSV"""
    env: tuple[str, ...] = ()
    """SearchConfig overrides, KEY=VALUE"""
    heuristic: tuple[str, ...] = ()
    """options of the heuristic's policy, KEY=VALUE (scanline: pattern=rings|rows, inset=2)"""

    @_checks
    def __post_init__(self) -> None:
        check_policy(self.policy)
        heuristic_options(self.policy, self.heuristic)
        check_out_file("--out", self.out)
        check_not_input("--out", self.out, self.policy, "evaluated")
        check_int("--episodes", self.episodes, 1, SEED_MAX)
        check_int("--seed", self.seed, 0, SEED_MAX)
        config = world_config(self.scenario, self.env)
        check_int(f"--cooperative (UAVs of {self.scenario})", self.cooperative, 0, config.n_uavs, allow_none=True)


@dataclass(frozen=True)
class Render:
    """Fly one episode with a saved model or a heuristic; save a GIF and a trajectory still."""

    policy: Positional[str]
    """a saved model (.zip) or a heuristic: scanline, greedy, random, oracle (the ceiling)"""
    scenario: Scenario = "4v6"
    """task scale (must match the model's)"""
    seed: int = EVAL_SEED
    """episode seed"""
    gif: Path | None = Path("episode.gif")
    """GIF of the episode (None: not written)"""
    png: Path | None = Path("trajectory.png")
    """still of the last step with the paths flown (None: not written)"""
    env: tuple[str, ...] = ()
    """SearchConfig overrides, KEY=VALUE"""
    heuristic: tuple[str, ...] = ()
    """options of the heuristic's policy, KEY=VALUE (scanline: pattern=rings|rows, inset=2)"""

    @_checks
    def __post_init__(self) -> None:
        check_policy(self.policy)
        heuristic_options(self.policy, self.heuristic)
        check_int("--seed", self.seed, 0, SEED_MAX)
        world_config(self.scenario, self.env)
        if self.gif is None and self.png is None:
            raise ValueError("render needs --gif or --png (both are None)")
        for option, path in (("--gif", self.gif), ("--png", self.png)):
            check_out_file(option, path)
            check_not_input(option, path, self.policy, "rendered")
        if self.gif is not None and self.png is not None and self.gif.resolve() == self.png.resolve():
            raise ValueError(
                f"--gif and --png are the same path ({str(self.gif)!r}): the still would overwrite the GIF; give two "
                f"paths, or None for the one not wanted"
            )


@dataclass(frozen=True)
class Reproduce(OverrideOptions):
    """Run one of the paper's experiments (resumable) and write its report (markdown + figures)."""

    target: Positional[ExperimentName]
    """experiment: table3 (methods), table5 (ablations), table6 (cooperation), fig10 (weights), fig12 (scales)"""
    full: bool = False
    """the full budget (3M agent-steps, 10 seeds) instead of the quick one (1M, 5 seeds)"""
    paper: bool = False
    """the paper-scale budget (5M agent-steps, 10 seeds, 50 episodes every 100k, the final evaluation on 200)"""
    budget: int | None = None
    """agent-steps per run; None: the quick (1M), full (3M) or paper-scale (5M) budget; fig12: per 4v6 run, the other scenarios get it scaled by their UAVs (2v3 half, 6v9 1.5x)"""  # noqa: E501
    scenario_budget: tuple[str, ...] = ()
    """per-scenario budgets instead of --budget, SCENARIO=AGENT_STEPS (2v3=2500000 6v9=7500000), evaluated as many times (--eval-every scaled in proportion): new runs, other ids; given, it replaces fig12's scaling"""  # noqa: E501
    scale_budgets: bool = True
    """fig12: scale the 2v3 and 6v9 budgets from 4v6's by their number of UAVs (--no-scale-budgets: --budget for every scenario)"""  # noqa: E501
    seeds: tuple[int, ...] | None = None
    """training seeds; None: 0..4 (quick) or 0..9 (full)"""
    methods: tuple[Method, ...] | None = None
    """methods to run; None: the experiment's own"""
    eval_every: int | None = None
    """agent-steps between evaluations; None: budget / 25 (quick) or budget / 50 (full)"""
    eval_episodes: int | None = None
    """episodes per evaluation; None: 20 (quick) or 50 (full)"""
    final_eval_episodes: int | None = None
    """episodes of one more evaluation of each trained model after training, and of each heuristic's and cooperation run's single evaluation (more than --eval-episodes): new runs, other ids; None: the last periodic evaluation is the final one"""  # noqa: E501
    n_envs: int = 8
    """env copies per SB3 run"""
    backend: Literal["local", "ray"] = "local"
    """local process pool, or Ray (pip install sb3_mprs[ray])"""
    workers: int | None = None
    """parallel runs; None: the CPU count; 0: one after the other in this process"""
    address: str | None = None
    """Ray cluster address ("auto", "ray://host:10001"); None: start a local cluster"""
    out_dir: Path = Path("outputs/experiments")
    """where the runs go (shared between experiments: a run needed twice is done once)"""
    report_dir: Path = Path("docs/results")
    """where the report goes"""
    report: bool = True
    """write the report after the runs"""
    report_only: bool = False
    """train nothing: rewrite the experiment's results.csv and the report from the runs already finished"""
    progress: bool = True
    """show a progress bar over the runs"""
    tensorboard: bool = False
    """also write TensorBoard events for each SB3 run"""
    checkpoint_every: int | None = None
    """agent-steps between checkpoints of a learned or BenchMARL run (a killed run resumes from the last); None: budget / 20 (BenchMARL: / 5), rounded up to --eval-every"""  # noqa: E501
    wait: bool = True
    """after its own runs, wait for the runs that other runners on --out-dir hold (--no-wait: list them, exit 0)"""
    keep_damaged: bool = False
    """leave a finished run whose files do not match its done.json as it is (reported, skipped, out of the tables); default: set it aside and redo it"""  # noqa: E501

    @_checks
    def __post_init__(self) -> None:
        if self.report_only and not self.report:
            raise ValueError(
                "--report-only rewrites the report from the finished runs and --no-report writes none: give one of "
                "them (--no-report alone runs the experiment without a report)"
            )
        check_out_dir("--out-dir", self.out_dir)
        runs = self.out_dir / "runs"
        if runs.exists() and not runs.is_dir():
            raise ValueError(
                f"--out-dir {str(self.out_dir)!r} holds a file named runs, where the run folders go; move it, or give "
                f"another --out-dir"
            )
        check_folder_slot("--out-dir", self.out_dir, "runs", "the run folders")
        check_folder_slot("--out-dir", self.out_dir, self.target, "the experiment's folder")
        if self.report or self.report_only:
            check_out_dir("--report-dir", self.report_dir)
        spec = self.experiment_spec()
        check_no_folders("--out-dir", self.out_dir, [f"{spec.name}/{name}" for name in EXPERIMENT_FILES])
        check_int("--workers", self.workers, 0, allow_none=True)
        check_int("--checkpoint-every", self.checkpoint_every, 0, allow_none=True)
        if self.backend == "ray" and self.workers == 0:
            raise ValueError(
                "--workers 0 (in this process) is for --backend local; give --workers 1 or more with --backend ray"
            )
        if self.address is not None and self.backend != "ray":
            raise ValueError(
                f"--address is for --backend ray, got --address {self.address} with --backend {self.backend}"
            )

    def experiment_spec(self) -> ExperimentSpec:
        """The :class:`~sb3_mprs.experiments.ExperimentSpec`."""
        chosen = EXPERIMENTS[self.target].methods if self.methods is None else self.methods
        algorithms = tuple(m for m in chosen if m in BENCHMARL_METHODS)
        option = self.benchmarl_option_given()
        if option is not None and not algorithms:
            raise ValueError(
                f"{option} applies to the qmix/masac runs, and {self.target} runs none of them "
                f"(methods {', '.join(chosen)})"
            )
        if (self.algo or self.shaping) and not any("algo_overrides" in methods.get(m).kind.overrides for m in chosen):
            raise ValueError(
                f"--algo and --shaping apply to the SB3 runs, and {self.target} runs none of them "
                f"(methods {', '.join(chosen)})"
            )
        self.check_shaping_applies(chosen, f"{self.target}'s runs")
        if self.full and self.paper:
            raise ValueError("--full and --paper are two budgets: give one of them")
        check_int("--budget", self.budget, 1, allow_none=True)  # (the library names it "experiment budget")
        extra: dict[str, Any] = {}
        if self.final_eval_episodes is not None or not self.paper:  # the paper budget brings its own
            extra["final_eval_episodes"] = self.final_eval_episodes
        if self.scenario_budget:
            extra["scenario_budgets"] = parse_scenario_budgets(
                self.scenario_budget, "--scenario-budget", EXPERIMENTS[self.target].scenarios
            )
        elif not self.scale_budgets:
            extra["scenario_budgets"] = {}  # one budget for every scenario (None: the experiment's scaling)
        return experiment(
            self.target,
            quick=not self.full,
            scale="paper" if self.paper else None,
            budget=self.budget,
            seeds=self.seeds,
            eval_every=self.eval_every,
            eval_episodes=self.eval_episodes,
            methods=self.methods,
            n_envs=self.n_envs,
            **self.spec_overrides(algorithms),
            **extra,
        )


@dataclass(frozen=True)
class Bench:
    """Measure training and evaluation speed with --workers concurrent processes; estimate experiment wall times."""

    experiments: tuple[ExperimentName, ...] = ("table3", "table5")
    """experiments to estimate (at the quick budget unless --full)"""
    full: bool = False
    """estimate the full budget"""
    workers: int = 2
    """concurrent runs (as with reproduce --workers)"""
    timesteps: int = 32_768
    """agent-steps trained per worker for the measurement"""
    episodes: int = 20
    """evaluation episodes timed per worker"""

    @_checks
    def __post_init__(self) -> None:
        if not self.experiments:
            raise ValueError(f"--experiments must not be empty; give one or more of {', '.join(EXPERIMENTS)}")
        if len(set(self.experiments)) != len(self.experiments):
            twice = sorted({name for name in self.experiments if self.experiments.count(name) > 1})
            raise ValueError(f"--experiments has duplicates: {', '.join(twice)} given more than once; give each once")
        check_int("--workers", self.workers, 1)
        check_int("--timesteps", self.timesteps, 1)
        check_int("--episodes", self.episodes, 1, SEED_MAX)


SUBCOMMANDS: dict[str, type] = {
    "train": Train,
    "evaluate": Evaluate,
    "render": Render,
    "reproduce": Reproduce,
    "bench": Bench,
}
"""Subcommand name -> its options dataclass."""
