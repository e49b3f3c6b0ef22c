"""``sb3-mprs``: train, evaluate, render, reproduce the paper's tables and figures, benchmark.

::

    sb3-mprs train --method mprs --scenario 4v6 --budget 1000000 --out-dir outputs/train/mprs
    sb3-mprs evaluate outputs/train/mprs/model.zip --scenario 4v6 --episodes 100
    sb3-mprs evaluate scanline --scenario 4v6
    sb3-mprs render outputs/train/mprs/model.zip --gif episode.gif --png trajectory.png
    sb3-mprs reproduce table3 --workers 2                   # quick budget, 5 seeds, report in docs/results/
    sb3-mprs reproduce table5 --full --backend ray --address auto
    sb3-mprs bench --experiments table3 table5 --workers 2

Every subcommand's options are the fields of its dataclass below (their docstrings are the
``--help``; `tyro <https://brentyi.github.io/tyro/>`_ builds the parser).

Errors are one line on stderr, ``sb3-mprs: error: <what is wrong and what to do>``, never a
traceback: a usage error (an unknown method, scenario, experiment or override key, a value of the
wrong type or out of range, an unreadable or mismatched model file, an ``--out-dir`` that is a file
or not writable, another spec under ``train``'s ``--out-dir``) exits with status 2, a failure while
running (a run that crashed, a file that could not be written) with 1, Ctrl-C with 130.  ``--debug``
anywhere on the line (or ``SB3_MPRS_DEBUG=1`` in the environment) prints the traceback too.

Trust boundary: a model ``.zip`` is unpickled when it is loaded, which can run code; the command
loads only the files named on its command line (and the run folders under ``--out-dir`` that it
wrote), so give it only files you trust.

``--env KEY=VALUE ...`` (several pairs after one flag) overrides :class:`~sb3_mprs.envs.SearchConfig`
fields, ``--algo`` :class:`~sb3_mprs.MPRSPPO` arguments, ``--shaping``
:class:`~sb3_mprs.ShapingConfig` fields, and for the ``qmix``/``masac`` runs ``--benchmarl`` BenchMARL
``ExperimentConfig`` fields, ``--benchmarl-algo`` the algorithm's config (``QmixConfig``,
``MasacConfig``; ``[ALGO.]KEY=VALUE``, e.g. ``masac.alpha_init=0.1``) and ``--benchmarl-model``
``MlpConfig`` fields; values are JSON (``--env grid_size=6 motion=uniform``, ``--benchmarl lr=0.0003``).
``--benchmarl-reward-scale FLOAT`` multiplies the training rewards of the ``qmix``/``masac`` runs (their
evaluations stay in the world's units).
``reproduce --scenario-budget SCENARIO=AGENT_STEPS ...`` gives scenarios their own budgets (``fig12`` scales
2v3's and 6v9's from 4v6's ``--budget`` by their number of UAVs unless ``--no-scale-budgets``).
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import os
import re
import sys
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar, Union

import tyro
from tyro.conf import Positional

from sb3_mprs._validation import check_bool, check_choice, check_int, check_real
from sb3_mprs.baselines.benchmarl_bridge import check_algorithm_overrides, check_model_overrides, check_reward_scale
from sb3_mprs.baselines.benchmarl_bridge import check_experiment_overrides as check_benchmarl_overrides
from sb3_mprs.experiments import methods
from sb3_mprs.experiments.spec import (
    BENCHMARL_METHODS,
    EVAL_SEED,
    EXPERIMENTS,
    FEATURES_EXTRACTOR_NAMES,
    HEURISTIC_METHODS,
    WARM_START_PLANNERS,
    RunSpec,
    experiment,
)

# The choices, spelled out for the type checker and the help; tests/test_cli.py checks that they match
# SCENARIOS, METHODS, TRAINABLE_METHODS and EXPERIMENTS.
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
ExperimentName = Literal["table3", "table5", "table6", "fig10", "fig12"]


DEBUG_FLAG = "--debug"
"""Anywhere on the command line: print the traceback of an error too."""
DEBUG_ENV = "SB3_MPRS_DEBUG"
"""Environment variable: ``SB3_MPRS_DEBUG=1`` does what ``--debug`` does."""
_DEBUG_HELP = f"{DEBUG_FLAG} (anywhere, or {DEBUG_ENV}=1): show the traceback of an error"


class UsageError(ValueError):
    """A mistake in the command line or in the files it names; ``main`` prints it as one line and exits 2."""


_F = TypeVar("_F", bound=Callable[..., Any])


def _checks(method: _F) -> _F:
    """Wrap a ``__post_init__``: a ``TypeError`` of a check becomes a ``ValueError`` (tyro reports those as usage)."""

    @functools.wraps(method)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return method(*args, **kwargs)
        except TypeError as err:
            raise ValueError(str(err)) from err

    return wrapper  # type: ignore[return-value]


def parse_overrides(items: Sequence[str], option: str) -> dict[str, Any]:
    """``["k=v", ...]`` -> ``{k: json.loads(v)}`` (a value that is not JSON stays a string).

    :param items: ``KEY=VALUE`` strings
    :param option: the option's name, for the error message
    :return: the overrides
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{option} takes KEY=VALUE pairs (e.g. {option} grid_size=6), got {item!r}")
        try:
            out[key] = json.loads(raw)
        except json.JSONDecodeError:
            out[key] = raw
    return out


def parse_algorithm_overrides(
    items: Sequence[str], option: str, algorithms: Sequence[str]
) -> dict[str, dict[str, Any]]:
    """``["[ALGO.]KEY=VALUE", ...]`` -> ``{algo: {key: value}}``, each checked against ``algo``'s config.

    QMIX and MASAC have different configs, so a key names its algorithm (``masac.alpha_init=0.1``); a
    key without one is for the only BenchMARL method of the runs.

    :param items: the pairs
    :param option: the option's name, for the messages (``--benchmarl-algo``)
    :param algorithms: the BenchMARL methods of the runs the option applies to
    :return: per algorithm, its overrides
    """
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key = item.partition("=")[0]
        algorithm, dot, name = key.partition(".")
        if "=" not in item or not key or (dot and not (algorithm and name)):
            raise ValueError(
                f"{option} takes [ALGO.]KEY=VALUE pairs (e.g. {option} masac.alpha_init=0.1), got {item!r}"
            )
        value = parse_overrides([item], option)[key]
        if not dot:
            if len(algorithms) != 1:
                raise ValueError(
                    f"{option} {item!r}: name the algorithm, as <algorithm>.{key}=VALUE (e.g. "
                    f"{algorithms[0] if algorithms else 'masac'}.{key}), since the runs hold "
                    f"{', '.join(algorithms) or 'no BenchMARL method'}"
                )
            algorithm, name = algorithms[0], key
        elif algorithm not in algorithms:
            raise ValueError(
                f"{option} {item!r}: {algorithm!r} is not a BenchMARL method of these runs; "
                f"they hold {', '.join(algorithms) or 'none'}"
            )
        out.setdefault(algorithm, {})[name] = value
    for algorithm, fields in out.items():
        check_algorithm_overrides(algorithm, fields, f"{option} {algorithm}")
    return out


def parse_scenario_budgets(items: Sequence[str], option: str, scenarios: Sequence[str]) -> dict[str, int]:
    """``["SCENARIO=AGENT_STEPS", ...]`` -> ``{scenario: agent_steps}`` (an ``ExperimentSpec.scenario_budgets``).

    :param items: the pairs (``2v3=2500000``; ``_`` may group digits, ``2_500_000``)
    :param option: the option's name, for the messages (``--scenario-budget``)
    :param scenarios: the scenarios of the experiment, the allowed keys
    :return: per scenario, its budget in agent-steps
    """
    out: dict[str, int] = {}
    for item in items:
        scenario, sep, raw = item.partition("=")
        if not sep or not scenario:
            raise ValueError(f"{option} takes SCENARIO=AGENT_STEPS pairs (e.g. {option} 2v3=2500000), got {item!r}")
        if scenario not in scenarios:
            raise ValueError(
                f"{option} {item!r}: {scenario!r} is not a scenario of these runs; they hold {', '.join(scenarios)}"
            )
        if scenario in out:
            raise ValueError(f"{option} gives {scenario!r} twice; give each scenario once")
        try:
            value = int(raw.strip())
        except ValueError:
            raise ValueError(
                f"{option} {item!r}: the budget must be an int number of agent-steps in [1, inf) "
                f"(e.g. {scenario}=2500000), got {raw!r}"
            ) from None
        out[scenario] = int(check_int(f"{option} {scenario}", value, 1) or 1)
    return out


def _check_policy(policy: str) -> None:
    if policy in HEURISTIC_METHODS:
        return
    path = Path(policy)
    if path.suffix != ".zip" or not path.is_file():
        raise ValueError(
            f"policy must be a saved model (an existing .zip, e.g. outputs/train/model.zip) or one of "
            f"{list(HEURISTIC_METHODS)}, got {policy!r}"
        )
    if not os.access(path, os.R_OK):
        raise ValueError(f"policy {policy!r} is not readable (permission denied); check its permissions")


def _nearest_existing(path: Path) -> Path:
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def check_out_dir(option: str, path: Path) -> None:
    """``ValueError`` unless ``path`` is a folder this process can write, or can be created as one.

    :param option: the option's name, for the message (``--out-dir``)
    :param path: the folder
    """
    if path.exists() and not path.is_dir():
        raise ValueError(
            f"{option} {str(path)!r} is a file, not a folder; give a folder path (it is created if missing)"
        )
    base = _nearest_existing(path)
    if not base.is_dir():
        raise ValueError(f"{option} {str(path)!r} cannot be created: {str(base)!r} is a file; give another folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ValueError(
            f"{option} {str(path)!r} is not writable ({str(base)!r}: permission denied); give a folder you can write"
        )


def check_out_file(option: str, path: Path | None) -> None:
    """``ValueError`` unless ``path`` (if given) can be written as a file: not a folder, in a writable folder."""
    if path is None:
        return
    if path.is_dir():
        raise ValueError(f"{option} {str(path)!r} is a folder; give a file path")
    check_out_dir(f"{option}'s folder", path.parent if str(path.parent) else Path("."))


# MPRSPPO / PPO arguments of --algo: the checks of their values (the keys: spec._ALGO_FIELDS)
_ALGO_CHECKS: dict[str, Callable[[str, Any], Any]] = {
    "learning_rate": lambda n, v: check_real(n, v, 0, low_open=True),
    "n_steps": lambda n, v: check_int(n, v, 1),
    "batch_size": lambda n, v: check_int(n, v, 2),
    "n_epochs": lambda n, v: check_int(n, v, 1),
    "ent_coef": lambda n, v: check_real(n, v, 0),
    "vf_coef": lambda n, v: check_real(n, v, 0),
    "gamma": lambda n, v: check_real(n, v, 0, 1),
    "gae_lambda": lambda n, v: check_real(n, v, 0, 1),
    "clip_range": lambda n, v: check_real(n, v, 0, low_open=True),
    "clip_range_vf": lambda n, v: check_real(n, v, 0, low_open=True, allow_none=True),
    "max_grad_norm": lambda n, v: check_real(n, v, 0, low_open=True),
    "target_kl": lambda n, v: check_real(n, v, 0, low_open=True, allow_none=True),
    "normalize_advantage": lambda n, v: check_bool(n, v),
    "value_norm": lambda n, v: check_bool(n, v),
    "feature_norm": lambda n, v: check_bool(n, v),
    "action_prior": lambda n, v: check_real(n, v, 0),
    "features_extractor": lambda n, v: check_choice(n, v, FEATURES_EXTRACTOR_NAMES),
    "warm_start": lambda n, v: None if v is None else check_choice(n, v, WARM_START_PLANNERS),
}


def check_algo_overrides(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Check the values of ``--algo`` overrides (types and ranges; unknown keys are the spec's to reject)."""
    for key, value in overrides.items():
        check = _ALGO_CHECKS.get(key)
        if check is not None:
            check(f"--algo {key}", value)
        elif key in ("policy_kwargs", "warm_start_kwargs") and not isinstance(value, dict):
            raise TypeError(f"--algo {key} must be a JSON object, got {value!r} ({type(value).__name__})")
    return dict(overrides)


@dataclass(frozen=True)
class Train:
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
    env: tuple[str, ...] = ()
    """SearchConfig overrides, KEY=VALUE"""
    algo: tuple[str, ...] = ()
    """MPRSPPO arguments, KEY=VALUE (learning_rate, n_steps, batch_size, feature_norm=true, action_prior=2, features_extractor=map, warm_start=greedy, ...)"""  # noqa: E501
    shaping: tuple[str, ...] = ()
    """ShapingConfig overrides, KEY=VALUE (warmup_rollouts, eta, scale, ...)"""
    benchmarl: tuple[str, ...] = ()
    """BenchMARL ExperimentConfig fields for qmix/masac, KEY=VALUE (lr, gamma, off_policy_n_optimizer_steps, ...)"""
    benchmarl_algo: tuple[str, ...] = ()
    """BenchMARL algorithm config fields for qmix/masac (QmixConfig, MasacConfig), KEY=VALUE (masac: alpha_init, discrete_target_entropy_weight, coupled_discrete_values, ...)"""  # noqa: E501
    benchmarl_model: tuple[str, ...] = ()
    """BenchMARL MlpConfig fields for qmix/masac, KEY=VALUE (num_cells=[64,64], activation_class=ReLU, ...)"""
    benchmarl_reward_scale: float = 1.0
    """factor on every UAV's training reward for qmix/masac (> 0; e.g. 0.1 for smaller Q-targets); the evaluations are unscaled, in the world's units"""  # noqa: E501
    final_eval_episodes: int | None = None
    """episodes of one more evaluation of the trained model after training (more than --eval-episodes); None: the last evaluation is the final one"""  # noqa: E501
    overwrite: bool = False
    """replace a run of another spec already in --out-dir (without it, that is a usage error)"""

    @_checks
    def __post_init__(self) -> None:
        spec = self.run_spec()  # validate every value now, so a bad one is a usage error (exit 2)
        check_out_dir("--out-dir", self.out_dir)
        recorded = self.out_dir / "spec.json"
        if not self.overwrite and recorded.is_file():
            from sb3_mprs.experiments.runner import spec_differences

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
                    f"--out-dir {str(self.out_dir)!r} holds a run of another spec ({'; '.join(diff)}); "
                    f"give a new --out-dir, or --overwrite to replace it"
                )

    def run_spec(self) -> RunSpec:
        """The :class:`~sb3_mprs.experiments.RunSpec` of this run."""
        takes = methods.get(self.method).kind.overrides
        if (self.algo or self.shaping) and "algo_overrides" not in takes:
            raise ValueError(f"--algo and --shaping apply to the SB3 methods, not to {self.method!r}")
        scale = check_reward_scale(self.benchmarl_reward_scale, "--benchmarl-reward-scale")
        for option, given in (
            ("--benchmarl", self.benchmarl),
            ("--benchmarl-algo", self.benchmarl_algo),
            ("--benchmarl-model", self.benchmarl_model),
            ("--benchmarl-reward-scale", scale != 1.0),
        ):
            if given and "benchmarl_overrides" not in takes:
                raise ValueError(
                    f"{option} applies to the BenchMARL methods ({', '.join(BENCHMARL_METHODS)}), "
                    f"not to {self.method!r}"
                )
        algorithm = parse_algorithm_overrides(self.benchmarl_algo, "--benchmarl-algo", (self.method,))
        return RunSpec(
            method=self.method,
            scenario=self.scenario,
            seed=self.seed,
            budget=self.budget,
            eval_every=self.eval_every,
            eval_episodes=self.eval_episodes,
            n_envs=self.n_envs,
            eval_seed=self.eval_seed,
            env_overrides=parse_overrides(self.env, "--env"),
            algo_overrides=check_algo_overrides(parse_overrides(self.algo, "--algo")),
            shaping_overrides=parse_overrides(self.shaping, "--shaping"),
            benchmarl_overrides=check_benchmarl_overrides(parse_overrides(self.benchmarl, "--benchmarl")),
            benchmarl_algorithm_overrides=algorithm.get(self.method, {}),
            benchmarl_model_overrides=check_model_overrides(
                parse_overrides(self.benchmarl_model, "--benchmarl-model"), "--benchmarl-model"
            ),
            final_eval_episodes=self.final_eval_episodes,
            benchmarl_reward_scale=scale,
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

    @_checks
    def __post_init__(self) -> None:
        _check_policy(self.policy)
        check_out_file("--out", self.out)
        check_int("Evaluate.episodes", self.episodes, 1)
        check_int("Evaluate.seed", self.seed, 0)
        config = _config(self.scenario, self.env)
        check_int(
            f"Evaluate.cooperative (UAVs of {self.scenario})", self.cooperative, 0, config.n_uavs, allow_none=True
        )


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

    @_checks
    def __post_init__(self) -> None:
        _check_policy(self.policy)
        check_int("Render.seed", self.seed, 0)
        _config(self.scenario, self.env)
        if self.gif is None and self.png is None:
            raise ValueError("Render needs --gif or --png (both are None)")
        check_out_file("--gif", self.gif)
        check_out_file("--png", self.png)


@dataclass(frozen=True)
class Reproduce:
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
    env: tuple[str, ...] = ()
    """SearchConfig overrides for every run, KEY=VALUE"""
    algo: tuple[str, ...] = ()
    """MPRSPPO arguments for the SB3 runs, KEY=VALUE (learning_rate, n_steps, ...): new runs, other ids"""
    shaping: tuple[str, ...] = ()
    """ShapingConfig overrides for the SB3 runs, KEY=VALUE (scale, warmup_rollouts, ...): new runs, other ids"""
    benchmarl: tuple[str, ...] = ()
    """BenchMARL ExperimentConfig fields for the qmix/masac runs, KEY=VALUE (lr, gamma, ...): new runs, other ids"""
    benchmarl_algo: tuple[str, ...] = ()
    """BenchMARL algorithm config fields, ALGO.KEY=VALUE (masac.alpha_init=0.1, masac.discrete_target_entropy_weight=0.5, qmix.mixing_embed_dim=64; ALGO. may be left out when the runs hold one BenchMARL method): new runs of that algorithm, other ids"""  # noqa: E501
    benchmarl_model: tuple[str, ...] = ()
    """BenchMARL MlpConfig fields for the qmix/masac runs, KEY=VALUE (num_cells=[64,64], activation_class=ReLU): new runs, other ids"""  # noqa: E501
    benchmarl_reward_scale: float = 1.0
    """factor on every UAV's training reward for the qmix/masac runs only (> 0; e.g. 0.1 for smaller Q-targets); their evaluations are unscaled, so the report is in the world's units; not 1: new runs, other ids"""  # noqa: E501
    checkpoint_every: int | None = None
    """agent-steps between checkpoints of a learned run (a killed run resumes from the last); None: budget / 20"""
    wait: bool = True
    """after its own runs, wait for the runs that other runners on --out-dir hold (--no-wait: list them, exit 0)"""

    @_checks
    def __post_init__(self) -> None:
        check_out_dir("--out-dir", self.out_dir)
        if self.report or self.report_only:
            check_out_dir("--report-dir", self.report_dir)
        spec = self.experiment_spec()
        if (self.algo or self.shaping) and not any(
            "algo_overrides" in methods.get(m).kind.overrides for m in spec.methods
        ):
            raise ValueError(
                f"--algo and --shaping apply to the SB3 runs, and {self.target} runs none of them "
                f"(methods {', '.join(spec.methods)})"
            )
        check_int("Reproduce.workers", self.workers, 0, allow_none=True)
        check_int("Reproduce.checkpoint_every", self.checkpoint_every, 0, allow_none=True)
        if self.backend == "ray" and self.workers == 0:
            raise ValueError("Reproduce.workers=0 (in this process) is for --backend local; give Ray workers >= 1")
        if self.address is not None and self.backend != "ray":
            raise ValueError(f"Reproduce.address is for --backend ray, got --address {self.address}")

    def experiment_spec(self) -> Any:
        """The :class:`~sb3_mprs.experiments.ExperimentSpec`."""
        chosen = EXPERIMENTS[self.target].methods if self.methods is None else self.methods
        algorithms = tuple(m for m in chosen if m in BENCHMARL_METHODS)
        scale = check_reward_scale(self.benchmarl_reward_scale, "--benchmarl-reward-scale")
        for option, given in (
            ("--benchmarl", self.benchmarl),
            ("--benchmarl-algo", self.benchmarl_algo),
            ("--benchmarl-model", self.benchmarl_model),
            ("--benchmarl-reward-scale", scale != 1.0),
        ):
            if given and not algorithms:
                raise ValueError(
                    f"{option} applies to the qmix/masac runs, and {self.target} runs none of them "
                    f"(methods {', '.join(chosen)})"
                )
        if self.full and self.paper:
            raise ValueError("--full and --paper are two budgets: give one of them")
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
            env_overrides=parse_overrides(self.env, "--env"),
            algo_overrides=check_algo_overrides(parse_overrides(self.algo, "--algo")),
            shaping_overrides=parse_overrides(self.shaping, "--shaping"),
            benchmarl_overrides=check_benchmarl_overrides(parse_overrides(self.benchmarl, "--benchmarl")),
            benchmarl_algorithm_overrides=parse_algorithm_overrides(
                self.benchmarl_algo, "--benchmarl-algo", algorithms
            ),
            benchmarl_model_overrides=check_model_overrides(
                parse_overrides(self.benchmarl_model, "--benchmarl-model"), "--benchmarl-model"
            ),
            benchmarl_reward_scale=scale,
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
        check_int("Bench.workers", self.workers, 1)
        check_int("Bench.timesteps", self.timesteps, 1)
        check_int("Bench.episodes", self.episodes, 1)


SUBCOMMANDS: dict[str, type] = {
    "train": Train,
    "evaluate": Evaluate,
    "render": Render,
    "reproduce": Reproduce,
    "bench": Bench,
}
"""Subcommand name -> its options dataclass."""


def _command_type() -> Any:
    """The Union of the subcommands that tyro parses (each named, with its docstring as description)."""
    return Union[  # noqa: UP007 - tyro reads a Union of annotated subcommand types
        tuple(
            Annotated[cls, tyro.conf.subcommand(name, description=f"{(cls.__doc__ or '').strip()} ({_DEBUG_HELP})")]
            for name, cls in SUBCOMMANDS.items()
        )
    ]


def _config(scenario: str, env: Sequence[str]) -> Any:
    from sb3_mprs.envs.config import make_config

    try:
        return make_config(scenario, **parse_overrides(env, "--env"))
    except TypeError as err:
        raise ValueError(str(err)) from err


def _load_policy(policy: str, config: Any, seed: int, scenario: str = "", env: Sequence[str] = ()) -> Any:
    """A heuristic of the registry, built for ``config``, or the saved SB3 model at path ``policy``.

    A model is checked first (:func:`check_model`), so a bad file or a model of another scenario is a
    :class:`UsageError` naming both sides rather than an error deep inside SB3.
    """
    if policy in HEURISTIC_METHODS:
        return methods.get(policy).make(config, seed=seed)
    check_model(Path(policy), config, scenario or "this scenario", env)
    try:
        return methods.load_model(policy)
    except Exception as err:  # noqa: BLE001 - anything SB3 / torch / pickle raise on a bad file
        raise UsageError(
            f"{policy} could not be loaded as an MPRSPPO model ({type(err).__name__}: {err}); give a "
            f"model.zip that sb3-mprs train or reproduce wrote"
        ) from err


def _spaces(config: Any) -> tuple[Any, Any]:
    """The observation and action space of one UAV of ``config``."""
    from sb3_mprs.envs import UAVSearchEnv

    env = UAVSearchEnv(config)
    agent = env.possible_agents[0]
    return env.observation_space(agent), env.action_space(agent)


def _sizes(space: Any) -> tuple[Any, Any]:
    """``(local size, state size)`` of an observation space (a Box counts as its local part only)."""
    if hasattr(space, "spaces") and "local" in space.spaces:
        state = space.spaces.get("state")
        return space.spaces["local"].shape, None if state is None else state.shape
    return getattr(space, "shape", None), None


def _read_model_spaces(path: Path) -> tuple[Any, Any]:
    """The observation and action spaces saved in an SB3 model zip (``UsageError`` for a bad file)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            # the archive found starts after leading bytes: its end was cut off, and what zipfile found is
            # the archive inside one of its entries (policy.pth is a zip too)
            if "data" not in names and min((i.header_offset for i in archive.infolist()), default=0) > 0:
                raise zipfile.BadZipFile("its end is missing")
            damaged = archive.testzip()
            data = archive.read("data").decode() if "data" in names else None
    except (zipfile.BadZipFile, OSError, EOFError, UnicodeDecodeError) as err:
        raise UsageError(
            f"{path} is not a complete zip archive ({err}): a truncated or partly copied model? copy "
            f"it again, or retrain it (sb3-mprs train)"
        ) from err
    if data is None or "policy.pth" not in names:
        raise UsageError(
            f"{path} is a zip archive but not a Stable-Baselines3 model (it holds {names[:4]}, not 'data' "
            f"and 'policy.pth'); give the model.zip that sb3-mprs train or reproduce wrote"
        )
    if damaged is not None:
        raise UsageError(f"{path} is damaged: its entry {damaged!r} fails its checksum; copy it again")
    from stable_baselines3.common.save_util import json_to_data

    try:
        saved = json_to_data(data)
        return saved["observation_space"], saved["action_space"]
    except Exception as err:  # noqa: BLE001 - a corrupt or foreign 'data' entry
        raise UsageError(
            f"{path} has no readable observation/action space ({type(err).__name__}: {err}); give the "
            f"model.zip that sb3-mprs train or reproduce wrote"
        ) from err


def _recorded_world(path: Path) -> str | None:
    """``"2v3 --env grid_size=6"`` from the ``spec.json`` beside a model (train and reproduce write one)."""
    spec_file = path.parent / "spec.json"
    try:
        spec = json.loads(spec_file.read_text())
        text = str(spec["scenario"])
        overrides = spec.get("env_overrides") or {}
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if overrides:
        text += " --env " + " ".join(f"{k}={json.dumps(v)}" for k, v in sorted(overrides.items()))
    return text


def _matching_worlds(local: Any, state: Any) -> list[str]:
    """The scenarios (with a ``grid_size``, when the default does not fit) whose UAVs see ``local``/``state`` sizes."""
    from sb3_mprs.envs import SCENARIOS, make_config

    found = []
    for name in SCENARIOS:
        default = make_config(name)
        for grid in [default.grid_size, *(g for g in range(3, 65) if g != default.grid_size)]:
            config = default if grid == default.grid_size else make_config(name, grid_size=grid)
            sizes = _sizes(_spaces(config)[0])
            if sizes[0] == local and (state is None or sizes[1] == state):
                found.append(name if grid == default.grid_size else f"{name} --env grid_size={grid}")
                break
    return found


def check_model(path: Path, config: Any, scenario: str, env: Sequence[str] = ()) -> None:
    """``UsageError`` unless the SB3 model at ``path`` reads and fits the world ``config``.

    A model whose observation or action space differs from the scenario's is named with what it was
    trained on: the ``spec.json`` beside it (``sb3-mprs train`` and ``reproduce`` write one), else the
    scenarios whose sizes match its saved observation space.

    :param path: the model zip
    :param config: the world the command was asked to fly it in
    :param scenario: that world's ``--scenario``, for the message
    :param env: that world's ``--env`` pairs, for the message
    """
    obs_space, action_space = _read_model_spaces(path)
    want_obs, want_action = _spaces(config)
    local, state = _sizes(obs_space)
    need_local, need_state = _sizes(want_obs)
    asked = scenario + (" --env " + " ".join(env) if env else "")
    if local == need_local and (state is None or state == need_state) and action_space == want_action:
        return
    if local != need_local or (state is not None and state != need_state):
        have = f"{_size(local)}" + ("" if state is None else f" (state {_size(state)})")
        need = f"{_size(need_local)}" + ("" if state is None else f" (state {_size(need_state)})")
        what = f"local observation size {have}; scenario {asked} needs {need}"
    else:
        what = f"action space {action_space}; scenario {asked} needs {want_action}"
    recorded = _recorded_world(path)
    if recorded is not None:
        raise UsageError(
            f"{path} was trained on {recorded} (its {path.parent / 'spec.json'}) with {what}; run it "
            f"with --scenario {recorded}"
        )
    candidates = _matching_worlds(local, state)
    if candidates:
        hint = (
            f"its sizes match {' or '.join(candidates)} (inferred from the model's observation space: no "
            f"spec.json beside it); run it with --scenario {candidates[0]}"
        )
    else:
        hint = (
            "no scenario matches those sizes (its world is not recorded: no spec.json beside it); give the "
            "--scenario and --env it was trained with"
        )
    raise UsageError(f"{path} does not fit: it has {what}; {hint}")


def _size(shape: Any) -> str:
    return "x".join(str(n) for n in shape) if isinstance(shape, tuple) else str(shape)


# ------------------------------------------------------------------------------ subcommands
TRAIN_LOCK = ".sb3-mprs-train.lock"
"""Lock file that ``sb3-mprs train`` holds in its ``--out-dir`` while it writes there."""


def _train(args: Train, argv: Sequence[str]) -> int:
    from sb3_mprs.experiments.lock import Claimed, RunLock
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
    print(f"wrote {args.out_dir}/ (model.zip, progress.csv, results.csv)")
    return 0


def _evaluate(args: Evaluate, argv: Sequence[str]) -> int:
    from sb3_mprs.baselines import MixedTeamPolicy
    from sb3_mprs.evaluation import METRICS, evaluate
    from sb3_mprs.experiments.storage import write_rows

    config = _config(args.scenario, args.env)
    policy = _load_policy(args.policy, config, args.seed, args.scenario, args.env)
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


def _render(args: Render, argv: Sequence[str]) -> int:
    from sb3_mprs.experiments import trajectory

    config = _config(args.scenario, args.env)
    policy = _load_policy(args.policy, config, args.seed, args.scenario, args.env)
    flown = trajectory.record(policy, config, args.seed)  # fly once, then draw the recorded episode
    metrics = trajectory.render(flown, path_gif=args.gif, path_png=args.png)
    print(
        f"{args.policy} on {args.scenario}, episode {args.seed}: {metrics['n_found']} of {config.n_targets} found "
        f"in {metrics['episode_length']} steps; wrote {', '.join(str(p) for p in (args.gif, args.png) if p)}"
    )
    return 0


def _reproduce(args: Reproduce, argv: Sequence[str]) -> int:
    from sb3_mprs.experiments.report import write_report
    from sb3_mprs.experiments.runner import collect, run_experiment

    spec = args.experiment_spec()
    if args.report_only:
        rows = collect(spec, args.out_dir)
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
        )
        others = f"{len(result.by_others)} by another runner, " if result.by_others else ""
        rest = len(spec.runs()) - len(result.executed) - len(result.by_others) - len(result.pending)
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


def _bench(args: Bench, argv: Sequence[str]) -> int:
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


_HANDLERS: dict[type, Callable[[Any, Sequence[str]], int]] = {
    Train: _train,
    Evaluate: _evaluate,
    Render: _render,
    Reproduce: _reproduce,
    Bench: _bench,
}


_RULE = re.compile(r"[-─━=+╭╮╰╯\s]*(?:[A-Za-z][\w ]*\w)?[-─━=+╭╮╰╯\s]*")


def _is_rule(line: str) -> bool:
    """A box's rule or title line (``╭─ Value error ───╮``, ``────``, ``- Value error ---``)."""
    return bool(_RULE.fullmatch(line)) and re.search(r"[-─━=]{3,}", line) is not None


def _one_line(text: str) -> str:
    """tyro's boxed error (UTF-8 or ASCII box) as one line: its sections joined by ``;``, help pointers left out."""
    sections: list[list[str]] = [[]]
    for raw in text.splitlines():
        line = raw.strip().strip("│┃|").strip()
        if _is_rule(line):
            sections.append([])
        elif line:
            sections[-1].append(line)
    if len(sections) > 1 and len(sections[0]) == 1:  # an ASCII box: its title line, then a rule
        sections = sections[1:]
    kept = [" ".join(" ".join(lines).split()) for lines in sections if lines]
    kept = [k for k in kept if not k.startswith(("For full helptext", "Argument helptext"))]
    return re.sub(r"^Error parsing [A-Z]\w*: ", "", "; ".join(kept))


KEY_VALUE_OPTIONS = ("--env", "--algo", "--shaping", "--benchmarl", "--benchmarl-algo", "--benchmarl-model")
"""The options that take KEY=VALUE pairs.  Given twice, tyro would keep only the last one's pairs, silently."""


def _repeated_option(argv: list[str]) -> str | None:
    """The first of :data:`KEY_VALUE_OPTIONS` that ``argv`` gives more than once, or ``None``."""
    return next((option for option in KEY_VALUE_OPTIONS if argv.count(option) > 1), None)


def _parse(argv: list[str]) -> tuple[Any, int | None]:
    """Run tyro on ``argv``: ``(the options, None)``, or ``(None, exit status)`` after help or a usage error."""
    description = (
        "MPRS-MAPPO (Hong et al., Drones 2025) for Stable-Baselines3: train, evaluate, render, reproduce "
        f"the paper's tables and figures, benchmark. {_DEBUG_HELP}."
    )
    if any(a in ("-h", "--help") for a in argv):  # help: tyro prints it to stdout as it likes
        try:
            return tyro.cli(_command_type(), args=argv, prog="sb3-mprs", description=description), None
        except SystemExit as exit_:
            return None, exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 2)
    repeated = _repeated_option(argv)
    if repeated:
        command = next((a for a in argv if a in SUBCOMMANDS), "")
        print(
            f"sb3-mprs: error: {repeated} is given {argv.count(repeated)} times, and only the last would count; "
            f"give every KEY=VALUE after one {repeated} (see sb3-mprs {command} --help)".replace("  ", " "),
            file=sys.stderr,
        )
        return None, 2
    captured = io.StringIO()
    try:
        with _wide_terminal(), contextlib.redirect_stderr(captured):
            return tyro.cli(_command_type(), args=argv, prog="sb3-mprs", description=description), None
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 2)
        text = captured.getvalue()
        if code and text.strip():
            command = next((a for a in argv if a in SUBCOMMANDS), "")
            help_hint = f"sb3-mprs {command} --help".replace("  ", " ")
            print(f"sb3-mprs: error: {_one_line(text)} (see {help_hint})", file=sys.stderr)
        elif text:
            sys.stderr.write(text)
        return None, code


@contextlib.contextmanager
def _wide_terminal() -> Iterator[None]:
    """Let tyro lay its error out on one long line (it wraps at the terminal width, read from ``COLUMNS``)."""
    before = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100000"
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = before


def _fail(message: str, code: int, debug: bool) -> int:
    if debug:
        traceback.print_exc()
    hint = "" if debug else f" (rerun with {DEBUG_FLAG} for the traceback)" if code == 1 else ""
    print(f"sb3-mprs: error: {' '.join(message.split())}{hint}", file=sys.stderr)
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sb3-mprs``.

    Every error ends as one line on stderr (``sb3-mprs: error: ...``) and an exit status; the
    traceback is printed only with ``--debug`` (anywhere in ``argv``) or ``SB3_MPRS_DEBUG=1``.

    :param argv: the arguments (default: ``sys.argv[1:]``)
    :return: the exit status: 0 success, 1 a run failed, 2 a usage error (bad option, value or input
        file), 130 interrupted
    """
    from sb3_mprs.experiments.runner import ExperimentError

    argv = list(sys.argv[1:] if argv is None else argv)
    debug = DEBUG_FLAG in argv or os.environ.get(DEBUG_ENV, "").strip().lower() not in ("", "0", "false", "no")
    argv = [a for a in argv if a != DEBUG_FLAG]
    args, code = _parse(argv)
    if code is not None:
        return code
    try:
        return _HANDLERS[type(args)](args, argv)
    except UsageError as err:
        return _fail(str(err), 2, debug)
    except ImportError as err:  # an optional extra that is not installed
        return _fail(str(err), 2, debug)
    except ExperimentError as err:
        if debug:
            traceback.print_exc()
        print(f"sb3-mprs: {err}", file=sys.stderr)  # one line per failed run
        return 1
    except KeyboardInterrupt:
        print("sb3-mprs: interrupted (finished runs are kept; rerun to resume)", file=sys.stderr)
        return 130
    except OSError as err:
        where = f" ({err.filename})" if getattr(err, "filename", None) else ""
        return _fail(f"{err.strerror or err}{where}: check the path and its permissions", 1, debug)
    except Exception as err:  # noqa: BLE001 - the last net: one line, the traceback with --debug
        return _fail(f"{type(err).__name__}: {err}", 1, debug)


if __name__ == "__main__":
    sys.exit(main())
