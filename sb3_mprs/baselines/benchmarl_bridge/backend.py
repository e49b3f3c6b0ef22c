"""What needs BenchMARL, TorchRL and TensorDict: the task, the evaluation callback, training, a buffer's size.

This module and :mod:`~sb3_mprs.baselines.benchmarl_bridge.reload` (reloading a run) import the
``benchmarl`` extra at their top: importing them without the extra raises an ``ImportError`` that says
how to install it (:data:`~sb3_mprs.baselines.benchmarl_bridge.availability.INSTALL_HINT`).
``import sb3_mprs.baselines.benchmarl_bridge`` imports neither; the package's functions
(:mod:`~sb3_mprs.baselines.benchmarl_bridge.api`) do, once they have checked their arguments.

BenchMARL pickles the task and the callbacks into its ``config.pkl``: :class:`UAVSearchTask` and
:class:`PeriodicEvaluation` are ordinary classes of this module, found at this path when a run is
reloaded.

Configuration
-------------

:func:`train` uses BenchMARL's own YAML defaults (``ExperimentConfig.get_from_yaml()`` and the
algorithm's ``get_from_yaml()``; an MLP ``[256, 256]``, lr 5e-5, ...) except what this bridge must
set: every device ``"cpu"``; BenchMARL's evaluation, rendering and JSON output off (we evaluate
with ours); no logger, or ``["csv"]`` with ``save_dir``; a checkpoint at the end, only with ``save_dir``, holding
the networks and target networks, not the optimisers or the replay buffer
(:func:`~sb3_mprs.baselines.benchmarl_bridge.reload.load` reloads the actor from it), and with
``checkpoint_every`` periodic ones that a later call resumes from, bit for bit
(:mod:`~sb3_mprs.baselines.benchmarl_bridge.resume`); the budget
(:func:`~sb3_mprs.baselines.benchmarl_bridge.budget.frame_budget`); the off-policy replay buffer no
larger than the budget; minibatches no larger than a batch. The buffer matters: a frame holds
observation, state and their successors
(:func:`~sb3_mprs.baselines.benchmarl_bridge.budget.replay_frame_bytes`; the baselines page gives the
sizes), so BenchMARL's default of 10^6 frames does not fit in a common machine's memory; set
``off_policy_memory_size`` for long runs (a buffer that would take more than
:data:`~sb3_mprs.baselines.benchmarl_bridge.budget.REPLAY_MEMORY_SHARE` of the machine's memory when full is
refused before training, :func:`~sb3_mprs.baselines.benchmarl_bridge.budget.check_replay_memory`). Change
anything else through
``experiment_overrides`` / ``algorithm_overrides`` / ``model_overrides``.

``reward_scale`` is not a BenchMARL config field but the task's: :func:`make_task` puts it in the task's
config and every env copy :class:`UAVSearchTask` builds trains on the rewards times it. BenchMARL's logs of
the collected rewards (``collection/...reward...`` in the CSV) are then in scaled units. The policy handed
to ``on_eval`` (:class:`PeriodicEvaluation`) and the one returned are only actors: scored with
:func:`~sb3_mprs.evaluation.evaluate`, as the experiments do, they play a world of their own, unscaled.
"""

from __future__ import annotations

import copy
import tempfile
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sb3_mprs.baselines.benchmarl_bridge import budget as _budget
from sb3_mprs.baselines.benchmarl_bridge.availability import missing_extra_message
from sb3_mprs.baselines.benchmarl_bridge.budget import FrameBudget, frame_budget
from sb3_mprs.baselines.benchmarl_bridge.env import GROUP, LocalObservationEnv, critic_state_size, env_seeds
from sb3_mprs.baselines.benchmarl_bridge.options import (
    ALGORITHM_CONFIGS,
    apply_overrides,
    check_critic_input,
    check_env_backend,
    check_reward_scale,
    resolve_model_overrides,
)
from sb3_mprs.baselines.benchmarl_bridge.policy import BenchMARLPolicy
from sb3_mprs.baselines.benchmarl_bridge.torchrl_env import BatchedTaskSpecs, SearchTorchEnv, build_pettingzoo_env
from sb3_mprs.baselines.benchmarl_bridge.torchrl_env import build_torchrl_env as build_torchrl_env
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.uav_search import UAVSearchEnv

try:
    import benchmarl.algorithms
    from benchmarl.environments.pettingzoo.common import PettingZooClass
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.experiment.callback import Callback
    from benchmarl.models.mlp import MlpConfig
    from tensordict import TensorDict
    from torchrl.envs import EnvBase
    from torchrl.envs.utils import ExplorationType, set_exploration_type
except Exception as err:  # an ImportError, or e.g. a torchvision built for another torch
    raise ImportError(missing_extra_message(f"{type(err).__name__}: {err}")) from err


# --------------------------------------------------------------------------- the env and the task
class UAVSearchTask(BatchedTaskSpecs, PettingZooClass):
    """BenchMARL task for :class:`~sb3_mprs.envs.UAVSearchEnv`, built by :func:`make_task`.

    Its config: ``{"search": SearchConfig, "reward_scale": float, "env_backend": str, "critic_input": str}``.
    Discrete actions, no rendering; episodes are truncated at ``SearchConfig.max_steps`` by the env itself.
    Every env copy trains on the rewards times ``reward_scale``. With ``env_backend="batched"`` one call of the
    env function builds a :class:`~sb3_mprs.baselines.benchmarl_bridge.torchrl_env.SearchTorchEnv` of
    ``num_envs`` copies (which BenchMARL then
    collects from as it is); with ``"pettingzoo"`` each call builds one copy and BenchMARL puts
    ``num_envs`` of them in a ``SerialEnv``. The task reports a global state unless
    ``critic_input="observations"``. A config without a key (the ``config.pkl`` of a run saved before the
    key existed) means what that run had: scale 1, the PettingZoo path, the global state.
    """

    @property
    def reward_scale(self) -> float:
        """The factor on the training rewards of every env copy: ``config["reward_scale"]``, 1 when it is absent."""
        return float(self.config.get("reward_scale", 1.0))

    @property
    def env_backend(self) -> str:
        """How the env copies are built: ``config["env_backend"]``, ``"pettingzoo"`` when it is absent."""
        return str(self.config.get("env_backend", "pettingzoo"))

    @property
    def critic_input(self) -> str:
        """What the centralised parts read: ``config["critic_input"]``, ``"state"`` when it is absent."""
        return str(self.config.get("critic_input", "state"))

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        search: SearchConfig = self.config["search"]
        scale, critic_input = self.reward_scale, self.critic_input
        base = 0 if seed is None else seed
        if self.env_backend == "batched":
            # copy k gets env_seeds(base, num_envs)[k] and plays from that seed's first episode. Not the episodes
            # of the one-copy path at the same seed: there BenchMARL's SerialEnv first builds a throwaway copy
            # (seed index 0), and each PettingZoo wrapper resets once when built, so its training copies play
            # env_seeds(base, n + 1)[1:] from their second episode (kept: the runs made on that path stay as run)
            return lambda: SearchTorchEnv(search, num_envs, base, device, scale, critic_input)
        counter = iter(range(1 << 62))

        def make() -> EnvBase:
            # every copy BenchMARL builds from this function gets its own seed
            k = next(counter)
            return build_pettingzoo_env(search, env_seeds(base, k + 1)[k], device, scale, critic_input)

        return make

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def has_state(self) -> bool:
        return self.critic_input != "observations"

    def has_render(self, env: Any) -> bool:
        return False

    def max_steps(self, env: Any) -> int:
        return self.config["search"].max_steps

    @staticmethod
    def env_name() -> str:
        return "sb3_mprs"


def make_task(
    config: SearchConfig, reward_scale: float = 1.0, env_backend: str = "batched", critic_input: str = "state"
) -> UAVSearchTask:
    """The :class:`UAVSearchTask` of a world, named ``UAV_SEARCH_<n_uavs>V<n_targets>``.

    :param config: the world
    :param reward_scale: factor on the training rewards of every env copy (a finite number > 0)
    :param env_backend: how the env copies are built
        (:data:`~sb3_mprs.baselines.benchmarl_bridge.options.ENV_BACKENDS`)
    :param critic_input: what the centralised parts read
        (:data:`~sb3_mprs.baselines.benchmarl_bridge.options.CRITIC_INPUTS`)
    :return: the task, with those four in its config
    :raises TypeError: ``reward_scale`` is not a real number
    :raises ValueError: ``reward_scale`` is not finite or not above 0, or a choice is not one of its list
    """
    task_config = {
        "search": config,
        "reward_scale": check_reward_scale(reward_scale),
        "env_backend": check_env_backend(env_backend),
        "critic_input": check_critic_input(critic_input),
    }
    return UAVSearchTask(name=f"UAV_SEARCH_{config.n_uavs}V{config.n_targets}", config=task_config)


# --------------------------------------------------------------------------- acting
def act(module: Any, teams: np.ndarray, deterministic: bool = True) -> np.ndarray:
    """Run BenchMARL's policy module on local observations: what ``BenchMARLPolicy.predict`` calls.

    :param module: BenchMARL's policy (reads ``("agents", "observation")``, writes ``("agents", "action")``)
    :param teams: ``(n_teams, n_agents, L)`` float32 local observations
    :param deterministic: greedy actions (QMIX: argmax Q; MASAC/MAPPO: the mode), else exploring ones
    :return: ``(n_teams, n_agents)`` int64 actions
    """
    td = TensorDict(
        {GROUP: TensorDict({"observation": torch.from_numpy(teams)}, batch_size=teams.shape[:2])},
        batch_size=teams.shape[:1],
    )
    mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    with torch.no_grad(), set_exploration_type(mode):
        out = module(td)
    actions = out.get((GROUP, "action"))
    if actions.ndim == 3:  # one-hot actions (categorical_actions=False)
        actions = actions.argmax(-1)
    return actions.to(torch.int64).numpy()


# --------------------------------------------------------------------------- evaluation during training
class PeriodicEvaluation(Callback):
    """A BenchMARL ``Callback`` that hands the policy in training to ``on_eval`` every ``eval_every`` agent-steps.

    The counterpart of :class:`~sb3_mprs.experiments.callbacks.PeriodicEvalCallback` for SB3:
    ``on_eval(policy, agent_steps)`` is called with a ``BenchMARLPolicy`` over BenchMARL's live
    policy (the weights as they are at that moment) once before any training (at the first
    collected batch, before the first update: ``agent_steps == 0``), then after the first training
    iteration at or past each multiple of ``eval_every``, and after the last iteration unless it
    was just evaluated. Agent-steps are BenchMARL's frames times ``n_uavs``.

    Scoring with deterministic actions draws no random number from torch, so the training is
    the same with or without this callback (tested).

    :param on_eval: ``(policy, agent_steps) -> None``; the policy's ``agent_steps`` / ``budget`` are the
        whole run's, the second argument is the count so far
    :param eval_every: agent-steps between evaluations (0: only at the start and the end)
    :param algorithm: the algorithm's name (for the ``BenchMARLPolicy``)
    :param config: the world trained on
    :param budget: the run's :class:`~sb3_mprs.baselines.benchmarl_bridge.budget.FrameBudget`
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
        self.on_eval: Callable[[BenchMARLPolicy, int], None] | None = on_eval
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

    def get_state(self) -> dict[str, Any]:
        """The schedule so far (what a checkpoint keeps)."""
        return {"evaluated": list(self.evaluated), "seconds": self.seconds, "next": self._next}

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Put back a schedule :meth:`get_state` gave."""
        self.evaluated = list(state["evaluated"])
        self.seconds = float(state["seconds"])
        self._next = state["next"]

    def _evaluate(self, agent_steps: int) -> None:
        if self.on_eval is None:  # unpickled from config.pkl (a reloaded experiment): nothing to call
            return
        module = self.experiment.policy
        modes = [(m, m.training) for m in module.modules()]
        module.eval()  # as the returned policy is scored (matters for dropout / batch norm only)
        start = time.perf_counter()
        try:
            self.on_eval(BenchMARLPolicy(module, self.algorithm, self.config, self.budget, act=act), agent_steps)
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


# --------------------------------------------------------------------------- training
def experiment_config(
    config: SearchConfig,
    agent_steps: int,
    on_policy: bool,
    save_dir: Path | None,
    overrides: Mapping[str, Any] | None = None,
    critic_input: str = "state",
) -> tuple[ExperimentConfig, FrameBudget]:
    """BenchMARL's ``ExperimentConfig`` as the bridge runs it (see the module docstring), and the run's budget.

    :param config: the world (its ``n_uavs`` turns agent-steps into frames)
    :param agent_steps: the budget in agent-steps
    :param on_policy: whether the algorithm is on-policy (MAPPO) or off-policy (QMIX, MASAC)
    :param save_dir: where BenchMARL keeps CSV logs and the final checkpoint; ``None``: neither
    :param overrides: ``ExperimentConfig`` fields, set before the budget
    :param critic_input: what the task's state holds (its length sizes a replay frame)
    :return: ``(experiment config, budget)``
    :raises ValueError: an off-policy replay buffer in RAM (``buffer_device="cpu"``, the bridge's default) that
        would not fit in this machine's memory when full
        (:func:`~sb3_mprs.baselines.benchmarl_bridge.budget.check_replay_memory`)
    """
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
    apply_overrides(exp, overrides, "ExperimentConfig")

    n_envs = exp.n_envs_per_worker(on_policy)
    budget = frame_budget(agent_steps, config.n_uavs, exp.collected_frames_per_batch(on_policy), n_envs)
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
        if exp.buffer_device == "cpu":  # a buffer in RAM ("disk" memory-maps a file, a GPU has its own memory)
            frame_bytes = _frame_bytes(config, critic_input)
            _budget.check_replay_memory(exp.off_policy_memory_size, frame_bytes, _budget.physical_memory_bytes())
    return exp, budget


def _frame_bytes(config: SearchConfig, critic_input: str) -> int:
    env = UAVSearchEnv(config)
    local = LocalObservationEnv(env).observation_space(env.possible_agents[0]).shape[0]
    state = critic_state_size(critic_input, env.state_space.shape[0], config.n_uavs, local)
    return _budget.replay_frame_bytes(config.n_uavs, local, state)


def replay_buffer_bytes(
    algorithm: str,
    config: SearchConfig,
    agent_steps: int,
    overrides: Mapping[str, Any] | None = None,
    critic_input: str = "state",
) -> int:
    """Bytes of a run's replay buffer in RAM when full: the body of ``benchmarl_replay_bytes`` (0: on-policy, or
    a buffer not in RAM); a buffer too large alone raises as :func:`experiment_config` does."""
    if getattr(benchmarl.algorithms, ALGORITHM_CONFIGS[algorithm]).on_policy():
        return 0
    exp, _ = experiment_config(config, agent_steps, False, None, overrides, critic_input)
    return int(exp.off_policy_memory_size) * _frame_bytes(config, critic_input) if exp.buffer_device == "cpu" else 0


def train(
    algorithm: str,
    config: SearchConfig,
    agent_steps: int,
    seed: int,
    save_dir: Path | None,
    *,
    experiment_overrides: Mapping[str, Any] | None = None,
    algorithm_overrides: Mapping[str, Any] | None = None,
    model_overrides: Mapping[str, Any] | None = None,
    num_threads: int | None = 1,
    on_eval: Callable[[BenchMARLPolicy, int], None] | None = None,
    eval_every: int = 0,
    callbacks: Sequence[Callback] = (),
    reward_scale: float = 1.0,
    env_backend: str = "batched",
    critic_input: str = "state",
    checkpoint_every: int = 0,
    hooks: Any = None,
    on_resume: Callable[[int, float], None] | None = None,
) -> BenchMARLPolicy:
    """Run BenchMARL's ``Experiment``: the body of ``train_benchmarl``, whose arguments it takes, checked.

    With ``checkpoint_every`` (agent-steps, > 0; needs ``save_dir`` and the batched env) the run checkpoints itself
    and, when ``save_dir`` holds a checkpoint of an earlier attempt, goes on from it
    (:mod:`~sb3_mprs.baselines.benchmarl_bridge.resume`); ``hooks`` (``get_state`` / ``set_state``) is the caller's
    state kept with it, and ``on_resume(frames, earlier_seconds)`` is told of a resume before training goes on.

    :return: the trained ``BenchMARLPolicy`` (a copy of BenchMARL's policy, in eval mode)
    :raises ValueError: an unknown field in an override
    :raises RuntimeError: BenchMARL collected another number of frames than the budget (a version change)
    """
    algorithm_config = getattr(benchmarl.algorithms, ALGORITHM_CONFIGS[algorithm]).get_from_yaml()
    apply_overrides(algorithm_config, algorithm_overrides, type(algorithm_config).__name__)
    model_config = MlpConfig.get_from_yaml()
    apply_overrides(model_config, resolve_model_overrides(model_overrides), "MlpConfig")
    on_policy = algorithm_config.on_policy()
    exp, budget = experiment_config(config, agent_steps, on_policy, save_dir, experiment_overrides, critic_input)

    experiment_callbacks = list(callbacks)
    evaluator = None
    if on_eval is not None:
        evaluator = PeriodicEvaluation(on_eval, eval_every, algorithm, config, budget)
        experiment_callbacks.append(evaluator)

    tmp = None
    if save_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="sb3_mprs_benchmarl_")
        folder = Path(tmp.name)
    else:
        folder = save_dir
        folder.mkdir(parents=True, exist_ok=True)
    exp.save_folder = str(folder)
    resumer = None
    if checkpoint_every:
        from sb3_mprs.baselines.benchmarl_bridge import resume as _resume

        exp.checkpoint_interval = _resume.interval_frames(checkpoint_every, config.n_uavs, budget.frames_per_batch)
        exp.keep_checkpoints_num = None  # the callback deletes the one before each, once that one is whole
        exp.checkpoint_at_end = True
        restore = _resume.on_disk(folder, lambda line: warnings.warn(line, stacklevel=3))
        if restore is not None:
            exp.restore_file, exp.restore_map_location = str(restore), "cpu"
        resumer = _resume.ResumeState(evaluator, hooks, budget.frames)
        experiment_callbacks.append(resumer)

    threads = torch.get_num_threads()
    if num_threads is not None and num_threads != threads:
        torch.set_num_threads(num_threads)
    start = time.perf_counter()
    try:
        experiment_class = Experiment if resumer is None else _resume.ResumableExperiment
        experiment = experiment_class(
            task=make_task(config, reward_scale, env_backend, critic_input),
            algorithm_config=algorithm_config,
            model_config=model_config,
            seed=seed,
            config=exp,
            callbacks=experiment_callbacks,
        )
        earlier = 0.0  # the earlier attempts' seconds up to the checkpoint, their evaluations included
        if resumer is not None and resumer.resumed_from is not None:
            earlier = resumer.earlier_seconds
            if on_resume is not None:
                on_resume(resumer.resumed_from, earlier)
        experiment.run()
        # the evaluator's seconds are the whole run's (kept with a checkpoint), as the earlier attempts' time is
        elapsed = earlier + time.perf_counter() - start - (evaluator.seconds if evaluator is not None else 0.0)
        if experiment.total_frames != budget.frames:
            raise RuntimeError(
                f"BenchMARL collected {experiment.total_frames} frames, expected {budget.frames} ({budget}); "
                f"the agent-step accounting no longer matches this BenchMARL version"
            )
        module = copy.deepcopy(experiment.policy).eval()
        exp_folder = None if tmp is not None else Path(experiment.folder_name)
        if resumer is not None:  # the checkpoints with the buffer go; the end's (no buffer) stays, to reload from
            for path in Path(experiment.folder_name).glob("checkpoints/checkpoint_*.pt"):
                if path.stem != f"checkpoint_{budget.frames}":
                    path.unlink()
    finally:
        if torch.get_num_threads() != threads:
            torch.set_num_threads(threads)
        if tmp is not None:
            tmp.cleanup()
    return BenchMARLPolicy(module, algorithm, config, budget, train_seconds=elapsed, save_dir=exp_folder, act=act)
