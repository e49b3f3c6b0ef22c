"""A grid of runs: :class:`ExperimentSpec`, every method x scenario x seed (x cooperative count, for Table 6).

An experiment is the set of its runs (:meth:`ExperimentSpec.runs`), each a
:class:`.RunSpec` that takes the overrides of its method's kind; a scenario of
:attr:`ExperimentSpec.scenario_budgets` has its own budget (:meth:`ExperimentSpec.budget_of`).  The ready
experiments are in :mod:`~sb3_mprs.experiments.spec.catalogue`.
"""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from sb3_mprs._validation import check_choice, check_int
from sb3_mprs.baselines.benchmarl_bridge.options import ALGORITHM_CONFIGS, TASK_OPTIONS, check_reward_scale
from sb3_mprs.envs.config import SCENARIOS
from sb3_mprs.experiments import methods as registry
from sb3_mprs.experiments.overrides import Overrides
from sb3_mprs.experiments.spec.run import (
    BENCHMARL_METHODS,
    EVAL_SEED,
    LATER_FIELDS,
    METHODS,
    SEED_MAX,
    STD_WINDOW,
    RunSpec,
    check_final_eval_episodes,
)
from sb3_mprs.shaping.config import shaping_takes_effect

_PER_ALGORITHM = ("benchmarl_algorithm_overrides", "benchmarl_task_overrides")
"""ExperimentSpec fields keyed by BenchMARL method (``{"masac": {...}}``); the RunSpec gets its method's entry."""


def _prefixed(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """``benchmarl_overrides`` as a report's header lists it: a method's own fields as ``<method>.<field>``."""
    out: dict[str, Any] = {}
    for key, value in overrides.items():
        if key in BENCHMARL_METHODS and isinstance(value, dict):
            out.update({f"{key}.{name}": v for name, v in value.items()})
        else:
            out[key] = value
    return out


@dataclass(frozen=True)
class ExperimentSpec:
    """A grid of runs: every method x scenario x seed (x cooperative count, for Table 6).

    The overrides are applied to the runs they concern: ``algo_overrides`` to learned methods,
    ``shaping_overrides`` to the learned methods on which they take effect
    (:func:`~sb3_mprs.shaping.config.shaping_takes_effect`: not MAPPO's or IPPO's runs, whose shaping stays off and
    whose ids stay those of the runs without them, unless they turn shaping on), ``benchmarl_overrides`` (and the
    other ``benchmarl_*`` fields) to BenchMARL methods, ``env_overrides`` to all.

    :param name: experiment name (its results go to ``out_dir/<name>/``)
    :param methods: methods, from :data:`~sb3_mprs.experiments.spec.run.METHODS`
    :param scenarios: scenario names
    :param seeds: training seeds
    :param budget: training budget in agent-steps per run (a scenario of ``scenario_budgets`` has its own)
    :param eval_every: agent-steps between evaluations (0: only at the end); scaled with the budget for a scenario
        of ``scenario_budgets``
    :param eval_episodes: episodes per evaluation
    :param n_envs: env copies for SB3 training
    :param cooperative: cooperative-UAV counts of the cooperation ablation; ``()`` for ordinary runs
    :param eval_seed: first evaluation seed
    :param std_window: evaluation points in the rolling return std
    :param env_overrides: :class:`~sb3_mprs.envs.SearchConfig` fields for every run
    :param algo_overrides: :class:`~sb3_mprs.MPRSPPO` arguments for the learned runs
    :param shaping_overrides: :class:`~sb3_mprs.ShapingConfig` fields for the learned runs
    :param benchmarl_overrides: BenchMARL ``ExperimentConfig`` fields for the BenchMARL runs and, under a BenchMARL
        method's name, fields for that method's runs alone, on top of the others: ``{"lr": 3e-4, "qmix": {"lr":
        5e-4}}`` trains MASAC at 3e-4 and QMIX at 5e-4 in one grid (each key must be one of the experiment's
        methods; a run gets one flat mapping, :attr:`.RunSpec.benchmarl_overrides`)
    :param description: one line for reports
    :param benchmarl_algorithm_overrides: per BenchMARL method, fields of its algorithm's config:
        ``{"masac": {"alpha_init": 0.1}, "qmix": {"mixing_embed_dim": 64}}`` (QMIX and MASAC have different
        configs, so a field names its algorithm); each key must be one of the experiment's methods
    :param benchmarl_model_overrides: BenchMARL ``MlpConfig`` fields for the BenchMARL runs
    :param final_eval_episodes: episodes of each run's final evaluation (:class:`.RunSpec`); ``None``: the last
        periodic evaluation is the final one
    :param scenario_budgets: per scenario, a budget in agent-steps that replaces ``budget`` for its runs, which
        are evaluated every ``eval_every`` scaled in proportion, so every scenario has as many evaluation
        points (:meth:`budget_of`); each key must be one of the experiment's scenarios. ``fig12`` sets it by
        task size (:func:`.scaled_budgets`)
    :param benchmarl_reward_scale: factor on every UAV's training reward for the BenchMARL runs
        (:attr:`.RunSpec.benchmarl_reward_scale`); their evaluations, and every other run, are unscaled
    :param heuristic_overrides: options of the heuristics' policies (:attr:`.RunSpec.heuristic_overrides`): each
        heuristic run gets the keys its method takes (:attr:`.Method.options`); every key must be taken by one of
        the experiment's methods. ``{"pattern": "rows"}`` names the Scanline runs made before the rings
    :param benchmarl_task_overrides: per BenchMARL method, the task's own options
        (:attr:`.RunSpec.benchmarl_task_overrides`): ``{"masac": {"critic_input": "observations"}}``; each key must be
        one of the experiment's methods
    """

    name: str
    methods: tuple[str, ...]
    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    budget: int
    eval_every: int
    eval_episodes: int
    n_envs: int = 8
    cooperative: tuple[int, ...] = ()
    eval_seed: int = EVAL_SEED
    std_window: int = STD_WINDOW
    env_overrides: Mapping[str, Any] = Overrides()
    algo_overrides: Mapping[str, Any] = Overrides()
    shaping_overrides: Mapping[str, Any] = Overrides()
    benchmarl_overrides: Mapping[str, Any] = Overrides()
    description: str = ""
    benchmarl_algorithm_overrides: Mapping[str, Any] = Overrides()
    benchmarl_model_overrides: Mapping[str, Any] = Overrides()
    final_eval_episodes: int | None = None
    scenario_budgets: Mapping[str, int] = Overrides()
    benchmarl_reward_scale: float = 1.0
    heuristic_overrides: Mapping[str, Any] = Overrides()
    benchmarl_task_overrides: Mapping[str, Any] = Overrides()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or not all(c.isalnum() or c in "-_" for c in self.name):
            raise ValueError(
                f"ExperimentSpec.name must be a non-empty string of letters, digits, - and _, got {self.name!r}"
            )
        for name in ("methods", "scenarios", "seeds", "cooperative"):
            value = getattr(self, name)
            if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
                raise TypeError(f"ExperimentSpec.{name} must be a sequence, got {value!r}")
            object.__setattr__(self, name, tuple(value))
            if len(set(getattr(self, name))) != len(getattr(self, name)):
                raise ValueError(f"ExperimentSpec.{name} has duplicates: {getattr(self, name)!r}")
        for name in ("methods", "scenarios", "seeds"):
            if not getattr(self, name):
                raise ValueError(f"ExperimentSpec.{name} must not be empty")
        for m in self.methods:
            if m not in METHODS:
                raise ValueError(f"ExperimentSpec.methods: unknown method {m!r}; choose from {list(METHODS)}")
        for scenario in self.scenarios:
            check_choice("ExperimentSpec.scenarios[...]", scenario, SCENARIOS)
        for seed in self.seeds:
            check_int("ExperimentSpec.seeds[...]", seed, 0, SEED_MAX)
        for name in (
            "env_overrides",
            "algo_overrides",
            "shaping_overrides",
            "benchmarl_overrides",
            "benchmarl_model_overrides",
            "heuristic_overrides",
        ):
            object.__setattr__(self, name, Overrides.build("ExperimentSpec", name, getattr(self, name), None))
        self._check_per_algorithm_experiment_overrides()
        taken = {key for m in self.methods for key in registry.get(m).options}
        untaken = sorted(set(self.heuristic_overrides) - taken)
        if untaken:
            raise ValueError(
                f"ExperimentSpec.heuristic_overrides sets {untaken[0]!r}, an option of none of the experiment's "
                f"methods "
                f"({', '.join(self.methods)}); the heuristics' options: "
                f"{ {k: list(m.options) for k, m in registry.REGISTRY.items() if m.options} }"
            )
        for name, what in (
            ("benchmarl_algorithm_overrides", "{config} fields"),
            ("benchmarl_task_overrides", f"task options ({', '.join(TASK_OPTIONS)})"),
        ):
            per_algorithm = Overrides.build("ExperimentSpec", name, getattr(self, name), frozenset(BENCHMARL_METHODS))
            for method in per_algorithm:
                if not isinstance(per_algorithm[method], dict):
                    raise TypeError(
                        f"ExperimentSpec.{name}[{method!r}] must be a mapping of "
                        f"{what.format(config=ALGORITHM_CONFIGS[method])}, got {per_algorithm[method]!r}"
                    )
                if method not in self.methods:
                    raise ValueError(
                        f"ExperimentSpec.{name} sets {method!r}, which is not one of the experiment's methods "
                        f"({', '.join(self.methods)}); drop it, or add {method!r} to the methods"
                    )
            object.__setattr__(self, name, per_algorithm)
        name = "benchmarl_reward_scale"
        object.__setattr__(self, name, check_reward_scale(getattr(self, name), f"ExperimentSpec.{name}"))
        check_final_eval_episodes("ExperimentSpec", self.final_eval_episodes, self.eval_episodes)
        check_int("ExperimentSpec.budget", self.budget, 1)
        check_int("ExperimentSpec.eval_every", self.eval_every, 0)
        name = "scenario_budgets"
        value = getattr(self, name)
        if isinstance(value, Mapping) and not isinstance(value, Overrides):  # NumPy ints are ints here too
            value = {
                k: int(v) if isinstance(v, numbers.Integral) and not isinstance(v, bool) else v
                for k, v in value.items()
            }
        budgets = Overrides.build("ExperimentSpec", name, value, None)
        for scenario in budgets:
            if scenario not in self.scenarios:
                raise ValueError(
                    f"ExperimentSpec.{name} sets {scenario!r}, which is not one of the experiment's scenarios "
                    f"({', '.join(self.scenarios)}); drop it, or add {scenario!r} to the scenarios"
                )
            check_int(f"ExperimentSpec.{name}[{scenario!r}]", budgets[scenario], 1)
        object.__setattr__(self, name, budgets)
        self.runs()  # every run must be valid

    def _check_per_algorithm_experiment_overrides(self) -> None:
        """The entries of ``benchmarl_overrides`` under a BenchMARL method's name: mappings, of the grid's methods."""
        for method in BENCHMARL_METHODS:
            if method not in self.benchmarl_overrides:
                continue
            fields = self.benchmarl_overrides[method]
            if not isinstance(fields, dict):
                raise TypeError(
                    f"ExperimentSpec.benchmarl_overrides[{method!r}] must be a mapping of ExperimentConfig fields for "
                    f"the {method} runs, got {fields!r}"
                )
            if method not in self.methods:
                raise ValueError(
                    f"ExperimentSpec.benchmarl_overrides sets {method!r}, which is not one of the experiment's "
                    f"methods ({', '.join(self.methods)}); drop it, or add {method!r} to the methods"
                )

    def experiment_overrides_of(self, method: str) -> dict[str, Any]:
        """The ``ExperimentConfig`` fields of ``method``'s runs: the shared ``benchmarl_overrides`` and, on top,
        the entry under ``method``'s name."""
        shared = {k: v for k, v in self.benchmarl_overrides.items() if k not in BENCHMARL_METHODS}
        return {**shared, **self.benchmarl_overrides.get(method, {})}

    def budget_of(self, scenario: str) -> tuple[int, int]:
        """The training budget and the evaluation interval of ``scenario``'s runs, in agent-steps.

        ``(budget, eval_every)``, or for a scenario of :attr:`scenario_budgets` its budget ``b`` and
        ``eval_every * b / budget`` rounded to the nearest int, halves up, and at least 1 (0 stays 0: evaluated
        only at the start and the end), so every scenario has about as many evaluation points (exactly as many
        when the interval divides the budgets, as at the ready budgets).

        :param scenario: one of the experiment's scenarios
        :return: ``(budget, eval_every)`` of its runs
        """
        check_choice("ExperimentSpec.budget_of scenario", scenario, self.scenarios)
        if scenario not in self.scenario_budgets:
            return self.budget, self.eval_every
        budget = int(self.scenario_budgets[scenario])
        if self.eval_every == 0:
            return budget, 0
        return budget, max(1, (2 * self.eval_every * budget + self.budget) // (2 * self.budget))  # exact, half up

    def runs(self) -> list[RunSpec]:
        """The runs, in the order method, scenario, seed, cooperative count."""
        runs: list[RunSpec] = []
        for method in self.methods:
            info = registry.get(method)
            extra = {
                name: getattr(self, name).get(method, {}) if name in _PER_ALGORITHM else getattr(self, name)
                for name in info.kind.overrides
            }
            if "benchmarl_overrides" in extra:  # the shared fields and this method's own
                extra["benchmarl_overrides"] = self.experiment_overrides_of(method)
            if "shaping_overrides" in extra and not shaping_takes_effect(method, self.shaping_overrides):
                extra["shaping_overrides"] = {}  # MAPPO's shaping stays off: its runs keep their ids
            if "heuristic_overrides" in extra:  # the options this method takes
                extra["heuristic_overrides"] = {k: v for k, v in self.heuristic_overrides.items() if k in info.options}
            for scenario in self.scenarios:
                budget, eval_every = self.budget_of(scenario)
                for seed in self.seeds:
                    base = RunSpec(
                        method=method,
                        scenario=scenario,
                        seed=seed,
                        budget=budget,
                        eval_every=eval_every,
                        eval_episodes=self.eval_episodes,
                        n_envs=self.n_envs,
                        eval_seed=self.eval_seed,
                        std_window=self.std_window,
                        env_overrides=self.env_overrides,
                        final_eval_episodes=self.final_eval_episodes,
                        **extra,
                    )
                    if self.cooperative:
                        runs.extend(base.replace(cooperative=k) for k in self.cooperative)
                    else:
                        runs.append(base)
        return runs

    def replace(self, **changes: Any) -> ExperimentSpec:
        """A validated copy with ``changes``."""
        return dataclasses.replace(self, **changes)

    def labelled_overrides(self) -> list[tuple[str, Mapping[str, Any]]]:
        """Every group of overrides with the class it overrides, for a report's header (empty groups included).

        ``[("SearchConfig", env_overrides), ("MPRSPPO", algo_overrides), ("ShapingConfig", shaping_overrides),
        ("BenchMARL ExperimentConfig", benchmarl_overrides), ("BenchMARL QmixConfig", ...),
        ("BenchMARL MasacConfig", ...), ("BenchMARL MlpConfig", benchmarl_model_overrides),
        ("BenchMARL task", {"reward_scale": ..., "masac.critic_input": ...}), ("heuristics", heuristic_overrides)]``,
        one entry per BenchMARL method of the registry; the task's entry holds the reward scale when it is not 1
        and each algorithm's task options (``benchmarl_task_overrides``) as ``<algorithm>.<option>``.
        """
        out: list[tuple[str, Mapping[str, Any]]] = [
            ("SearchConfig", self.env_overrides),
            ("MPRSPPO", self.algo_overrides),
            ("ShapingConfig", self.shaping_overrides),
            ("BenchMARL ExperimentConfig", _prefixed(self.benchmarl_overrides)),
        ]
        for method in BENCHMARL_METHODS:
            out.append((f"BenchMARL {ALGORITHM_CONFIGS[method]}", self.benchmarl_algorithm_overrides.get(method, {})))
        out.append(("BenchMARL MlpConfig", self.benchmarl_model_overrides))
        scale = self.benchmarl_reward_scale
        task: dict[str, Any] = {} if scale == 1.0 else {"reward_scale": scale}
        for method, options in self.benchmarl_task_overrides.items():
            task.update({f"{method}.{key}": value for key, value in options.items()})
        out.append(("BenchMARL task", task))
        out.append(("heuristics", self.heuristic_overrides))
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict; the fields of :data:`.LATER_FIELDS` are left out while they have their default."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in LATER_FIELDS and value == f.default:
                continue
            if isinstance(value, Overrides):
                value = dict(value)
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out
