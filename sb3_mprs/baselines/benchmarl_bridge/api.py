"""The bridge's entry points: arguments checked here, before anything imports BenchMARL; the work in the backend.

Each function checks its arguments, then :func:`~sb3_mprs.baselines.benchmarl_bridge.availability.require_benchmarl`
(an ``ImportError`` naming the extra if it is missing), then imports
:mod:`~sb3_mprs.baselines.benchmarl_bridge.backend` and calls it. So a wrong argument is reported
the same way with or without the extra, and importing this module imports no BenchMARL.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sb3_mprs._validation import check_choice, check_int
from sb3_mprs.baselines.benchmarl_bridge.availability import require_benchmarl
from sb3_mprs.baselines.benchmarl_bridge.options import (
    BENCHMARL_ALGORITHMS,
    check_algorithm_overrides,
    check_critic_input,
    check_env_backend,
    check_experiment_overrides,
    check_model_overrides,
    check_reward_scale,
)
from sb3_mprs.baselines.benchmarl_bridge.policy import BenchMARLPolicy
from sb3_mprs.envs.config import SearchConfig, make_config

if TYPE_CHECKING:
    from sb3_mprs.baselines.benchmarl_bridge.backend import UAVSearchTask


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
    reward_scale: float = 1.0,
    env_backend: str = "batched",
    critic_input: str = "state",
    checkpoint_every: int = 0,
    resume_hooks: Any = None,
    on_resume: Callable[[int, float], None] | None = None,
    **overrides: Any,
) -> BenchMARLPolicy:
    """Train one of BenchMARL's algorithms on the search world and return its actor.

    Runs BenchMARL's ``Experiment`` on :func:`task_for` ``(scenario_or_config, reward_scale=reward_scale,
    **overrides)``, on CPU
    (:func:`~sb3_mprs.baselines.benchmarl_bridge.backend.train` says what the bridge sets).
    BenchMARL seeds torch, numpy and ``random`` globally (``seed_everything``).

    .. note:: Call ``torch.set_num_threads(1)`` once at the start of the program, as the tests and
        ``benchmarks/benchmarl_smoke.py`` do: the networks are tiny, and switching the count back and
        forth within a process slows the small ops after it (OpenMP's thread pool; the baselines page
        says by how much).

    :param algorithm: one of :data:`~sb3_mprs.baselines.benchmarl_bridge.options.BENCHMARL_ALGORITHMS`
    :param scenario_or_config: a scenario name or a :class:`SearchConfig`
    :param agent_steps: budget in agent-steps (one step of one UAV, SB3's unit, >= 1); see
        :func:`~sb3_mprs.baselines.benchmarl_bridge.budget.frame_budget`
    :param seed: BenchMARL's experiment seed (>= 0); env copy ``k`` is seeded from ``(seed, k)``
    :param save_dir: folder for BenchMARL's experiment (CSV logs and a final checkpoint); ``None``:
        a temporary folder, deleted after training, no logs
    :param experiment_overrides: ``ExperimentConfig`` fields (e.g. ``lr``, ``gamma``,
        ``off_policy_n_optimizer_steps``, ``on_policy_collected_frames_per_batch``); not the budget
        fields ``max_n_frames`` / ``max_n_iters``
    :param algorithm_overrides: fields of the algorithm's config (``QmixConfig``, ``MasacConfig``, ``MappoConfig``),
        e.g. MASAC's ``discrete_target_entropy_weight`` (default 0.2), ``alpha_init`` (1.0),
        ``coupled_discrete_values`` (True)
    :param model_overrides: ``MlpConfig`` fields (e.g. ``num_cells=[64, 64]``), for actor and critic; the class
        fields also take a ``torch.nn`` name (``activation_class="ReLU"``)
    :param num_threads: ``torch.set_num_threads`` for the run (>= 1), the previous count restored after
        (nothing is changed when it already matches); ``None``: leave torch's setting alone
    :param on_eval: called as ``on_eval(policy, agent_steps)`` during training, with the policy as it is
        then (see :class:`~sb3_mprs.baselines.benchmarl_bridge.backend.PeriodicEvaluation`): the
        learning curve of a BenchMARL run
    :param eval_every: agent-steps between ``on_eval`` calls (>= 0; 0: at the start and the end only)
    :param callbacks: more BenchMARL ``Callback`` objects for the ``Experiment``
    :param reward_scale: factor on every UAV's reward in the env copies BenchMARL trains on (a finite number
        > 0; 1: the world's rewards), e.g. to bring discrete MASAC's Q-targets down to a smaller range. Training
        rewards only: BenchMARL's CSV logs of the collected rewards are scaled, but the returned policy (and
        the one handed to ``on_eval``) is an actor, which :func:`~sb3_mprs.evaluation.evaluate` scores on the
        world itself, in its own units
    :param env_backend: how BenchMARL's env copies are built
        (:data:`~sb3_mprs.baselines.benchmarl_bridge.options.ENV_BACKENDS`): ``"batched"`` (one
        :class:`~sb3_mprs.baselines.benchmarl_bridge.torchrl_env.SearchTorchEnv` of ``*_n_envs_per_worker``
        copies on the batched engine) or ``"pettingzoo"`` (the first path: a ``SerialEnv`` of one-copy
        ``PettingZooWrapper`` envs); the same copies, seeded the same way, either way
    :param critic_input: what QMIX's mixer and the MASAC / MAPPO critics read
        (:data:`~sb3_mprs.baselines.benchmarl_bridge.options.CRITIC_INPUTS`): ``"state"``, the global state;
        ``"observations"``, the agents' local observations (the task reports no state); ``"augmented"``, the
        global state followed by every UAV's local observation
    :param checkpoint_every: agent-steps between checkpoints (>= 0, rounded up to whole collected batches; 0:
        none), with the replay buffer, kept in ``save_dir`` until training ends; a ``save_dir`` that holds one
        from an earlier call with the same arguments resumes from it, bit for bit
        (:mod:`~sb3_mprs.baselines.benchmarl_bridge.resume`). Needs ``save_dir`` and ``env_backend="batched"``
    :param resume_hooks: an object with ``get_state()`` and ``set_state(state)``: the caller's own state (e.g. its
        evaluation rows), kept with each checkpoint and put back on resuming
    :param on_resume: called as ``on_resume(frames, earlier_seconds)`` when the run resumes from a checkpoint
    :param overrides: :class:`SearchConfig` fields to override
    :return: the trained :class:`~sb3_mprs.baselines.benchmarl_bridge.policy.BenchMARLPolicy`
    :raises TypeError: an argument of the wrong type
    :raises ValueError: an argument out of its range, an unknown algorithm or override field (or ``torch.nn`` name)
    :raises ImportError: the ``benchmarl`` extra is not installed (after the argument checks)
    """
    check_choice("algorithm", algorithm, BENCHMARL_ALGORITHMS)
    check_int("agent_steps", agent_steps, 1)
    check_int("seed", seed, 0)
    check_int("num_threads", num_threads, 1, allow_none=True)
    check_int("eval_every", eval_every, 0)
    check_int("checkpoint_every", checkpoint_every, 0)
    if checkpoint_every and (save_dir is None or env_backend != "batched"):
        raise ValueError(
            f"checkpoint_every={checkpoint_every} needs a save_dir and env_backend='batched' (got save_dir="
            f"{save_dir!r}, env_backend={env_backend!r}): only the batched env's copies can be checkpointed"
        )
    for name, hook in (
        ("resume_hooks.get_state", getattr(resume_hooks, "get_state", None)),
        ("resume_hooks.set_state", getattr(resume_hooks, "set_state", None)),
    ):
        if resume_hooks is not None and not callable(hook):
            raise TypeError(f"{name} must be callable, got {type(hook).__name__}")
    if on_eval is not None and not callable(on_eval):
        raise TypeError(f"on_eval must be callable (policy, agent_steps) -> None, got {type(on_eval).__name__}")
    check_experiment_overrides(experiment_overrides)
    check_algorithm_overrides(algorithm, algorithm_overrides)
    check_model_overrides(model_overrides)
    scale = check_reward_scale(reward_scale)
    check_env_backend(env_backend)
    check_critic_input(critic_input)
    config = make_config(scenario_or_config, **overrides)
    require_benchmarl()
    from sb3_mprs.baselines.benchmarl_bridge import backend

    return backend.train(
        algorithm,
        config,
        int(agent_steps),
        int(seed),
        None if save_dir is None else Path(save_dir),
        experiment_overrides=experiment_overrides,
        algorithm_overrides=algorithm_overrides,
        model_overrides=model_overrides,
        num_threads=None if num_threads is None else int(num_threads),
        on_eval=on_eval,
        eval_every=int(eval_every),
        callbacks=callbacks,
        reward_scale=scale,
        env_backend=env_backend,
        critic_input=critic_input,
        checkpoint_every=int(checkpoint_every),
        hooks=resume_hooks,
        on_resume=on_resume,
    )


def load_benchmarl(save_dir: str | Path) -> BenchMARLPolicy:
    """Reload the trained actor of a :func:`train_benchmarl` run from its experiment folder.

    Uses BenchMARL's own ``Experiment.reload_from_file`` on the last checkpoint (which holds the
    networks, not the replay buffer), with every device on CPU; see
    :func:`~sb3_mprs.baselines.benchmarl_bridge.reload.load`.

    :param save_dir: the experiment folder (``BenchMARLPolicy.save_dir``; it holds ``config.pkl`` and
        ``checkpoints/checkpoint_<frames>.pt``), or the ``save_dir`` given to :func:`train_benchmarl`
        if it holds exactly one experiment folder
    :return: the :class:`~sb3_mprs.baselines.benchmarl_bridge.policy.BenchMARLPolicy`, in eval mode
    :raises FileNotFoundError: no experiment folder or no checkpoint there
    :raises ImportError: the ``benchmarl`` extra is not installed
    """
    require_benchmarl()
    from sb3_mprs.baselines.benchmarl_bridge import reload

    return reload.load(Path(save_dir))


def benchmarl_replay_bytes(
    algorithm: str,
    scenario_or_config: str | SearchConfig = "4v6",
    agent_steps: int = 100_000,
    *,
    experiment_overrides: Mapping[str, Any] | None = None,
    critic_input: str = "state",
    **overrides: Any,
) -> int:
    """Bytes in RAM of the replay buffer of a :func:`train_benchmarl` run with these arguments, once it is full.

    The size :func:`~sb3_mprs.baselines.benchmarl_bridge.budget.check_replay_memory` checks for one run; the
    experiment runner adds them up over the runs it would train at once (``--workers``). An off-policy buffer
    holds every frame of the run up to ``off_policy_memory_size`` (the bridge caps it at the budget), and it is
    filled late: a run that does not fit is killed for memory near its end.

    :param algorithm: one of :data:`~sb3_mprs.baselines.benchmarl_bridge.options.BENCHMARL_ALGORITHMS`
    :param scenario_or_config: a scenario name or a :class:`SearchConfig`
    :param agent_steps: the budget in agent-steps (>= 1)
    :param experiment_overrides: ``ExperimentConfig`` fields, as for :func:`train_benchmarl`
    :param critic_input: what the task's state holds
        (:data:`~sb3_mprs.baselines.benchmarl_bridge.options.CRITIC_INPUTS`)
    :param overrides: :class:`SearchConfig` fields to override
    :return: the bytes; 0 for an on-policy algorithm (MAPPO: one batch at a time) or a buffer not in RAM
        (``buffer_device`` other than ``"cpu"``)
    :raises ValueError: an argument out of its range, or a buffer that alone would not fit in this machine's memory
    :raises ImportError: the ``benchmarl`` extra is not installed (after the argument checks)
    """
    check_choice("algorithm", algorithm, BENCHMARL_ALGORITHMS)
    check_int("agent_steps", agent_steps, 1)
    check_experiment_overrides(experiment_overrides)
    check_critic_input(critic_input)
    config = make_config(scenario_or_config, **overrides)
    require_benchmarl()
    from sb3_mprs.baselines.benchmarl_bridge import backend

    return backend.replay_buffer_bytes(algorithm, config, int(agent_steps), experiment_overrides, critic_input)


def task_for(
    scenario_or_config: str | SearchConfig = "4v6",
    *,
    reward_scale: float = 1.0,
    env_backend: str = "batched",
    critic_input: str = "state",
    **overrides: Any,
) -> UAVSearchTask:
    """The BenchMARL task for a scenario or configuration.

    :param scenario_or_config: a scenario name or a :class:`SearchConfig`
    :param reward_scale: factor on the training rewards of every env copy the task builds (see
        :func:`train_benchmarl`)
    :param env_backend: how the task builds its env copies (see :func:`train_benchmarl`)
    :param critic_input: what the task's centralised parts read (see :func:`train_benchmarl`)
    :param overrides: :class:`SearchConfig` fields to override
    :return: a :class:`~sb3_mprs.baselines.benchmarl_bridge.backend.UAVSearchTask` named
        ``UAV_SEARCH_<n_uavs>V<n_targets>``
    :raises TypeError: ``reward_scale`` is not a real number
    :raises ValueError: ``reward_scale`` is not finite or not above 0, or a choice is not one of its list
    :raises ImportError: the ``benchmarl`` extra is not installed (after the argument checks)
    """
    scale = check_reward_scale(reward_scale)
    check_env_backend(env_backend)
    check_critic_input(critic_input)
    config = make_config(scenario_or_config, **overrides)
    require_benchmarl()
    from sb3_mprs.baselines.benchmarl_bridge import backend

    return backend.make_task(config, reward_scale=scale, env_backend=env_backend, critic_input=critic_input)


def make_torchrl_env(
    config: SearchConfig,
    seed: int | None = None,
    device: str = "cpu",
    reward_scale: float = 1.0,
    *,
    env_backend: str = "pettingzoo",
    n_copies: int = 1,
    critic_input: str = "state",
) -> Any:
    """The search world as a TorchRL env (:func:`~sb3_mprs.baselines.benchmarl_bridge.torchrl_env.build_torchrl_env`).

    :param config: the world
    :param seed: seed of the first reset (later resets continue each copy's generator)
    :param device: TorchRL device
    :param reward_scale: factor on every UAV's reward
        (:class:`~sb3_mprs.baselines.benchmarl_bridge.LocalObservationEnv`)
    :param env_backend: ``"pettingzoo"`` (the default here: one copy, a ``torchrl.envs.PettingZooWrapper``) or
        ``"batched"`` (a :class:`~sb3_mprs.baselines.benchmarl_bridge.torchrl_env.SearchTorchEnv` of
        ``n_copies`` copies, ``batch_size=[n_copies]``)
    :param n_copies: copies of the batched env (>= 1; 1 on the PettingZoo path)
    :param critic_input: what the ``"state"`` entry holds
        (:data:`~sb3_mprs.baselines.benchmarl_bridge.options.CRITIC_INPUTS`)
    :return: a TorchRL env with one group ``"agents"``
    :raises TypeError: ``config`` is not a :class:`SearchConfig`, or ``reward_scale`` is not a real number
    :raises ValueError: an argument out of its range
    :raises ImportError: the ``benchmarl`` extra is not installed (after the argument checks)
    """
    if not isinstance(config, SearchConfig):
        raise TypeError(f"config must be the search world's SearchConfig, got {type(config).__name__}")
    scale = check_reward_scale(reward_scale)
    if check_env_backend(env_backend) == "pettingzoo" and n_copies != 1:
        raise ValueError(
            f"n_copies must be 1 with env_backend='pettingzoo' (one copy per env), got {n_copies!r}; "
            f"use env_backend='batched' for several"
        )
    check_int("n_copies", n_copies, 1)
    check_critic_input(critic_input)
    require_benchmarl()
    from sb3_mprs.baselines.benchmarl_bridge import torchrl_env

    return torchrl_env.build_torchrl_env(
        config,
        seed=seed,
        device=device,
        reward_scale=scale,
        env_backend=env_backend,
        n_copies=int(n_copies),
        critic_input=critic_input,
    )
