"""Declarative experiments: :class:`RunSpec` (one run) and :class:`ExperimentSpec` (a grid of runs).

A run is a pure function of its spec ("train = f(config, seed)"): :func:`~sb3_mprs.experiments.runner.run_one`
reads nothing but the :class:`RunSpec` and writes its rows, logs and model under
``out_dir/runs/<run_id>/``.  The run id is derived from the spec's content, so two experiments that
need the same run (Table 3's and Table 5's MPRS-MAPPO seeds, Fig. 10's weights) share it and it is
computed once.

A *method* is an entry of :data:`~sb3_mprs.experiments.methods.METHODS`, of one of three kinds:

- learned: a shaping preset of :class:`~sb3_mprs.MPRSPPO` (the paper's Table 4 plus IPPO:
  ``mprs``, ``no_warmup``, ``fixed``, ``edge``, ``pmax``, ``pcov``, ``none`` = MAPPO, ``ippo``),
  trained for ``budget`` agent-steps and evaluated every ``eval_every`` agent-steps;
- BenchMARL: ``qmix`` or ``masac`` (optional extra), trained for ``budget`` agent-steps and evaluated
  every ``eval_every`` agent-steps (at the end of the first BenchMARL iteration past each multiple);
- heuristic: ``scanline``, ``greedy`` (belief planner), ``random`` or ``oracle`` (sees the true targets: a
  ceiling, not a searcher), evaluated only.

A run with ``cooperative=k`` is the paper's cooperation ablation (Table 6): the trained model of the
same spec without ``cooperative`` (:meth:`RunSpec.training_spec`) flies ``k`` UAVs, the rest act
randomly (:class:`~sb3_mprs.baselines.MixedTeamPolicy`).

Ready experiments (:data:`EXPERIMENTS`, built by :func:`experiment`): ``table3``, ``table5``,
``table6``, ``fig10`` and ``fig12``, each at a ``quick`` budget (default), the ``full`` or the ``paper`` one.
``fig12`` compares task scales, so its budget is 4v6's and 2v3 and 6v9 get it scaled by their number of
UAVs (:attr:`ExperimentSpec.scenario_budgets`): the same number of environment steps at every scale.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import inspect
import json
import numbers
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from sb3_mprs._validation import check_choice, check_int
from sb3_mprs.baselines.benchmarl_bridge.options import ALGORITHM_CONFIGS, check_reward_scale
from sb3_mprs.envs.config import SCENARIOS, SearchConfig, make_config
from sb3_mprs.experiments import methods as registry
from sb3_mprs.experiments.overrides import ALGO_FIELDS, Overrides, check_algo_overrides
from sb3_mprs.experiments.overrides import FEATURES_EXTRACTOR_NAMES as FEATURES_EXTRACTOR_NAMES  # re-exported
from sb3_mprs.experiments.overrides import WARM_START_PLANNERS as WARM_START_PLANNERS  # re-exported
from sb3_mprs.shaping.config import PRESETS, ShapingConfig

# Views of the registry (sb3_mprs.experiments.methods), for callers that want the keys of one kind
LEARNED_METHODS: tuple[str, ...] = registry.keys(registry.LEARNED)
"""Shaping presets of :class:`~sb3_mprs.MPRSPPO` (trained with SB3)."""
BENCHMARL_METHODS: tuple[str, ...] = registry.keys(registry.BENCHMARL)
"""BenchMARL algorithms (optional extra ``sb3_mprs[benchmarl]``; skipped when it is not installed)."""
HEURISTIC_METHODS: tuple[str, ...] = registry.keys(registry.HEURISTIC)
"""Hand-written policies of :mod:`sb3_mprs.baselines` (evaluated, never trained)."""
METHODS: tuple[str, ...] = registry.keys()
"""Every method name a spec accepts."""
TRAINABLE_METHODS: tuple[str, ...] = tuple(k for k, m in registry.METHODS.items() if m.kind.trained)
"""Methods that are trained (and so have a budget, a model and a learning curve)."""
METHOD_NAMES: dict[str, str] = {k: m.name for k, m in registry.METHODS.items()}
"""Display names of the methods, from the registry (per-table names: ``methods.get(key).display(table)``)."""

EVAL_SEED = 10_000
"""First seed of the evaluation episodes (training env copies are seeded ``seed .. seed + n_envs - 1``)."""
STD_WINDOW = 10
"""Evaluation points in the rolling standard deviation of the return curve (the paper's "return std")."""

RESOLVED = "resolved"
"""The key of :meth:`RunSpec.resolved` in a run's ``spec.json`` (:meth:`RunSpec.record`)."""

_SHAPING_FIELDS = frozenset(f.name for f in dataclasses.fields(ShapingConfig))
_SEARCH_FIELDS = frozenset(f.name for f in dataclasses.fields(SearchConfig))
LEGACY_ALGO_VALUES: dict[str, Any] = {
    "feature_norm": False,
    "features_extractor": "flatten",
    "action_prior": 0.0,
    "warm_start": None,
    "warm_start_kwargs": None,
}
"""MPRSPPO arguments added after learned runs were stored, with the values that reproduce the learner those runs
used: :meth:`RunSpec.resolved` leaves each one out of ``algo_kwargs`` while it resolves to this value, so those
runs keep their ids, and a spec that sets them keeps reproducing them (``algo_overrides``)."""


def _is_legacy(name: str, value: Any) -> bool:
    """Whether algorithm argument ``name`` has the value the learner had before it existed (``LEGACY_ALGO_VALUES``)."""
    return name in LEGACY_ALGO_VALUES and value == LEGACY_ALGO_VALUES[name]


def method_kind(method: str) -> str:
    """The name of ``method``'s kind (``"learned"``, ``"benchmarl"``, ``"heuristic"``); ``ValueError`` if unknown."""
    return registry.get(method).kind.name


_SEED_MAX = 2**31 - 1
_RUN_OVERRIDES = (  # env_overrides: every kind; a kind that does not take one refuses it unless at its default
    "algo_overrides",
    "shaping_overrides",
    "benchmarl_overrides",
    "benchmarl_algorithm_overrides",
    "benchmarl_model_overrides",
    "benchmarl_reward_scale",
)
_PER_ALGORITHM = ("benchmarl_algorithm_overrides",)
"""ExperimentSpec fields keyed by BenchMARL method (``{"masac": {...}}``); the RunSpec gets its method's entry."""


LATER_FIELDS = frozenset(
    {
        "benchmarl_algorithm_overrides",
        "benchmarl_model_overrides",
        "final_eval_episodes",
        "scenario_budgets",
        "benchmarl_reward_scale",
    }
)
"""Spec fields (of :class:`RunSpec` or :class:`ExperimentSpec`) added after runs were stored under ids hashed without
them: ``to_dict`` leaves each one out while it has its default, so every spec that does not set them keeps its run
id and its ``experiment.json`` (pinned by ``tests/test_spec_run_ids.py``)."""

REFERENCE_SCENARIO = "4v6"
"""The scenario whose budget a task-scale experiment (``fig12``) is given; the others get it scaled by their
number of UAVs (:func:`scaled_budgets`)."""


def scaled_budgets(
    budget: int,
    scenarios: Iterable[str],
    env_overrides: Mapping[str, Any] = Overrides(),
    reference: str = REFERENCE_SCENARIO,
) -> dict[str, int]:
    """Budgets scaled by task size: ``budget`` is ``reference``'s, and each other scenario gets
    ``max(1, budget * n_uavs(scenario) // n_uavs(reference))`` agent-steps, the same number of environment
    steps (an agent-step is one step of one UAV).

    >>> scaled_budgets(5_000_000, ("2v3", "4v6", "6v9"))
    {'2v3': 2500000, '6v9': 7500000}

    :param budget: the reference scenario's budget in agent-steps
    :param scenarios: scenario names (``reference`` among them or not)
    :param env_overrides: :class:`~sb3_mprs.envs.SearchConfig` fields of every run (an ``n_uavs`` there counts)
    :param reference: the scenario ``budget`` is for
    :return: the budget of each scenario whose budget differs from ``budget`` (an
        :attr:`ExperimentSpec.scenario_budgets`)
    """
    check_int("scaled_budgets budget", budget, 1)
    sizes = {s: make_config(s, **dict(env_overrides)).n_uavs for s in (reference, *scenarios)}
    scaled = {s: max(1, budget * sizes[s] // sizes[reference]) for s in scenarios}
    return {s: b for s, b in scaled.items() if b != budget}


def check_final_eval_episodes(owner: str, value: Any, eval_episodes: int) -> int | None:
    """``value`` checked as a spec's ``final_eval_episodes``: ``None``, or an int above ``eval_episodes``.

    :param owner: ``"RunSpec"`` or ``"ExperimentSpec"``, for the message
    :param value: the field's value
    :param eval_episodes: the spec's episodes per periodic evaluation
    :return: the value
    :raises TypeError: not ``None`` nor an int
    :raises ValueError: not above ``eval_episodes`` (the last periodic evaluation already plays that many)
    """
    name = f"{owner}.final_eval_episodes"
    check_int(name, value, 1, allow_none=True)
    if value is not None and value <= eval_episodes:
        raise ValueError(
            f"{name} must be None or an int in [{eval_episodes + 1}, inf) (more than eval_episodes={eval_episodes}; "
            f"None: the last periodic evaluation, on {eval_episodes} episodes, is the final one), got {value!r}"
        )
    return value


@functools.lru_cache(maxsize=1)
def _algo_defaults() -> dict[str, Any]:
    """The defaults of the algorithm arguments a spec may set: :class:`~sb3_mprs.MPRSPPO`'s, else SB3 ``PPO``'s."""
    from stable_baselines3 import PPO

    from sb3_mprs.mprs_ppo import MPRSPPO

    out: dict[str, Any] = {}
    for cls in (PPO, MPRSPPO):  # MPRSPPO's own defaults win
        for name, param in inspect.signature(cls.__init__).parameters.items():
            if name in ALGO_FIELDS and param.default is not inspect.Parameter.empty:
                out[name] = param.default
    return out


@dataclass(frozen=True)
class RunSpec:
    """One run: a method on a scenario with one seed.

    :param method: one of :data:`METHODS`
    :param scenario: a scenario name (``"2v3"``, ``"4v6"``, ``"6v9"``, ``"field"``)
    :param seed: training seed (env copies, networks); evaluation episodes are seeded from ``eval_seed``
    :param budget: training budget in agent-steps (one step of one UAV, SB3's unit); unused by heuristics
    :param eval_every: agent-steps between evaluations during training (0: only at the start and the end);
        unused by heuristics, which are evaluated once
    :param eval_episodes: episodes per evaluation, seeded ``eval_seed .. eval_seed + eval_episodes - 1``
    :param n_envs: env copies for SB3 training (each holds every UAV)
    :param eval_seed: first seed of the evaluation episodes, the same at every evaluation point
    :param std_window: evaluation points in the rolling standard deviation of the return curve
    :param cooperative: ``None`` (the whole team flies the method) or the number of UAVs of the trained
        model, the rest random (Table 6); learned methods only
    :param env_overrides: :class:`~sb3_mprs.envs.SearchConfig` fields (e.g. ``{"grid_size": 6}``)
    :param algo_overrides: :class:`~sb3_mprs.MPRSPPO` arguments (``learning_rate``, ``n_steps``...), learned
        methods only
    :param shaping_overrides: :class:`~sb3_mprs.ShapingConfig` fields applied to the preset, learned methods only
    :param benchmarl_overrides: BenchMARL ``ExperimentConfig`` fields, BenchMARL methods only
    :param benchmarl_algorithm_overrides: fields of the BenchMARL algorithm's config (``QmixConfig`` for
        ``qmix``, ``MasacConfig`` for ``masac``: ``discrete_target_entropy_weight``, ``alpha_init``,
        ``coupled_discrete_values``...), BenchMARL methods only
    :param benchmarl_model_overrides: BenchMARL ``MlpConfig`` fields of actor and critic (``num_cells``; the
        class fields take a ``torch.nn`` name, ``{"activation_class": "ReLU"}``), BenchMARL methods only
    :param final_eval_episodes: ``None`` (the last periodic evaluation is the final one) or the episodes of
        one more evaluation of the final model after training, seeded ``eval_seed ..`` (the periodic
        evaluations' episodes come first), more than ``eval_episodes``; it is the run's last row, at the
        same ``timesteps`` as the last periodic one. A heuristic's or a cooperation run's single
        evaluation plays this many episodes instead of ``eval_episodes``
    :param benchmarl_reward_scale: factor on every UAV's training reward (a finite number > 0; 1: the world's
        rewards), BenchMARL methods only
        (:func:`~sb3_mprs.baselines.benchmarl_bridge.train_benchmarl`'s ``reward_scale``). The evaluations play
        the world itself, so the rows are in its units whatever the scale. Stored as a ``float``: ``1`` and
        ``1.0`` are the same spec

    The fields after ``benchmarl_overrides`` came after the first runs were stored: :meth:`to_dict` (and
    so :attr:`run_id`) leaves each of them out while it has its default, so a spec that does not set
    them keeps the id it had before they existed.
    """

    method: str
    scenario: str
    seed: int
    budget: int
    eval_every: int
    eval_episodes: int
    n_envs: int = 8
    eval_seed: int = EVAL_SEED
    std_window: int = STD_WINDOW
    cooperative: int | None = None
    env_overrides: Mapping[str, Any] = Overrides()
    algo_overrides: Mapping[str, Any] = Overrides()
    shaping_overrides: Mapping[str, Any] = Overrides()
    benchmarl_overrides: Mapping[str, Any] = Overrides()
    benchmarl_algorithm_overrides: Mapping[str, Any] = Overrides()
    benchmarl_model_overrides: Mapping[str, Any] = Overrides()
    final_eval_episodes: int | None = None
    benchmarl_reward_scale: float = 1.0

    def __post_init__(self) -> None:
        check_choice("RunSpec.method", self.method, METHODS)
        kind = registry.get(self.method).kind
        check_choice("RunSpec.scenario", self.scenario, SCENARIOS)
        check_int("RunSpec.seed", self.seed, 0, _SEED_MAX)
        check_int("RunSpec.budget", self.budget, 1)
        check_int("RunSpec.eval_every", self.eval_every, 0)
        check_int("RunSpec.eval_episodes", self.eval_episodes, 1)
        check_int("RunSpec.n_envs", self.n_envs, 1)
        check_int("RunSpec.eval_seed", self.eval_seed, 0, _SEED_MAX)
        check_int("RunSpec.std_window", self.std_window, 2)
        check_final_eval_episodes("RunSpec", self.final_eval_episodes, self.eval_episodes)
        for name, allowed in (
            ("env_overrides", _SEARCH_FIELDS),
            ("algo_overrides", ALGO_FIELDS),
            ("shaping_overrides", _SHAPING_FIELDS),
            ("benchmarl_overrides", None),
            ("benchmarl_algorithm_overrides", None),
            ("benchmarl_model_overrides", None),
        ):
            object.__setattr__(self, name, Overrides.build("RunSpec", name, getattr(self, name), allowed))
        name = "benchmarl_reward_scale"
        object.__setattr__(self, name, check_reward_scale(getattr(self, name), f"RunSpec.{name}"))
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        for name in _RUN_OVERRIDES:
            if getattr(self, name) != defaults[name] and name not in kind.overrides:
                takers = " and ".join(k.label for k in registry.KINDS if name in k.overrides)
                raise ValueError(
                    f"RunSpec.{name} applies to {takers} methods only, got it for {self.method!r} ({kind.label})"
                )
        if self.benchmarl_algorithm_overrides or self.benchmarl_model_overrides:
            # keys (and plain-typed values) against BenchMARL's dataclasses, when the extra imports
            from sb3_mprs.baselines.benchmarl_bridge import options

            options.check_algorithm_overrides(
                self.method, self.benchmarl_algorithm_overrides, "RunSpec.benchmarl_algorithm_overrides"
            )
            options.check_model_overrides(self.benchmarl_model_overrides, "RunSpec.benchmarl_model_overrides")
        config = self.search_config()  # validates env_overrides
        if self.cooperative is not None:
            if not kind.cooperative:
                takers = " or ".join(k.label for k in registry.KINDS if k.cooperative)
                raise ValueError(
                    f"RunSpec.cooperative needs a {takers} method (a trained model flies the cooperative UAVs), "
                    f"got method {self.method!r} ({kind.label})"
                )
            check_int("RunSpec.cooperative", self.cooperative, 0, config.n_uavs)
        if self.method in PRESETS:
            self.shaping_config()  # validates shaping_overrides
        check_algo_overrides(self.algo_overrides, "RunSpec.algo_overrides[{key!r}]")  # values and ranges
        planner = self.algo_overrides.get("warm_start")
        if planner is not None:
            if config.local_obs != "rich":
                raise ValueError(
                    f"RunSpec.algo_overrides['warm_start']={planner!r} flies a planner that reads the rich local "
                    f"observation, but env_overrides give local_obs={config.local_obs!r}; drop the warm start or "
                    "use local_obs='rich'"
                )

    # ------------------------------------------------------------------ derived
    @property
    def method_info(self) -> registry.Method:
        """The method's entry of the registry (:mod:`sb3_mprs.experiments.methods`)."""
        return registry.get(self.method)

    @property
    def kind(self) -> str:
        """The rows' ``kind`` column: the method's kind name, or ``"cooperation"`` for a run with ``cooperative``."""
        return "cooperation" if self.cooperative is not None else self.method_info.kind.name

    @property
    def final_episodes(self) -> int:
        """Episodes of the run's final evaluation: ``final_eval_episodes``, or ``eval_episodes`` when it is ``None``."""
        return self.eval_episodes if self.final_eval_episodes is None else self.final_eval_episodes

    def identity(self) -> dict[str, Any]:
        """The columns that name the run in each of its rows (run id, method, kind, scenario, seed...)."""
        return {
            "run_id": self.run_id,
            "method": self.method,
            "kind": self.kind,
            "scenario": self.scenario,
            "seed": self.seed,
            "budget": self.budget,
            "cooperative": self.cooperative,
            "n_uavs": self.search_config().n_uavs,
        }

    @property
    def run_id(self) -> str:
        """``<method>-<scenario>-s<seed>[-c<k>]-<hash>`` (its folder name).

        The hash covers the whole spec *and* what it resolves to through today's defaults
        (:meth:`resolved`: every field of the world, the shaping config, the algorithm's arguments), so a
        changed default gives every affected run a new id and the runner never takes a run made under the
        old default for a finished one.
        """
        spec = self.to_dict()
        if "algo_overrides" in spec:  # an override spelling out a legacy learner value names the legacy run
            spec["algo_overrides"] = {k: v for k, v in spec["algo_overrides"].items() if not _is_legacy(k, v)}
        record = {"spec": spec, "resolved": self.resolved()}
        digest = hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()[:10]
        coop = "" if self.cooperative is None else f"-c{self.cooperative}"
        return f"{self.method}-{self.scenario}-s{self.seed}{coop}-{digest}"

    def resolved(self) -> dict[str, Any]:
        """What the spec resolves to through the defaults of today's code (recorded in ``spec.json``, hashed in
        :attr:`run_id`).

        ``search_config``: every :class:`~sb3_mprs.envs.SearchConfig` field of :meth:`search_config`; for
        shaping presets, ``shaping_config`` (every :class:`~sb3_mprs.ShapingConfig` field of
        :meth:`shaping_config`) and ``centralised_critic``; for learned methods, ``algo_kwargs``: every
        argument a spec may set (``algo_overrides``) with :class:`~sb3_mprs.MPRSPPO`'s default, or SB3
        ``PPO``'s where MPRSPPO passes it on, and the overrides applied.  BenchMARL's own defaults are
        its package's and not resolved here (its version is in each run's ``done.json``).
        """
        out: dict[str, Any] = {"search_config": dataclasses.asdict(self.search_config())}
        if self.method in PRESETS:
            shaping, critic = self.shaping_config()
            out["shaping_config"] = dataclasses.asdict(shaping)
            out["centralised_critic"] = critic
        if self.method_info.kind is registry.LEARNED:
            algo = {**_algo_defaults(), **self.algo_kwargs()}
            out["algo_kwargs"] = {k: v for k, v in algo.items() if not _is_legacy(k, v)}
        return out

    def search_config(self) -> SearchConfig:
        """The world: the scenario with ``env_overrides``."""
        try:
            return make_config(self.scenario, **dict(self.env_overrides))
        except TypeError as err:
            raise ValueError(f"RunSpec.env_overrides: {err}") from err

    def shaping_config(self) -> tuple[ShapingConfig, bool]:
        """The preset's :class:`~sb3_mprs.ShapingConfig` with ``shaping_overrides``, and its centralised-critic flag."""
        if self.method not in PRESETS:
            raise ValueError(f"{self.method!r} is not a shaping preset ({list(PRESETS)}); it has no shaping config")
        shaping, critic = PRESETS[self.method]
        try:
            return shaping.replace(**dict(self.shaping_overrides)), critic
        except TypeError as err:
            raise ValueError(f"RunSpec.shaping_overrides: {err}") from err

    def algo_kwargs(self) -> dict[str, Any]:
        """``algo_overrides`` as recorded: keyword arguments of :class:`~sb3_mprs.MPRSPPO`, with ``warm_start``
        a planner's name (the runner builds the planner with the registry's ``Method.make``)."""
        return dict(self.algo_overrides)

    def training_spec(self) -> RunSpec:
        """The run that trains the model of a cooperation run (``cooperative=None``); itself otherwise."""
        return self if self.cooperative is None else dataclasses.replace(self, cooperative=None)

    # ------------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict (overrides as dicts); :meth:`from_dict` inverts it.

        The fields added after the first runs were stored (:data:`LATER_FIELDS`) are left out while they
        have their default, so the dict, and the run id hashed from it, of a spec that does not set them
        is what it was before they existed.
        """
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in LATER_FIELDS and value == f.default:
                continue
            out[f.name] = dict(value) if isinstance(value, Overrides) else value
        return out

    def record(self) -> dict[str, Any]:
        """What a run's ``spec.json`` holds: :meth:`to_dict` and, under ``"resolved"``, :meth:`resolved`."""
        return {**self.to_dict(), RESOLVED: json.loads(json.dumps(self.resolved()))}  # as read back (lists)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RunSpec:
        """Build a spec from :meth:`to_dict`'s (or :meth:`record`'s) output; unknown keys raise ``ValueError``.

        A ``"resolved"`` entry (:meth:`record`) is derived, not read: the spec resolves through today's defaults.
        A field that is missing takes its default (the fields of :data:`LATER_FIELDS` are missing from the
        ``spec.json`` of a run that does not set them).
        """
        names = {f.name for f in dataclasses.fields(cls)}
        data = {k: v for k, v in data.items() if k != RESOLVED}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"RunSpec.from_dict: unknown key(s) {unknown}; allowed: {sorted(names)}")
        return cls(**dict(data))

    def replace(self, **changes: Any) -> RunSpec:
        """A validated copy with ``changes``."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class ExperimentSpec:
    """A grid of runs: every method x scenario x seed (x cooperative count, for Table 6).

    The overrides are applied to the runs they concern: ``algo_overrides`` / ``shaping_overrides``
    to learned methods, ``benchmarl_overrides`` (and the other ``benchmarl_*`` fields) to BenchMARL methods,
    ``env_overrides`` to all.

    :param name: experiment name (its results go to ``out_dir/<name>/``)
    :param methods: methods, from :data:`METHODS`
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
    :param benchmarl_overrides: BenchMARL ``ExperimentConfig`` fields for the BenchMARL runs
    :param description: one line for reports
    :param benchmarl_algorithm_overrides: per BenchMARL method, fields of its algorithm's config:
        ``{"masac": {"alpha_init": 0.1}, "qmix": {"mixing_embed_dim": 64}}`` (QMIX and MASAC have different
        configs, so a field names its algorithm); each key must be one of the experiment's methods
    :param benchmarl_model_overrides: BenchMARL ``MlpConfig`` fields for the BenchMARL runs
    :param final_eval_episodes: episodes of each run's final evaluation (:class:`RunSpec`); ``None``: the last
        periodic evaluation is the final one
    :param scenario_budgets: per scenario, a budget in agent-steps that replaces ``budget`` for its runs, which
        are evaluated every ``eval_every`` scaled in proportion, so every scenario has as many evaluation
        points (:meth:`budget_of`); each key must be one of the experiment's scenarios. ``fig12`` sets it by
        task size (:func:`scaled_budgets`)
    :param benchmarl_reward_scale: factor on every UAV's training reward for the BenchMARL runs
        (:attr:`RunSpec.benchmarl_reward_scale`); their evaluations, and every other run, are unscaled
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
            check_int("ExperimentSpec.seeds[...]", seed, 0, _SEED_MAX)
        for name in (
            "env_overrides",
            "algo_overrides",
            "shaping_overrides",
            "benchmarl_overrides",
            "benchmarl_model_overrides",
        ):
            object.__setattr__(self, name, Overrides.build("ExperimentSpec", name, getattr(self, name), None))
        name = "benchmarl_algorithm_overrides"
        per_algorithm = Overrides.build("ExperimentSpec", name, getattr(self, name), frozenset(BENCHMARL_METHODS))
        for method in per_algorithm:
            if not isinstance(per_algorithm[method], dict):
                raise TypeError(
                    f"ExperimentSpec.{name}[{method!r}] must be a mapping of "
                    f"{ALGORITHM_CONFIGS[method]} fields, got {per_algorithm[method]!r}"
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
            extra = {
                name: getattr(self, name).get(method, {}) if name in _PER_ALGORITHM else getattr(self, name)
                for name in registry.get(method).kind.overrides
            }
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
        ("BenchMARL task", {"reward_scale": benchmarl_reward_scale})]``, one entry per BenchMARL method of the
        registry; the task's entry is empty while the scale is 1.
        """
        out: list[tuple[str, Mapping[str, Any]]] = [
            ("SearchConfig", self.env_overrides),
            ("MPRSPPO", self.algo_overrides),
            ("ShapingConfig", self.shaping_overrides),
            ("BenchMARL ExperimentConfig", self.benchmarl_overrides),
        ]
        for method in BENCHMARL_METHODS:
            out.append((f"BenchMARL {ALGORITHM_CONFIGS[method]}", self.benchmarl_algorithm_overrides.get(method, {})))
        out.append(("BenchMARL MlpConfig", self.benchmarl_model_overrides))
        scale = self.benchmarl_reward_scale
        out.append(("BenchMARL task", {} if scale == 1.0 else {"reward_scale": scale}))
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict; the fields of :data:`LATER_FIELDS` are left out while they have their default."""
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


# ------------------------------------------------------------------------------ ready experiments
@dataclass(frozen=True)
class Budget:
    """Default budget of a ready experiment.

    :param budget: agent-steps per training run
    :param seeds: number of seeds (``0 .. seeds - 1``)
    :param eval_points: evaluations over training (``eval_every = budget // eval_points``)
    :param eval_episodes: episodes per evaluation
    :param final_eval_episodes: episodes of the final evaluation (``None``: the last periodic one is final)
    """

    budget: int
    seeds: int
    eval_points: int
    eval_episodes: int
    final_eval_episodes: int | None = None

    def __post_init__(self) -> None:
        check_int("Budget.budget", self.budget, 1)
        check_int("Budget.seeds", self.seeds, 1)
        check_int("Budget.eval_points", self.eval_points, 1)
        check_int("Budget.eval_episodes", self.eval_episodes, 1)
        if self.final_eval_episodes is not None:
            check_int("Budget.final_eval_episodes", self.final_eval_episodes, self.eval_episodes + 1)


QUICK = Budget(budget=1_000_000, seeds=5, eval_points=25, eval_episodes=20)
"""Quick budget: 1M agent-steps per training run, 5 seeds, an evaluation every 40k agent-steps on 20 episodes.

Why this budget, and what it costs on a 2-core machine, is in ``docs/experiments.md`` ("The quick
budget"); the measured run times are the ``compute:`` lines of the reports in ``docs/results/``."""
FULL = Budget(budget=3_000_000, seeds=10, eval_points=50, eval_episodes=50)
"""Full budget: 3M agent-steps, 10 seeds as in the paper (which does not state its training length)."""
PAPER = Budget(budget=5_000_000, seeds=10, eval_points=50, eval_episodes=50, final_eval_episodes=200)
"""The paper-scale budget of issue 15: 5M agent-steps, 10 seeds, an evaluation every 100k agent-steps (2% of the
budget) on 50 episodes and the final one on 200."""
BUDGETS: dict[str, Budget] = {"quick": QUICK, "full": FULL, "paper": PAPER}
"""The budgets by name (``experiment(..., scale=name)``, ``sb3-mprs reproduce --full`` / ``--paper``)."""


@dataclass(frozen=True)
class _Template:
    """A ready experiment: its methods, scenarios and report line.

    :param cooperative: the cooperative-UAV counts of a cooperation ablation
    :param scale_budgets: an experiment that compares task scales: the budget given is
        :data:`REFERENCE_SCENARIO`'s and each other scenario gets it scaled by its number of UAVs
        (:func:`scaled_budgets`)
    """

    methods: tuple[str, ...]
    scenarios: tuple[str, ...]
    description: str
    cooperative: tuple[int, ...] = field(default=())
    scale_budgets: bool = False


EXPERIMENTS: dict[str, _Template] = {
    "table3": _Template(
        ("mprs", "none", "masac", "qmix", "scanline", "greedy", "oracle"),
        ("4v6",),
        "Table 3 / Figs. 13-14: MPRS-MAPPO vs MAPPO, MASAC, QMIX, Scanline, the greedy belief planner and "
        "the oracle ceiling on 4v6",
    ),
    "table5": _Template(
        ("mprs", "no_warmup", "fixed", "edge", "pmax", "pcov", "none", "greedy", "oracle"),
        ("4v6",),
        "Table 5 / Fig. 15: the ablations of Table 4 on 4v6, beside the greedy planner and the oracle ceiling",
    ),
    "table6": _Template(
        ("mprs",),
        ("4v6",),
        "Table 6: cooperative (trained MPRS-MAPPO) vs random UAVs on 4v6",
        cooperative=(4, 3, 2, 1),
    ),
    "fig10": _Template(("mprs",), ("4v6",), "Figs. 9-10: MPRS-MAPPO training curves and fusion weights on 4v6"),
    "fig12": _Template(
        ("mprs",),
        ("2v3", "4v6", "6v9"),
        "Fig. 12: MPRS-MAPPO at three task scales, budgets scaled by the number of UAVs (2v3 half of 4v6's, "
        "6v9 1.5 times: the same environment steps)",
        scale_budgets=True,
    ),
}
"""The ready experiments; :func:`experiment` turns one into an :class:`ExperimentSpec`."""


def experiment(
    name: str,
    quick: bool = True,
    budget: int | None = None,
    seeds: int | Sequence[int] | None = None,
    eval_every: int | None = None,
    eval_episodes: int | None = None,
    methods: Sequence[str] | None = None,
    scale: str | None = None,
    scenario_budgets: Mapping[str, int] | None = None,
    **fields: Any,
) -> ExperimentSpec:
    """A ready experiment of :data:`EXPERIMENTS` at the quick (default), full or paper-scale budget, with overrides.

    >>> spec = experiment("table5", budget=200_000, seeds=3)      # 9 methods (Table 4, greedy, oracle) x 3 seeds
    >>> len(spec.runs())
    27

    ``fig12`` compares task scales: its ``budget`` (and ``eval_every``) is 4v6's (:data:`REFERENCE_SCENARIO`,
    also when 4v6 is not among the scenarios), and every other scenario gets
    ``budget * n_uavs(scenario) // n_uavs("4v6")`` agent-steps (:func:`scaled_budgets`: 2v3 half of it, 6v9 1.5
    times, the same number of environment steps), evaluated as many times:

    >>> spec = experiment("fig12", scale="paper")
    >>> [spec.budget_of(s) for s in spec.scenarios]
    [(2500000, 50000), (5000000, 100000), (7500000, 150000)]

    :param name: ``table3``, ``table5``, ``table6``, ``fig10`` or ``fig12``
    :param quick: :data:`QUICK` (True) or :data:`FULL` (False) defaults
    :param budget: agent-steps per run (default: the budget's); for ``fig12``, per 4v6 run
    :param seeds: a count ``n`` (seeds ``0..n-1``) or the seeds themselves
    :param eval_every: agent-steps between evaluations (default: ``budget // eval_points``); for ``fig12``, of the
        4v6 runs
    :param eval_episodes: episodes per evaluation
    :param methods: a subset of the experiment's methods (or any methods) instead of its own
    :param scale: a budget of :data:`BUDGETS` by name (``"quick"``, ``"full"``, ``"paper"``), which takes the
        place of ``quick``; the paper-scale one also sets ``final_eval_episodes`` (unless given)
    :param scenario_budgets: :attr:`ExperimentSpec.scenario_budgets`, per scenario a budget instead of
        ``budget``; ``None`` (default): ``fig12``'s scaling by task size, none for the other experiments; given
        (``{}`` included: one budget for every scenario), it replaces the scaling, and a scenario it leaves
        out gets ``budget``
    :param fields: any other :class:`ExperimentSpec` field (``n_envs``, ``scenarios``, ``cooperative``,
        ``env_overrides``, ...), replacing the experiment's own
    :return: the :class:`ExperimentSpec`
    """
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; choose one of {sorted(EXPERIMENTS)}")
    template = EXPERIMENTS[name]
    if scale is None:
        defaults = QUICK if quick else FULL
    else:
        defaults = BUDGETS[check_choice("experiment scale", scale, tuple(BUDGETS))]
    budget = int(check_int("experiment budget", defaults.budget if budget is None else budget, 1) or 1)
    if seeds is None:
        seeds = defaults.seeds
    seed_list: Sequence[int]
    if isinstance(seeds, numbers.Integral) and not isinstance(seeds, bool):
        seed_list = tuple(range(int(check_int("experiment seeds", seeds, 1) or 1)))
    else:
        seed_list = tuple(seeds)  # type: ignore[arg-type]  # an int was handled above
    if eval_every is None:
        eval_every = max(1, budget // defaults.eval_points)
    values: dict[str, Any] = {
        "name": name,
        "methods": tuple(template.methods if methods is None else methods),
        "scenarios": template.scenarios,
        "seeds": tuple(seed_list),
        "budget": budget,
        "eval_every": eval_every,
        "eval_episodes": defaults.eval_episodes if eval_episodes is None else eval_episodes,
        "cooperative": template.cooperative,
        "description": template.description,
    }
    if defaults.final_eval_episodes is not None:
        values["final_eval_episodes"] = defaults.final_eval_episodes
    values.update(fields)
    if scenario_budgets is not None:
        return ExperimentSpec(**values, scenario_budgets=scenario_budgets)
    spec = ExperimentSpec(**values)  # validated before the scaling reads its scenarios and env_overrides
    if not template.scale_budgets:
        return spec
    return spec.replace(scenario_budgets=scaled_budgets(spec.budget, spec.scenarios, spec.env_overrides))
