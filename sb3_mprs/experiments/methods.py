"""The methods an experiment can run: one registry (:data:`REGISTRY`) that every caller asks.

A :class:`Method` is a key (``"mprs"``, ``"qmix"``, ``"greedy"``...), its display names and its
:class:`Kind`.  The kind says everything that differs between families of methods, so no other module
tests a kind's name:

- :data:`LEARNED`: trained by :class:`~sb3_mprs.MPRSPPO` (SB3), its policy is ``runs/<id>/model.zip``, it takes
  ``algo_overrides`` and ``shaping_overrides``;
- :data:`BENCHMARL`: trained by BenchMARL (optional extra), its policy is ``runs/<id>/benchmarl/``, it takes
  ``benchmarl_overrides``, ``benchmarl_algorithm_overrides``, ``benchmarl_model_overrides``,
  ``benchmarl_reward_scale`` and ``benchmarl_task_overrides``;
- :data:`HEURISTIC`: not trained (evaluated once), its policy is rebuilt from the spec, it takes
  ``heuristic_overrides`` (the options a method lists in :attr:`Method.options`: Scanline's ``pattern`` and
  ``inset``).  One of them, ``"oracle"``, is a privileged ceiling (it sees the targets; :data:`CEILINGS`).

Cooperation runs (Table 6) are not a kind of their own: a run of a kind with ``cooperative=True`` whose
spec sets ``cooperative=k`` flies its trained model on ``k`` UAVs (see the runner).

>>> get("none").display("table5")
'Baseline (MAPPO)'
>>> get("qmix").kind.trained
True
"""

from __future__ import annotations

import importlib
import inspect
import shutil
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from sb3_mprs.experiments.run_evaluation import evaluate_once
from sb3_mprs.experiments.run_evaluation import final_evaluation as final_evaluation
from sb3_mprs.shaping.config import PRESET_NAMES, PRESETS

if TYPE_CHECKING:
    from sb3_mprs.envs.config import SearchConfig
    from sb3_mprs.shaping.config import ShapingConfig

MODEL = "model.zip"
"""File of a learned run's trained model (in its run folder)."""
BENCHMARL_DIR = "benchmarl"
"""Folder of a BenchMARL run's experiment (checkpoint and ``config.pkl``) in its run folder."""

Rows = list[dict[str, Any]]


class Run(Protocol):
    """What a kind reads of a run: a :class:`~sb3_mprs.experiments.spec.run.RunSpec` is one.

    A protocol rather than the class, so that the registry imports nothing of the specs (which import it).
    """

    @property
    def run_id(self) -> str: ...
    @property
    def method(self) -> str: ...
    @property
    def method_info(self) -> Method: ...
    @property
    def scenario(self) -> str: ...
    @property
    def seed(self) -> int: ...
    @property
    def budget(self) -> int: ...
    @property
    def eval_every(self) -> int: ...
    @property
    def eval_episodes(self) -> int: ...
    @property
    def eval_seed(self) -> int: ...
    @property
    def n_envs(self) -> int: ...
    @property
    def cooperative(self) -> int | None: ...
    @property
    def final_eval_episodes(self) -> int | None: ...
    @property
    def final_episodes(self) -> int: ...
    @property
    def benchmarl_overrides(self) -> Mapping[str, Any]: ...
    @property
    def benchmarl_algorithm_overrides(self) -> Mapping[str, Any]: ...
    @property
    def benchmarl_model_overrides(self) -> Mapping[str, Any]: ...
    @property
    def benchmarl_reward_scale(self) -> float: ...
    @property
    def heuristic_overrides(self) -> Mapping[str, Any]: ...
    @property
    def benchmarl_task_overrides(self) -> Mapping[str, Any]: ...
    def identity(self) -> dict[str, Any]: ...
    def search_config(self) -> SearchConfig: ...
    def shaping_config(self) -> tuple[ShapingConfig, bool]: ...
    def algo_kwargs(self) -> dict[str, Any]: ...
    def to_dict(self) -> dict[str, Any]: ...


class Speed(Protocol):
    """What a kind's estimate reads of a measured speed: a :class:`~sb3_mprs.experiments.bench.Throughput` is one."""

    @property
    def fps(self) -> float: ...
    @property
    def eval_s_per_episode(self) -> float: ...
    @property
    def heuristic_s_per_episode(self) -> float: ...


class Kind:
    """A family of methods: how its runs train, evaluate, save and reload a policy.

    :param name: the value of the rows' ``kind`` column (``"learned"``, ``"benchmarl"``, ``"heuristic"``)
    :param label: how messages name the family (``"learned"``, ``"BenchMARL"``, ``"heuristic"``)
    :param trained: runs are trained (they have a budget, a learning curve and a saved model)
    :param overrides: the :class:`~sb3_mprs.experiments.RunSpec` fields of one kind that its runs take: the
        overrides and settings such as ``benchmarl_reward_scale`` (``env_overrides`` is for every kind and not
        listed); a run of another kind must leave them at their defaults
    :param cooperative: a trained model of this kind can fly part of a team (Table 6)
    """

    def __init__(
        self, name: str, label: str, trained: bool, overrides: tuple[str, ...] = (), cooperative: bool = False
    ) -> None:
        self.name = name
        self.label = label
        self.trained = trained
        self.overrides = overrides
        self.cooperative = cooperative

    def __repr__(self) -> str:
        return f"<Kind {self.name}>"

    def unavailable(self) -> str | None:
        """Why runs of this kind cannot run here (a missing optional extra), or ``None``."""
        return None

    def run(
        self, spec: Run, directory: Path, tensorboard: bool, progress: bool, checkpoint_every: int | None = None
    ) -> tuple[Rows, Any]:
        """Train and/or evaluate ``spec`` in ``directory`` (saving its model there).

        :param checkpoint_every: agent-steps between checkpoints in ``directory`` (``None``: the default of
            :func:`~sb3_mprs.experiments.checkpoint.default_every`, ``0``: none); a run that finds a
            checkpoint there resumes from it.  Learned runs, and BenchMARL runs on the batched env; the other
            runs ignore it (they are redone from zero).
        :return: the evaluation rows (without ``return_std``) and the final policy (SB3's ``predict``)
        """
        raise NotImplementedError

    def load(self, spec: Run, directory: Path) -> Any:
        """The policy of the finished run of ``spec`` whose folder is ``directory``."""
        raise NotImplementedError

    def has_checkpoint(self, directory: Path) -> bool:
        """Whether the unfinished run folder ``directory`` holds a checkpoint to resume from (the runner keeps it)."""
        return False

    def seconds(self, spec: Run, speed: Speed) -> float | None:
        """Estimated run time of ``spec`` at the measured ``speed`` (``None``: not estimated)."""
        return None


class _Learned(Kind):
    def run(
        self, spec: Run, directory: Path, tensorboard: bool, progress: bool, checkpoint_every: int | None = None
    ) -> tuple[Rows, Any]:
        """Train with :class:`~sb3_mprs.MPRSPPO`, checkpointing in ``directory``; resume from its newest checkpoint."""
        from stable_baselines3.common.logger import configure

        from sb3_mprs.experiments import checkpoint
        from sb3_mprs.experiments.callbacks import PeriodicEvalCallback, ProgressBarCallback
        from sb3_mprs.mprs_ppo import MPRSPPO
        from sb3_mprs.vec_env import make_vec_env

        every = checkpoint.resolve_every(spec, checkpoint_every)
        config = spec.search_config()
        resumed = checkpoint.find(directory, spec)
        if resumed is None:
            checkpoint.clear(directory)  # none to resume from (or none usable): this run starts from zero
        env = make_vec_env(config, n_envs=spec.n_envs, seed=spec.seed) if resumed is None else resumed.env
        try:
            if resumed is None:
                shaping, critic = spec.shaping_config()
                kwargs = spec.algo_kwargs()
                if kwargs.get("warm_start") is not None:  # a heuristic's name -> the planner itself
                    kwargs["warm_start"] = get(kwargs["warm_start"]).make(config, seed=spec.seed)
                model = MPRSPPO(
                    "MlpPolicy",
                    env,
                    shaping=shaping,
                    centralised_critic=critic,
                    seed=spec.seed,
                    verbose=0,
                    **kwargs,
                )
            else:
                model = resumed.load_model()
            model.set_logger(configure(str(directory), ["csv", "tensorboard"] if tensorboard else ["csv"]))
            evaluator = PeriodicEvalCallback(
                config, spec.eval_every, spec.eval_episodes, spec.eval_seed, spec.identity()
            )
            checkpointer = checkpoint.CheckpointCallback(directory, spec, every, evaluator)
            callbacks: list[Any] = [evaluator, checkpointer]
            if progress:
                callbacks.append(
                    ProgressBarCallback(spec.budget, desc=f"{spec.method} {spec.scenario} seed {spec.seed}")
                )
            if resumed is None:
                model.learn(spec.budget, callback=callbacks)
            else:
                resumed.restore(model, evaluator, checkpointer)  # the random states last
                model.learn(spec.budget - model.num_timesteps, callback=callbacks, reset_num_timesteps=False)
            model.save(directory / MODEL)
            model.logger.close()
            if resumed is not None:
                resumed.finish(checkpointer)
        finally:
            env.close()
        return evaluator.rows, model

    def load(self, spec: Run, directory: Path) -> Any:
        return load_model(directory / MODEL)

    def has_checkpoint(self, directory: Path) -> bool:
        from sb3_mprs.experiments import checkpoint

        return checkpoint.latest(directory) is not None

    def seconds(self, spec: Run, speed: Speed) -> float | None:
        points = 2 + (spec.budget // spec.eval_every if spec.eval_every else 0)
        episodes = points * spec.eval_episodes + (spec.final_eval_episodes or 0)
        return spec.budget / speed.fps + episodes * speed.eval_s_per_episode


class _BenchMARL(Kind):
    def unavailable(self) -> str | None:
        from sb3_mprs.baselines import benchmarl_bridge

        if benchmarl_bridge.benchmarl_available():
            return None
        return f"BenchMARL is not installed ({benchmarl_bridge.INSTALL_HINT})"

    def run(
        self, spec: Run, directory: Path, tensorboard: bool, progress: bool, checkpoint_every: int | None = None
    ) -> tuple[Rows, Any]:
        """Train with BenchMARL, evaluated on the run's schedule during training as the SB3 runs are.

        The evaluations (:func:`evaluate_once`) play the world itself, not the env copies BenchMARL trains on:
        with a ``benchmarl_reward_scale`` the rows are still in the world's units.
        """
        from sb3_mprs.baselines import benchmarl_bridge
        from sb3_mprs.experiments import checkpoint

        rows = _Rows()
        task = dict(spec.benchmarl_task_overrides)
        # the one-copy PettingZoo path cannot be checkpointed (its copies live in TorchRL's SerialEnv): redone instead
        # by default a fifth of the budget apart: each checkpoint holds the replay buffer at its whole capacity
        every = 0 if task.get("env_backend") == "pettingzoo" else checkpoint.resolve_every(spec, checkpoint_every, 5)

        def on_eval(policy: Any, agent_steps: int) -> None:
            rows.rows.extend(evaluate_once(spec, policy, agent_steps))

        def on_resume(frames: int, earlier_seconds: float) -> None:
            checkpoint.record_resume(directory, frames * spec.search_config().n_uavs, earlier_seconds)

        policy = benchmarl_bridge.train_benchmarl(
            spec.method,
            spec.search_config(),
            agent_steps=spec.budget,
            seed=spec.seed,
            save_dir=directory / BENCHMARL_DIR,
            experiment_overrides=dict(spec.benchmarl_overrides) or None,
            algorithm_overrides=dict(spec.benchmarl_algorithm_overrides) or None,
            model_overrides=dict(spec.benchmarl_model_overrides) or None,
            on_eval=on_eval,
            eval_every=spec.eval_every,
            reward_scale=spec.benchmarl_reward_scale,
            checkpoint_every=every,
            resume_hooks=rows,
            on_resume=on_resume,
            **task,
        )
        # an earlier attempt whose checkpoint could not be resumed leaves its experiment folder: one is reloaded
        kept = getattr(policy, "save_dir", None)
        for other in (directory / BENCHMARL_DIR).glob("*/"):
            if kept is not None and other.resolve() != Path(kept).resolve():
                shutil.rmtree(other)
        return rows.rows, policy

    def load(self, spec: Run, directory: Path) -> Any:
        from sb3_mprs.baselines import benchmarl_bridge

        return benchmarl_bridge.load_benchmarl(directory / BENCHMARL_DIR)

    def has_checkpoint(self, directory: Path) -> bool:
        return any((directory / BENCHMARL_DIR).glob("*/checkpoints/checkpoint_*.pt"))


class _Rows:
    """A BenchMARL run's evaluation rows, kept with its checkpoints (the bridge's ``resume_hooks``)."""

    def __init__(self) -> None:
        self.rows: Rows = []

    def get_state(self) -> Rows:
        return list(self.rows)

    def set_state(self, state: Rows) -> None:
        self.rows = list(state)


class _Heuristic(Kind):
    def run(
        self, spec: Run, directory: Path, tensorboard: bool, progress: bool, checkpoint_every: int | None = None
    ) -> tuple[Rows, Any]:
        rows = evaluate_once(spec, self.load(spec, directory), 0, spec.final_episodes)
        return rows, self.load(spec, directory)  # a fresh policy: the trajectory starts from its seed too

    def load(self, spec: Run, directory: Path) -> Any:
        return get(spec.method).make(spec.search_config(), seed=spec.seed, **spec.heuristic_overrides)

    def seconds(self, spec: Run, speed: Speed) -> float | None:
        return spec.final_episodes * speed.heuristic_s_per_episode


LEARNED: Kind = _Learned(
    "learned", "learned", trained=True, overrides=("algo_overrides", "shaping_overrides"), cooperative=True
)
"""Shaping presets of :class:`~sb3_mprs.MPRSPPO`, trained with SB3."""
BENCHMARL: Kind = _BenchMARL(
    "benchmarl",
    "BenchMARL",
    trained=True,
    overrides=(
        "benchmarl_overrides",
        "benchmarl_algorithm_overrides",
        "benchmarl_model_overrides",
        "benchmarl_reward_scale",
        "benchmarl_task_overrides",
    ),
)
"""BenchMARL algorithms (optional extra ``sb3_mprs[benchmarl]``; skipped when it is not installed)."""
HEURISTIC: Kind = _Heuristic("heuristic", "heuristic", trained=False, overrides=("heuristic_overrides",))
"""Hand-written policies of :mod:`sb3_mprs.baselines`, evaluated, never trained."""
KINDS: tuple[Kind, ...] = (LEARNED, BENCHMARL, HEURISTIC)
"""Every kind, in the order of :data:`REGISTRY`."""


@dataclass(frozen=True)
class Method:
    """One method of the experiments.

    :param key: its name in specs, rows and on the command line
    :param kind: its :class:`Kind`
    :param name: display name (tables, legends)
    :param table_names: display names in one report only, e.g. ``{"table5": "Baseline (MAPPO)"}``
    :param policy_class: for heuristics, the class in :mod:`sb3_mprs.baselines` (``"ScanlinePolicy"``)
    :param options: for heuristics, the keyword arguments of the class a spec may set (``heuristic_overrides``);
        the class checks their values (its ``check_options(options, name)``)
    :param legacy_options: the option values that rebuild the policy of the runs stored before the options
        existed: while the options resolve to them, :meth:`resolved_options` is ``None`` and the runs keep
        their ids
    """

    key: str
    kind: Kind
    name: str
    table_names: Mapping[str, str] = field(default_factory=dict)
    policy_class: str | None = None
    options: tuple[str, ...] = ()
    legacy_options: Mapping[str, Any] = field(default_factory=dict)

    def display(self, table: str = "") -> str:
        """The display name in report ``table`` (``""``: the general one)."""
        return self.table_names.get(table, self.name)

    def make(self, config: SearchConfig, seed: int | None = None, **options: Any) -> Any:
        """A new heuristic policy for ``config`` with ``options`` (``ValueError`` for a method that is no heuristic)."""
        self.check_options(options, "options[{key!r}]")
        return self._policy_class()(config, seed=seed, **options)

    def check_options(self, options: Mapping[str, Any], name: str) -> None:
        """``ValueError`` for a key that is not one of :attr:`options`; the policy class's own checks for the values.

        :param name: how a message names one value, a format string of ``key`` (``"--heuristic {key}"``)
        """
        cls = self._policy_class()  # a heuristic
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            takes = f"its options are {list(self.options)}" if self.options else "it takes none"
            raise ValueError(f"{name.format(key=unknown[0])}: {self.key!r} has no option {unknown[0]!r}; {takes}")
        if options:
            cls.check_options(options, name)

    def resolved_options(self, overrides: Mapping[str, Any]) -> dict[str, Any] | None:
        """Every option of :attr:`options` with the class's default and ``overrides`` applied, or ``None`` when
        they are :attr:`legacy_options` (or the method has no options): what a heuristic run's id hashes."""
        if not self.options:
            return None
        signature = inspect.signature(self._policy_class().__init__).parameters
        resolved = {key: signature[key].default for key in self.options} | dict(overrides)
        return None if resolved == dict(self.legacy_options) else resolved

    def _policy_class(self) -> Any:
        if self.policy_class is None:
            raise ValueError(
                f"method {self.key!r} is {self.kind.label}, not a heuristic: it has no policy to build; "
                f"heuristics: {list(keys(HEURISTIC))}"
            )
        return getattr(importlib.import_module("sb3_mprs.baselines"), self.policy_class)


ORACLE_NAME = "Oracle (sees targets; ceiling)"
"""Display name of the ``"oracle"`` method."""

_LEARNED_NAMES = {**PRESET_NAMES, "none": "MAPPO"}  # Table 3 says "MAPPO"; the preset says "no shaping"

REGISTRY: dict[str, Method] = {
    **{
        key: Method(key, LEARNED, _LEARNED_NAMES[key], {"table5": "Baseline (MAPPO)"} if key == "none" else {})
        for key in PRESETS
    },
    "qmix": Method("qmix", BENCHMARL, "QMIX"),
    "masac": Method("masac", BENCHMARL, "MASAC"),
    "scanline": Method(
        "scanline",
        HEURISTIC,
        "Scanline",
        policy_class="ScanlinePolicy",
        options=("pattern", "inset"),
        legacy_options={"pattern": "rows", "inset": None},
    ),
    "greedy": Method("greedy", HEURISTIC, "Greedy belief", policy_class="GreedyBeliefPolicy"),
    "random": Method("random", HEURISTIC, "Random", policy_class="RandomPolicy"),
    "oracle": Method("oracle", HEURISTIC, ORACLE_NAME, policy_class="OraclePolicy"),
}
"""Every method, by key: the shaping presets (Table 4 plus IPPO), BenchMARL's, then the heuristics.

The last heuristic, ``"oracle"`` (:class:`~sb3_mprs.baselines.OraclePolicy`), is privileged: it sees
the true target positions (the episode loop hands it the env), so its row is a ceiling, not a
competitor (see :data:`CEILINGS`)."""

CEILINGS: tuple[str, ...] = ("oracle",)
"""Methods that see what no searcher sees: reports mark their rows as a ceiling no searcher can reach."""


def get(key: Any) -> Method:
    """The method named ``key``; a ``ValueError`` listing the known ones otherwise."""
    method = REGISTRY.get(key) if isinstance(key, str) else None
    if method is None:
        raise ValueError(f"unknown method {key!r}; choose one of {list(REGISTRY)}")
    return method


def keys(*kinds: Kind) -> tuple[str, ...]:
    """Keys of the methods of ``kinds`` (all kinds if none given), in registry order."""
    return tuple(k for k, m in REGISTRY.items() if not kinds or m.kind in kinds)


def display_name(key: str, table: str = "") -> str:
    """The display name of ``key`` in report ``table``; an unknown key is shown as is."""
    method = REGISTRY.get(key)
    return key if method is None else method.display(table)


def load_model(path: str | Path, config: SearchConfig | None = None, world: str = "the given config") -> Any:
    """A saved :class:`~sb3_mprs.MPRSPPO` model (``model.zip``) on the CPU, checked first.

    The file is checked before it is unpickled (:func:`~sb3_mprs.experiments.model_file.check_model`): a
    truncated or foreign zip, a model of another algorithm (a plain SB3 ``PPO``) or policy, or (given
    ``config``) a model of another world, is a
    :class:`~sb3_mprs.experiments.model_file.ModelFileError` that says what it holds and what to do, and so is
    a file that passes the checks but that Stable-Baselines3 cannot load, or whose weights do not fit its policy.

    :param path: the model zip
    :param config: the world it is to fly in (``None``: its spaces are not compared)
    :param world: how the messages name that world (``"scenario 2v3 --env grid_size=6"``)
    :return: the model
    """
    from sb3_mprs.experiments.model_file import ModelFileError, check_model
    from sb3_mprs.mprs_ppo import MPRSPPO
    from sb3_mprs.mprs_ppo.saving import ModelWeightsError

    check_model(path, config, world)
    try:
        return MPRSPPO.load(path, device="cpu")
    except ModelWeightsError as err:
        raise ModelFileError(f"{err} (or retrain it: sb3-mprs train)") from err
    except Exception as err:  # noqa: BLE001 - anything SB3 / torch / pickle raise on a bad file
        raise ModelFileError(
            f"{path} could not be loaded as an MPRSPPO model ({type(err).__name__}: {err}); give a "
            f"model.zip that sb3-mprs train or reproduce wrote"
        ) from err
