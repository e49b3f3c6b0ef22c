r"""QMIX, discrete MASAC and MAPPO from BenchMARL, trained on our search world and scored with our ``evaluate``.

An optional extra: ``pip install sb3_mprs[benchmarl]`` (see :data:`INSTALL_HINT` for the CPU recipe).
Nothing here is hand-written RL: BenchMARL's algorithms, models and training loop run unchanged on
:class:`~sb3_mprs.envs.UAVSearchEnv`; this module only adapts the env and the budget and hands the
trained actor back with SB3's ``predict``, so :func:`sb3_mprs.evaluation.evaluate` scores it like
any other policy::

    from sb3_mprs.baselines.benchmarl_bridge import train_benchmarl
    from sb3_mprs.evaluation import evaluate

    policy = train_benchmarl("qmix", "2v3", agent_steps=20_000, seed=0)
    print(evaluate(policy, "2v3", n_episodes=20).row("detection_rate"))

How the env reaches BenchMARL
-----------------------------

- :class:`LocalObservationEnv` exposes each UAV's ``obs["local"]`` as its observation (a ``Box``; the
  actor never sees the global state) and keeps ``state()`` / ``state_space``, so the global state
  feeds QMIX's mixer and the MASAC / MAPPO critics (BenchMARL uses the state whenever the task has one).
- TorchRL's ``PettingZooWrapper(categorical_actions=True, return_state=True,
  group_map=MarlGroupMapType.ALL_IN_ONE_GROUP)`` turns it into one group ``"agents"`` with a leading
  agent dimension; every UAV stays present until the episode ends, so no mask is needed.
- The task (:func:`task_for`) is a ``PettingZooClass`` subclass with discrete actions and a state;
  its episodes are truncated at ``SearchConfig.max_steps`` by the env itself.
- Rewards are the env's per-UAV base rewards (no shaping). QMIX trains on one team reward, which
  BenchMARL forms as the *mean* over agents (``QmixConfig.process_batch``): the global return / n_uavs.

Budget: agent-steps versus frames
---------------------------------

SB3 (and our MAPPO) count *agent-steps*: one step of one UAV. BenchMARL counts *frames*: with all
agents in one group a frame is one step of one environment, carrying every agent
(``Experiment`` adds ``batch.numel()`` with the batch shaped ``(n_envs, time)``). So
``frames = ceil(agent_steps / n_uavs)``; :func:`frame_budget` then splits them into
``n_iters`` collection batches of at most BenchMARL's ``*_collected_frames_per_batch``, each a
multiple of ``n_envs_per_worker``, rounding *up*: the run collects at least the requested
agent-steps and fewer than ``(n_iters * n_envs + 1) * n_uavs`` more (SB3 overshoots to a full
rollout the same way). The count actually collected is :attr:`BenchMARLPolicy.agent_steps`.

Configuration
-------------

BenchMARL's own YAML defaults (``ExperimentConfig.get_from_yaml()`` and the algorithm's
``get_from_yaml()``; an MLP ``[256, 256]``, lr 5e-5, ...) except what this bridge must set: every
device ``"cpu"``; BenchMARL's evaluation, rendering and JSON output off (we evaluate with ours); no
logger, or ``["csv"]`` with ``save_dir``; checkpointing only at the end and only with ``save_dir``,
holding the networks and target networks, not the optimisers or the replay buffer (resuming from it
restarts Adam; :func:`load_benchmarl` reloads the actor);
the budget as above; the off-policy replay buffer no larger than the budget; minibatches no larger
than a batch. The buffer matters: a frame holds observation, state and their successors, about
9.7 / 19.5 / 29.5 KB for 2v3 / 4v6 / 6v9, so BenchMARL's default of 10^6 frames would be 10-30 GB,
and even a 2M agent-step 4v6 run (500k frames) fills ~10 GB; set ``off_policy_memory_size`` for
long runs.
Change anything else through ``experiment_overrides`` / ``algorithm_overrides`` / ``model_overrides``.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import io
import math
import random
import shutil
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from sb3_mprs.envs.config import SearchConfig, make_config
from sb3_mprs.envs.uav_search import UAVSearchEnv

BENCHMARL_ALGORITHMS = ("qmix", "masac", "mappo")
"""Algorithms :func:`train_benchmarl` runs (BenchMARL's ``QmixConfig``, ``MasacConfig``, ``MappoConfig``)."""

INSTALL_HINT = (
    "pip install sb3_mprs[benchmarl]; on a CPU-only machine, in this order: pip install torch==2.13.0 (the CPU "
    "build, so that the resolver does not pull the CUDA one), pip install sb3_mprs, pip install benchmarl==1.5.2 "
    "torchrl==0.11.1 tensordict==0.11.0 torchvision==0.28.0, then pip uninstall -y torchvision av (BenchMARL "
    "needs them only for video logging, which this bridge turns off; PyPI's torchvision fails to import beside "
    "the CPU torch)"
)
"""How to install the extra (printed by the ``ImportError``)."""

GROUP = "agents"
"""The one agent group of :data:`MarlGroupMapType.ALL_IN_ONE_GROUP`."""

_ALGORITHM_CONFIGS = {"qmix": "QmixConfig", "masac": "MasacConfig", "mappo": "MappoConfig"}
# ExperimentConfig fields the bridge owns: the budget comes from agent_steps only
_BUDGET_FIELDS = ("max_n_frames", "max_n_iters")


# --------------------------------------------------------------------------- availability
@functools.lru_cache(maxsize=1)
def _import_error() -> str | None:
    """``None`` if BenchMARL, TorchRL and TensorDict import, else the reason."""
    try:
        import benchmarl.experiment  # noqa: F401
        import tensordict  # noqa: F401
        import torchrl.envs.libs.pettingzoo  # noqa: F401
    except Exception as err:  # an ImportError, or e.g. a torchvision built for another torch
        return f"{type(err).__name__}: {err}"
    return None


def benchmarl_available() -> bool:
    """Whether the ``benchmarl`` extra (BenchMARL, TorchRL, TensorDict) is installed and imports."""
    return _import_error() is None


def _require_benchmarl() -> None:
    reason = _import_error()
    if reason is not None:
        raise ImportError(
            f"the BenchMARL baselines need the optional extra ({reason}); install it with: {INSTALL_HINT}"
        )


# --------------------------------------------------------------------------- the env
class LocalObservationEnv(ParallelEnv):
    """A view of :class:`~sb3_mprs.envs.UAVSearchEnv` whose observations are the ``"local"`` entries only.

    TorchRL would turn the ``Dict`` observation into a nested spec that BenchMARL's MLP concatenates,
    which would hand the global state to the actors; here the actor sees ``obs["local"]`` and the
    global state is reached through :meth:`state` / :attr:`state_space` (for QMIX's mixer and the
    centralised critics). Everything else (agents, actions, rewards, infos) passes through.

    :param env: the search world
    """

    metadata = UAVSearchEnv.metadata

    def __init__(self, env: UAVSearchEnv) -> None:
        self.env = env
        self.possible_agents = list(env.possible_agents)
        self.state_space = env.state_space
        local = cast(gymnasium.spaces.Box, env.observation_space(self.possible_agents[0])["local"])
        self._observation_space = local
        self.render_mode = None

    @property
    def agents(self) -> list[str]:  # type: ignore[override]
        return self.env.agents

    @property
    def config(self) -> SearchConfig:
        """The wrapped world's configuration."""
        return self.env.config

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._observation_space

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return self.env.action_space(agent)

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        obs, infos = self.env.reset(seed=seed, options=options)
        return {a: o["local"] for a, o in obs.items()}, infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        obs, rewards, terms, truncs, infos = self.env.step({a: int(np.asarray(u).item()) for a, u in actions.items()})
        return {a: o["local"] for a, o in obs.items()}, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        return self.env.state()

    def close(self) -> None:
        self.env.close()


def env_seeds(seed: int, n: int) -> list[int]:
    """Distinct, reproducible seeds for the ``n`` environment copies BenchMARL creates from one seed.

    BenchMARL builds every copy of a non-vectorised env with the same seed; identical seeds would
    give every copy the same target starts, so copy ``k`` gets ``SeedSequence([seed, k])``'s draw.
    """
    return [int(np.random.SeedSequence([seed, k]).generate_state(1)[0]) for k in range(n)]


def make_torchrl_env(config: SearchConfig, seed: int | None = None, device: str = "cpu") -> Any:
    """The search world as a TorchRL env: ``PettingZooWrapper`` over :class:`LocalObservationEnv`.

    :param config: the world
    :param seed: seed of the first reset (later resets continue the env's generator)
    :param device: TorchRL device
    :return: a ``torchrl.envs.PettingZooWrapper`` with one group ``"agents"`` and a ``"state"`` entry
    """
    _require_benchmarl()
    from torchrl.envs import PettingZooWrapper
    from torchrl.envs.utils import MarlGroupMapType

    return PettingZooWrapper(
        env=LocalObservationEnv(UAVSearchEnv(config)),
        categorical_actions=True,
        return_state=True,
        group_map=MarlGroupMapType.ALL_IN_ONE_GROUP,
        seed=seed,
        device=device,
    )


def _build_task_class() -> type:
    from benchmarl.environments.pettingzoo.common import PettingZooClass

    class UAVSearchTask(PettingZooClass):
        """BenchMARL task for :class:`~sb3_mprs.envs.UAVSearchEnv`; ``config = {"search": SearchConfig}``."""

        def get_env_fun(
            self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
        ) -> Callable[[], Any]:
            search: SearchConfig = self.config["search"]
            base = 0 if seed is None else seed
            counter = iter(range(1 << 62))

            def make() -> Any:
                # every copy BenchMARL builds from this function gets its own seed
                k = next(counter)
                return make_torchrl_env(search, seed=env_seeds(base, k + 1)[k], device=device)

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
            return self.config["search"].max_steps

        @staticmethod
        def env_name() -> str:
            return "sb3_mprs"

    UAVSearchTask.__module__ = __name__
    UAVSearchTask.__qualname__ = "UAVSearchTask"
    return UAVSearchTask


def _build_evaluation_callback_class() -> type:
    from benchmarl.experiment.callback import Callback

    class PeriodicEvaluation(Callback):
        """A BenchMARL ``Callback`` that hands the policy in training to ``on_eval`` every ``eval_every`` agent-steps.

        The counterpart of :class:`~sb3_mprs.experiments.callbacks.PeriodicEvalCallback` for SB3:
        ``on_eval(policy, agent_steps)`` is called with a :class:`BenchMARLPolicy` over BenchMARL's live
        policy (the weights as they are at that moment) once before any training (at the first
        collected batch, before the first update: ``agent_steps == 0``), then after the first training
        iteration at or past each multiple of ``eval_every``, and after the last iteration unless it
        was just evaluated. Agent-steps are BenchMARL's frames times ``n_uavs``.

        Scoring with deterministic actions draws no random number from torch, so the training is
        the same with or without this callback (tested).

        :param on_eval: ``(policy, agent_steps) -> None``; the policy's ``agent_steps`` / ``budget`` are the
            whole run's, the second argument is the count so far
        :param eval_every: agent-steps between evaluations (0: only at the start and the end)
        :param algorithm: the algorithm's name (for the :class:`BenchMARLPolicy`)
        :param config: the world trained on
        :param budget: the run's :class:`FrameBudget`
        """

        def __init__(
            self,
            on_eval: Callable[[BenchMARLPolicy, int], None],
            eval_every: int,
            algorithm: str,
            config: SearchConfig,
            budget: FrameBudget,
        ) -> None:
            super().__init__()
            self.on_eval = on_eval
            self.eval_every = int(eval_every)
            self.algorithm = algorithm
            self.config = config
            self.budget = budget
            self.evaluated: list[int] = []
            """Agent-steps at which ``on_eval`` was called, in order."""
            self.seconds = 0.0
            """Wall time spent in ``on_eval`` (left out of the run's ``train_seconds``)."""
            self._next: int | None = None  # next threshold, set at the first evaluation; None: only the end

        def __getstate__(self) -> dict[str, Any]:
            # BenchMARL pickles its callbacks into config.pkl: not the experiment, not the caller's function
            state = self.__dict__.copy()
            state["experiment"] = None
            state["on_eval"] = None
            return state

        def _evaluate(self, agent_steps: int) -> None:
            if self.on_eval is None:  # unpickled from config.pkl (a reloaded experiment): nothing to call
                return
            module = self.experiment.policy
            modes = [(m, m.training) for m in module.modules()]
            module.eval()  # as the returned policy is scored (matters for dropout / batch norm only)
            start = time.perf_counter()
            try:
                self.on_eval(BenchMARLPolicy(module, self.algorithm, self.config, self.budget), agent_steps)
            finally:
                for m, training in modes:
                    m.training = training
                self.seconds += time.perf_counter() - start
            self.evaluated.append(agent_steps)

        def on_batch_collected(self, batch: Any) -> None:
            if not self.evaluated and self.experiment.n_iters_performed == 0:
                self._evaluate(0)
                self._next = self.eval_every if self.eval_every > 0 else None

        def on_train_end(self, training_td: Any, group: str) -> None:
            agent_steps = int(self.experiment.total_frames) * self.config.n_uavs
            if self._next is not None and agent_steps >= self._next:
                self._evaluate(agent_steps)
                while self._next <= agent_steps:  # eval_every > 0 whenever _next is set
                    self._next += self.eval_every
            elif self.experiment.total_frames >= self.budget.frames and self.evaluated[-1:] != [agent_steps]:
                self._evaluate(agent_steps)

    PeriodicEvaluation.__module__ = __name__
    PeriodicEvaluation.__qualname__ = "PeriodicEvaluation"
    return PeriodicEvaluation


_LAZY_CLASSES = {"UAVSearchTask": _build_task_class, "PeriodicEvaluation": _build_evaluation_callback_class}


def __getattr__(name: str) -> Any:
    # BenchMARL pickles the task and the callbacks: the classes must be reachable as
    # sb3_mprs.baselines.benchmarl_bridge.<name>, without importing BenchMARL when this module is imported
    if name in _LAZY_CLASSES:
        if name in globals():  # built already (explicit calls skip Python's own lookup): one class, always
            return globals()[name]
        _require_benchmarl()
        cls = _LAZY_CLASSES[name]()
        globals()[name] = cls
        return cls
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def task_for(scenario_or_config: str | SearchConfig = "4v6", **overrides: Any) -> Any:
    """The BenchMARL task (a ``PettingZooClass``) for a scenario or configuration.

    :param scenario_or_config: a scenario name or a :class:`SearchConfig`
    :param overrides: :class:`SearchConfig` fields to override
    :return: an ``UAVSearchTask`` named ``UAV_SEARCH_<n_uavs>V<n_targets>``
    """
    config = make_config(scenario_or_config, **overrides)
    cls = __getattr__("UAVSearchTask")
    return cls(name=f"UAV_SEARCH_{config.n_uavs}V{config.n_targets}", config={"search": config})


# --------------------------------------------------------------------------- the budget
@dataclasses.dataclass(frozen=True)
class FrameBudget:
    """An SB3 budget in agent-steps translated to BenchMARL's frames (one frame = one step of one env).

    :param requested_agent_steps: the budget asked for
    :param n_agents: UAVs per env (agents in BenchMARL's one group)
    :param frames_per_batch: frames collected per iteration (a multiple of ``n_envs``)
    :param n_iters: collection / training iterations
    :param n_envs: env copies collected in series
    """

    requested_agent_steps: int
    n_agents: int
    frames_per_batch: int
    n_iters: int
    n_envs: int

    @property
    def frames(self) -> int:
        """Frames BenchMARL collects: ``n_iters * frames_per_batch`` (its ``max_n_frames``)."""
        return self.n_iters * self.frames_per_batch

    @property
    def agent_steps(self) -> int:
        """Agent-steps collected: ``frames * n_agents`` (>= the requested budget)."""
        return self.frames * self.n_agents


def frame_budget(agent_steps: int, n_agents: int, max_frames_per_batch: int = 6000, n_envs: int = 10) -> FrameBudget:
    """Translate an agent-step budget into BenchMARL's frames and iterations.

    ``frames = ceil(agent_steps / n_agents)``, split into ``n_iters = ceil(frames / max_frames_per_batch)``
    equal batches, each rounded up to a multiple of ``n_envs``.

    :param agent_steps: budget in SB3's unit, one step of one UAV (>= 1)
    :param n_agents: UAVs per env (>= 1)
    :param max_frames_per_batch: BenchMARL's ``*_collected_frames_per_batch``: the largest batch
    :param n_envs: BenchMARL's ``*_n_envs_per_worker``
    :return: the :class:`FrameBudget`
    """
    for name, value in (
        ("agent_steps", agent_steps),
        ("n_agents", n_agents),
        ("max_frames_per_batch", max_frames_per_batch),
        ("n_envs", n_envs),
    ):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be an int >= 1, got {value!r}")
    if max_frames_per_batch < n_envs:
        raise ValueError(
            f"max_frames_per_batch ({max_frames_per_batch}) must be >= n_envs ({n_envs}): every batch holds at "
            f"least one step of each env copy"
        )
    frames = -(-agent_steps // n_agents)
    n_iters = -(-frames // max_frames_per_batch)
    per_batch = -(-frames // n_iters)
    per_batch = n_envs * -(-per_batch // n_envs)
    return FrameBudget(
        requested_agent_steps=int(agent_steps),
        n_agents=int(n_agents),
        frames_per_batch=int(per_batch),
        n_iters=int(n_iters),
        n_envs=int(n_envs),
    )


# --------------------------------------------------------------------------- the policy
class BenchMARLPolicy:
    """A trained BenchMARL actor with SB3's ``predict``: every UAV acts on its own local observation.

    :param module: BenchMARL's policy (a TensorDict module reading ``("agents", "observation")`` and
        writing ``("agents", "action")``)
    :param algorithm: ``"qmix"``, ``"masac"`` or ``"mappo"``
    :param config: the world it was trained on
    :param budget: the training budget
    :param train_seconds: wall time of the training run (without the ``on_eval`` evaluations)
    :param save_dir: BenchMARL's experiment folder (CSV logs, final checkpoint), if one was kept
    """

    def __init__(
        self,
        module: Any,
        algorithm: str,
        config: SearchConfig,
        budget: FrameBudget,
        train_seconds: float = math.nan,
        save_dir: Path | None = None,
    ) -> None:
        self.module = module
        self.algorithm = algorithm
        self.config = config
        self.budget = budget
        self.train_seconds = train_seconds
        self.save_dir = save_dir
        self.n_agents = config.n_uavs

    @property
    def agent_steps(self) -> int:
        """Agent-steps collected in training (see :class:`FrameBudget`)."""
        return self.budget.agent_steps

    def predict(
        self,
        obs: Mapping[str, np.ndarray] | np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Actions for a batch of UAVs, in agent order.

        :param obs: ``{"local": (N, L)}`` (the ``"state"`` entry, if any, is ignored) or the ``(N, L)``
            array; ``N`` a multiple of ``n_uavs`` (one or more teams, each in agent order)
        :param state: unused (no recurrent state)
        :param episode_start: unused
        :param deterministic: greedy actions (QMIX: argmax Q; MASAC/MAPPO: the mode); else QMIX acts
            epsilon-greedy with its final epsilon and MASAC/MAPPO sample
        :return: ``(actions (N,) int64, None)``
        """
        import torch
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        local = obs["local"] if isinstance(obs, Mapping) else obs
        local = np.asarray(local, dtype=np.float32)
        if local.ndim == 1:
            local = local[None]
        if local.ndim != 2 or local.shape[0] % self.n_agents:
            raise ValueError(
                f"obs must be (N, L) local observations with N a multiple of n_uavs={self.n_agents}, got shape "
                f"{local.shape}"
            )
        teams = local.reshape(-1, self.n_agents, local.shape[-1])
        td = TensorDict(
            {GROUP: TensorDict({"observation": torch.from_numpy(teams)}, batch_size=teams.shape[:2])},
            batch_size=teams.shape[:1],
        )
        mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
        with torch.no_grad(), set_exploration_type(mode):
            out = self.module(td)
        actions = out.get((GROUP, "action"))
        if actions.ndim == 3:  # one-hot actions (categorical_actions=False)
            actions = actions.argmax(-1)
        return actions.reshape(-1).to(torch.int64).numpy(), None

    def __call__(self, local_obs: np.ndarray) -> np.ndarray:
        """``local_obs (N, L) -> greedy actions (N,)``: the callable form that ``evaluate`` also takes."""
        return self.predict(local_obs)[0]

    def __repr__(self) -> str:
        return (
            f"BenchMARLPolicy(algorithm={self.algorithm!r}, n_uavs={self.n_agents}, "
            f"agent_steps={self.agent_steps}, train_seconds={self.train_seconds:.1f})"
        )


# --------------------------------------------------------------------------- training
def check_experiment_overrides(overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    """Validate ``experiment_overrides`` of :func:`train_benchmarl` before any training starts.

    The budget fields (``max_n_frames``, ``max_n_iters``) are always refused: the budget is
    ``agent_steps``. Unknown keys are refused when BenchMARL is installed (without it there is
    nothing to check them against, and the runs that would use them cannot start anyway).

    :param overrides: ``ExperimentConfig`` field -> value
    :return: the overrides as a dict
    """
    out = dict(overrides or {})
    budget_keys = sorted(set(out) & set(_BUDGET_FIELDS))
    if budget_keys:
        raise ValueError(f"experiment_overrides may not set {budget_keys}: the budget is set by agent_steps")
    if out and benchmarl_available():
        from benchmarl.experiment import ExperimentConfig

        allowed = sorted(f.name for f in dataclasses.fields(ExperimentConfig))
        unknown = sorted(set(out) - set(allowed))
        if unknown:
            raise ValueError(f"unknown ExperimentConfig field(s) {unknown}; allowed: {allowed}")
    return out


def _apply(target: Any, overrides: Mapping[str, Any] | None, what: str) -> None:
    if not overrides:
        return
    allowed = sorted(f.name for f in dataclasses.fields(target))
    unknown = sorted(set(overrides) - set(allowed))
    if unknown:
        raise ValueError(f"unknown {what} field(s) {unknown}; allowed: {allowed}")
    for key, value in overrides.items():
        setattr(target, key, value)


def train_benchmarl(
    algorithm: str,
    scenario_or_config: str | SearchConfig = "4v6",
    agent_steps: int = 100_000,
    seed: int = 0,
    save_dir: str | Path | None = None,
    *,
    experiment_overrides: Mapping[str, Any] | None = None,
    algorithm_overrides: Mapping[str, Any] | None = None,
    model_overrides: Mapping[str, Any] | None = None,
    num_threads: int | None = 1,
    on_eval: Callable[[BenchMARLPolicy, int], None] | None = None,
    eval_every: int = 0,
    callbacks: Sequence[Any] = (),
    **overrides: Any,
) -> BenchMARLPolicy:
    """Train one of BenchMARL's algorithms on the search world and return its actor.

    Runs BenchMARL's ``Experiment`` on :func:`task_for` ``(scenario_or_config, **overrides)``, on CPU.
    BenchMARL seeds torch, numpy and ``random`` globally (``seed_everything``).

    .. note:: Call ``torch.set_num_threads(1)`` once at the start of the program, as the tests and
        ``benchmarks/benchmarl_smoke.py`` do. The networks are tiny, so one thread is fastest, and
        switching the count back and forth within a process (1 for training, then 2 again) was seen
        to slow the small ops after it 10-100x on a 2-core machine under load (OpenMP thread pool).

    :param algorithm: one of :data:`BENCHMARL_ALGORITHMS`
    :param scenario_or_config: a scenario name or a :class:`SearchConfig`
    :param agent_steps: budget in agent-steps (one step of one UAV, SB3's unit); see :func:`frame_budget`
    :param seed: BenchMARL's experiment seed (>= 0); env copy ``k`` is seeded from ``(seed, k)``
    :param save_dir: folder for BenchMARL's experiment (CSV logs and a final checkpoint); ``None``:
        a temporary folder, deleted after training, no logs
    :param experiment_overrides: ``ExperimentConfig`` fields (e.g. ``lr``, ``gamma``,
        ``off_policy_n_optimizer_steps``, ``on_policy_collected_frames_per_batch``); not the budget
        fields ``max_n_frames`` / ``max_n_iters``
    :param algorithm_overrides: fields of the algorithm's config (``QmixConfig``, ``MasacConfig``, ``MappoConfig``)
    :param model_overrides: ``MlpConfig`` fields (e.g. ``num_cells=[64, 64]``), for actor and critic
    :param num_threads: ``torch.set_num_threads`` for the run, the previous count restored after
        (nothing is changed when it already matches); ``None``: leave torch's setting alone
    :param on_eval: called as ``on_eval(policy, agent_steps)`` during training, with the policy as it is
        then (see :class:`PeriodicEvaluation`): the learning curve of a BenchMARL run
    :param eval_every: agent-steps between ``on_eval`` calls (0: at the start and the end only)
    :param callbacks: more BenchMARL ``Callback`` objects for the ``Experiment``
    :param overrides: :class:`SearchConfig` fields to override
    :return: the trained :class:`BenchMARLPolicy`
    """
    if algorithm not in BENCHMARL_ALGORITHMS:
        raise ValueError(f"algorithm must be one of {BENCHMARL_ALGORITHMS}, got {algorithm!r}")
    if isinstance(agent_steps, bool) or not isinstance(agent_steps, (int, np.integer)) or agent_steps < 1:
        raise ValueError(f"agent_steps must be an int >= 1, got {agent_steps!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    if num_threads is not None and (
        isinstance(num_threads, bool) or not isinstance(num_threads, (int, np.integer)) or num_threads < 1
    ):
        raise ValueError(f"num_threads must be None or an int >= 1, got {num_threads!r}")
    if isinstance(eval_every, bool) or not isinstance(eval_every, (int, np.integer)) or eval_every < 0:
        raise ValueError(f"eval_every must be an int >= 0, got {eval_every!r}")
    if on_eval is not None and not callable(on_eval):
        raise TypeError(f"on_eval must be callable (policy, agent_steps) -> None, got {type(on_eval).__name__}")
    check_experiment_overrides(experiment_overrides)
    config = make_config(scenario_or_config, **overrides)
    _require_benchmarl()

    import benchmarl.algorithms
    import torch
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    algorithm_config = getattr(benchmarl.algorithms, _ALGORITHM_CONFIGS[algorithm]).get_from_yaml()
    _apply(algorithm_config, algorithm_overrides, type(algorithm_config).__name__)
    model_config = MlpConfig.get_from_yaml()
    _apply(model_config, model_overrides, "MlpConfig")

    exp = ExperimentConfig.get_from_yaml()
    exp.sampling_device = exp.train_device = exp.buffer_device = "cpu"
    exp.evaluation = False
    exp.render = False
    exp.create_json = False
    exp.loggers = ["csv"] if save_dir is not None else []
    exp.checkpoint_interval = 0
    exp.checkpoint_at_end = save_dir is not None
    exp.exclude_buffer_from_checkpoint = True  # the replay buffer would make the checkpoint GBs (see above)
    exp.restore_file = None
    _apply(exp, experiment_overrides, "ExperimentConfig")

    on_policy = algorithm_config.on_policy()
    n_envs = exp.n_envs_per_worker(on_policy)
    budget = frame_budget(int(agent_steps), config.n_uavs, exp.collected_frames_per_batch(on_policy), n_envs)
    exp.max_n_iters = None
    exp.max_n_frames = budget.frames
    if on_policy:
        exp.on_policy_collected_frames_per_batch = budget.frames_per_batch
        exp.on_policy_minibatch_size = min(exp.on_policy_minibatch_size, budget.frames_per_batch)
    else:
        exp.off_policy_collected_frames_per_batch = budget.frames_per_batch
        exp.off_policy_train_batch_size = min(exp.off_policy_train_batch_size, budget.frames_per_batch)
        exp.off_policy_memory_size = min(exp.off_policy_memory_size, budget.frames)
        exp.off_policy_init_random_frames = min(exp.off_policy_init_random_frames, budget.frames)

    experiment_callbacks = list(callbacks)
    evaluator = None
    if on_eval is not None:
        evaluator = __getattr__("PeriodicEvaluation")(on_eval, int(eval_every), algorithm, config, budget)
        experiment_callbacks.append(evaluator)

    tmp = None
    if save_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="sb3_mprs_benchmarl_")
        folder = Path(tmp.name)
    else:
        folder = Path(save_dir)
        folder.mkdir(parents=True, exist_ok=True)
    exp.save_folder = str(folder)

    threads = torch.get_num_threads()
    if num_threads is not None and num_threads != threads:
        torch.set_num_threads(num_threads)
    start = time.perf_counter()
    try:
        experiment = Experiment(
            task=task_for(config),
            algorithm_config=algorithm_config,
            model_config=model_config,
            seed=int(seed),
            config=exp,
            callbacks=experiment_callbacks,
        )
        experiment.run()
        elapsed = time.perf_counter() - start - (evaluator.seconds if evaluator is not None else 0.0)
        if experiment.total_frames != budget.frames:
            raise RuntimeError(
                f"BenchMARL collected {experiment.total_frames} frames, expected {budget.frames} ({budget}); "
                f"the agent-step accounting no longer matches this BenchMARL version"
            )
        module = copy.deepcopy(experiment.policy).eval()
        exp_folder = None if tmp is not None else Path(experiment.folder_name)
    finally:
        if torch.get_num_threads() != threads:
            torch.set_num_threads(threads)
        if tmp is not None:
            tmp.cleanup()
    return BenchMARLPolicy(module, algorithm, config, budget, train_seconds=elapsed, save_dir=exp_folder)


def load_benchmarl(save_dir: str | Path) -> BenchMARLPolicy:
    """Reload the trained actor of a :func:`train_benchmarl` run from its experiment folder.

    Uses BenchMARL's own ``Experiment.reload_from_file`` on the last checkpoint (which holds the
    networks, not the replay buffer), with every device on CPU.

    :param save_dir: the experiment folder (:attr:`BenchMARLPolicy.save_dir`; it holds ``config.pkl`` and
        ``checkpoints/checkpoint_<frames>.pt``), or the ``save_dir`` given to :func:`train_benchmarl`
        if it holds exactly one experiment folder
    :return: the :class:`BenchMARLPolicy`, in eval mode
    """
    _require_benchmarl()
    from benchmarl.experiment import Experiment

    folder = Path(save_dir)
    if not (folder / "config.pkl").is_file():
        inner = sorted(p.parent for p in folder.glob("*/config.pkl"))
        if len(inner) != 1:
            raise FileNotFoundError(
                f"{folder} is not a BenchMARL experiment folder (no config.pkl) and holds {len(inner)} of them, "
                f"expected exactly one"
            )
        folder = inner[0]
    checkpoints = sorted(folder.glob("checkpoints/checkpoint_*.pt"), key=lambda p: int(p.stem.split("_")[-1]))
    if not checkpoints:
        raise FileNotFoundError(f"no checkpoints/checkpoint_*.pt under {folder}: the run saved no checkpoint")
    import torch

    # BenchMARL rewrites config.pkl and opens its loggers in the experiment folder it reloads: do that
    # in a copy, so reloading leaves the run's files as they are (and works from a moved folder); the
    # checkpoint is linked, not copied. It also seeds torch, numpy and random globally, and builds
    # env copies and a collector: the caller's random state is restored and the experiment closed.
    patch = {"sampling_device": "cpu", "train_device": "cpu", "buffer_device": "cpu", "restore_map_location": "cpu",
             "parallel_collection": False, "loggers": [], "create_json": False}
    # the legacy global generator is what BenchMARL's seed_everything reseeds
    numpy_state, python_state = np.random.get_state(), random.getstate()  # noqa: NPY002
    with tempfile.TemporaryDirectory(prefix="sb3_mprs_benchmarl_reload_") as tmp, torch.random.fork_rng():
        copy_dir = Path(tmp) / folder.name
        (copy_dir / "checkpoints").mkdir(parents=True)
        shutil.copy2(folder / "config.pkl", copy_dir / "config.pkl")
        restore = copy_dir / "checkpoints" / checkpoints[-1].name
        restore.symlink_to(checkpoints[-1].resolve())
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # its "Reloaded experiment ..." line
                experiment = Experiment.reload_from_file(str(restore), experiment_patch={**patch, "save_folder": tmp})
            try:
                module = copy.deepcopy(experiment.policy).eval()
                total_frames = int(experiment.total_frames)
                on_policy = experiment.on_policy
                per_batch = int(experiment.config.collected_frames_per_batch(on_policy))
                n_envs = int(experiment.config.n_envs_per_worker(on_policy))
                config: SearchConfig = experiment.task.config["search"]
                algorithm_config = type(experiment.algorithm_config).__name__
            finally:
                experiment.close()
        finally:
            np.random.set_state(numpy_state)  # noqa: NPY002
            random.setstate(python_state)
    algorithms = {v: k for k, v in _ALGORITHM_CONFIGS.items()}
    if algorithm_config not in algorithms:
        raise ValueError(
            f"{folder} holds a BenchMARL {algorithm_config} run; load_benchmarl reloads {sorted(algorithms)} only"
        )
    budget = FrameBudget(  # the requested count is not stored: the collected one stands in for it
        requested_agent_steps=total_frames * config.n_uavs,
        n_agents=config.n_uavs,
        frames_per_batch=per_batch,
        n_iters=total_frames // per_batch,
        n_envs=n_envs,
    )
    return BenchMARLPolicy(module, algorithms[algorithm_config], config, budget, save_dir=folder)
