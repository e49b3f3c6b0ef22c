"""One run: :class:`RunSpec`, a method on a scenario with one seed, and its id.

A run is a pure function of its spec ("train = f(config, seed)"): :func:`~sb3_mprs.experiments.runner.run.run_one`
reads nothing but the :class:`RunSpec` and writes its rows, logs and model under ``out_dir/runs/<run_id>/``.
The run id (:attr:`RunSpec.run_id`) hashes the spec's content and what it resolves to through today's defaults
(:meth:`RunSpec.resolved`), so two experiments that need the same run share it and it is computed once, and a
changed default gives the runs it affects new ids.

The fields of one kind of method (:class:`~sb3_mprs.experiments.methods.Kind`) are refused for the others,
and a run with ``cooperative=k`` (Table 6) flies the trained model of the same spec without it
(:meth:`RunSpec.training_spec`) on ``k`` UAVs.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import inspect
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from sb3_mprs._validation import SEED_MAX, check_choice, check_int
from sb3_mprs.baselines.benchmarl_bridge.options import TASK_OPTIONS, check_reward_scale, check_task_overrides
from sb3_mprs.envs.config import SCENARIOS, SearchConfig, make_config
from sb3_mprs.envs.kinematics import N_ACTIONS
from sb3_mprs.envs.state import LocalLayout
from sb3_mprs.experiments import methods as registry
from sb3_mprs.experiments.overrides import ALGO_FIELDS, Overrides, check_algo_overrides
from sb3_mprs.mprs_ppo.arguments import EXTRACTOR_KWARGS, check_policy_context
from sb3_mprs.shaping.config import PRESETS, ShapingConfig, shaping_takes_effect

# Views of the registry (sb3_mprs.experiments.methods), for callers that want the keys of one kind
BENCHMARL_METHODS: tuple[str, ...] = registry.keys(registry.BENCHMARL)
"""BenchMARL algorithms (optional extra ``sb3_mprs[benchmarl]``; skipped when it is not installed)."""
HEURISTIC_METHODS: tuple[str, ...] = registry.keys(registry.HEURISTIC)
"""Hand-written policies of :mod:`sb3_mprs.baselines` (evaluated, never trained)."""
METHODS: tuple[str, ...] = registry.keys()
"""Every method name a spec accepts: the keys of :data:`~sb3_mprs.experiments.methods.REGISTRY`."""
TRAINABLE_METHODS: tuple[str, ...] = tuple(k for k, m in registry.REGISTRY.items() if m.kind.trained)
"""Methods that are trained (and so have a budget, a model and a learning curve)."""

EVAL_SEED = 10_000
"""First seed of the evaluation episodes (training env copies are seeded ``seed .. seed + n_envs - 1``)."""
STD_WINDOW = 10
"""Evaluation points in the rolling standard deviation of the return curve (the paper's "return std")."""

RESOLVED = "resolved"
"""The key of :meth:`RunSpec.resolved` in a run's ``spec.json`` (:meth:`RunSpec.record`)."""

_SHAPING_FIELDS = frozenset(f.name for f in dataclasses.fields(ShapingConfig)) - {"potentials"}  # functions: not JSON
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


_RUN_OVERRIDES = (  # env_overrides: every kind; a kind that does not take one refuses it unless at its default
    "algo_overrides",
    "shaping_overrides",
    "benchmarl_overrides",
    "benchmarl_algorithm_overrides",
    "benchmarl_model_overrides",
    "benchmarl_reward_scale",
    "heuristic_overrides",
    "benchmarl_task_overrides",
)
LATER_FIELDS = frozenset(
    {
        "benchmarl_algorithm_overrides",
        "benchmarl_model_overrides",
        "final_eval_episodes",
        "scenario_budgets",
        "benchmarl_reward_scale",
        "heuristic_overrides",
        "benchmarl_task_overrides",
    }
)
"""Spec fields (of :class:`RunSpec` or :class:`.ExperimentSpec`) added after runs were stored under ids hashed without
them: ``to_dict`` leaves each one out while it has its default, so every spec that does not set them keeps its run
id and its ``experiment.json`` (pinned by ``tests/test_spec_run_ids.py``)."""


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
    :param heuristic_overrides: options of the heuristic's policy class (:attr:`.Method.options`: Scanline's
        ``pattern`` and ``inset``), heuristic methods only; ``{"pattern": "rows"}`` names the Scanline runs made
        before the rings became its default (their ids)
    :param benchmarl_task_overrides: the task's own options
        (:data:`~sb3_mprs.baselines.benchmarl_bridge.options.TASK_OPTIONS`: ``critic_input``, what QMIX's mixer and
        the MASAC critic read; ``env_backend``), BenchMARL methods only; an option at its default is dropped, so
        spelling one out names the same run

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
    heuristic_overrides: Mapping[str, Any] = Overrides()
    benchmarl_task_overrides: Mapping[str, Any] = Overrides()

    def __post_init__(self) -> None:
        check_choice("RunSpec.method", self.method, METHODS)
        kind = registry.get(self.method).kind
        check_choice("RunSpec.scenario", self.scenario, SCENARIOS)
        check_int("RunSpec.seed", self.seed, 0, SEED_MAX)
        check_int("RunSpec.budget", self.budget, 1)
        check_int("RunSpec.eval_every", self.eval_every, 0)
        check_int("RunSpec.eval_episodes", self.eval_episodes, 1)
        check_int("RunSpec.n_envs", self.n_envs, 1)
        check_int("RunSpec.eval_seed", self.eval_seed, 0, SEED_MAX)
        check_int("RunSpec.std_window", self.std_window, 2)
        check_final_eval_episodes("RunSpec", self.final_eval_episodes, self.eval_episodes)
        for name, allowed in (
            ("env_overrides", _SEARCH_FIELDS),
            ("algo_overrides", ALGO_FIELDS),
            ("shaping_overrides", _SHAPING_FIELDS),
            ("benchmarl_overrides", None),
            ("benchmarl_algorithm_overrides", None),
            ("benchmarl_model_overrides", None),
            ("heuristic_overrides", None),
            ("benchmarl_task_overrides", frozenset(TASK_OPTIONS)),
        ):
            object.__setattr__(self, name, Overrides.build("RunSpec", name, getattr(self, name), allowed))
        name = "benchmarl_task_overrides"
        task = check_task_overrides(getattr(self, name), f"RunSpec.{name}")  # defaults dropped: the same run
        object.__setattr__(self, name, Overrides.build("RunSpec", name, task, None))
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
            if self.shaping_overrides and not shaping_takes_effect(self.method, self.shaping_overrides):
                raise ValueError(
                    f"RunSpec.shaping_overrides {dict(self.shaping_overrides)} have no effect on method "
                    f"{self.method!r}: its shaping is off (no potential fields) and stays off with them, so the run "
                    f"would train as without them under another run id; drop them, turn shaping on "
                    f"(fields=[...]), or use a method that shapes "
                    f"({', '.join(m for m, (c, _) in PRESETS.items() if c.enabled)})"
                )
        check_algo_overrides(self.algo_overrides, "RunSpec.algo_overrides[{key!r}]")  # values and ranges
        if self.algo_overrides.get("policy_kwargs"):  # what needs the world: the extractor's keys, prior_block
            extractor = self.algo_overrides.get("features_extractor", "flatten")
            check_policy_context(
                "RunSpec.algo_overrides['policy_kwargs']",
                self.algo_overrides["policy_kwargs"],
                extractor=extractor,
                extractor_kwargs=EXTRACTOR_KWARGS[extractor],
                width=LocalLayout.from_config(config).size,
                n_actions=N_ACTIONS,
            )
        if self.heuristic_overrides:
            self.method_info.check_options(self.heuristic_overrides, "RunSpec.heuristic_overrides[{key!r}]")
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
        return self.id_with(self.resolved())

    def id_with(self, resolved: Mapping[str, Any]) -> str:
        """The :attr:`run_id` this spec had when it resolved to ``resolved``: the id of the run whose ``spec.json``
        records this spec and ``resolved`` (under the defaults of the code that made it), which a folder's name must
        be (a ``spec.json`` edited, its checksum re-recorded, names another run)."""
        spec = self.to_dict()
        if "algo_overrides" in spec:  # an override spelling out a legacy learner value names the legacy run
            spec["algo_overrides"] = {k: v for k, v in spec["algo_overrides"].items() if not _is_legacy(k, v)}
        if "heuristic_overrides" in spec:  # so does a heuristic option spelling out its legacy value
            legacy = self.method_info.legacy_options
            kept = {k: v for k, v in spec.pop("heuristic_overrides").items() if k not in legacy or legacy[k] != v}
            if kept:
                spec["heuristic_overrides"] = kept
        record = {"spec": spec, "resolved": resolved}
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
        ``PPO``'s where MPRSPPO passes it on, and the overrides applied; ``feature_norm`` and ``action_prior``
        as :func:`~sb3_mprs.mprs_ppo.defaults.learner_defaults` resolves them for the run's world, and
        ``warm_start_options``, the options of a warm-start planner that has any (Scanline's); for heuristics
        with options, ``policy_options`` (:meth:`.Method.resolved_options`, left out at the legacy ones).  BenchMARL's
        own defaults are its package's and not resolved here (its version is in each run's ``done.json``).
        """
        out: dict[str, Any] = {"search_config": dataclasses.asdict(self.search_config())}
        if self.method in PRESETS:
            shaping, critic = self.shaping_config()
            out["shaping_config"] = shaping.record()
            out["centralised_critic"] = critic
        if self.method_info.kind is registry.LEARNED:
            from sb3_mprs.mprs_ppo.defaults import learner_defaults  # loads the algorithm (torch), as the defaults do

            algo = {**_algo_defaults(), **self.algo_kwargs()}
            algo["feature_norm"], algo["action_prior"] = learner_defaults(
                algo["feature_norm"], algo["action_prior"], algo["features_extractor"], self.search_config()
            )
            out["algo_kwargs"] = {k: v for k, v in algo.items() if not _is_legacy(k, v)}
            planner = algo.get("warm_start")
            options = None if planner is None else registry.get(planner).resolved_options({})
            if options is not None:  # the planner's own options (Scanline's rings): a warm start from the rows differs
                out["warm_start_options"] = options
        if self.method_info.kind is registry.HEURISTIC:
            options = self.method_info.resolved_options(self.heuristic_overrides)
            if options is not None:  # left out at the legacy options: the runs made before them keep their ids
                out["policy_options"] = options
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
