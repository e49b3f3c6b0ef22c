r"""QMIX, discrete MASAC and MAPPO from BenchMARL, trained on our search world and scored with our ``evaluate``.

An optional extra: ``pip install "sb3_mprs[benchmarl]"`` (see
:data:`~sb3_mprs.baselines.benchmarl_bridge.availability.INSTALL_HINT` for the CPU recipe).
Nothing here is hand-written RL: BenchMARL's algorithms, models and training loop run unchanged on
:class:`~sb3_mprs.envs.UAVSearchEnv`; the bridge only adapts the env and the budget and hands the
trained actor back with SB3's ``predict``, so :func:`sb3_mprs.evaluation.evaluate` scores it like
any other policy::

    from sb3_mprs.baselines.benchmarl_bridge import train_benchmarl
    from sb3_mprs.evaluation import evaluate

    policy = train_benchmarl("qmix", "2v3", agent_steps=20_000, seed=0)
    print(evaluate(policy, "2v3", n_episodes=20).row("detection_rate"))

One job per module, each importing only those listed before it; only
:mod:`~sb3_mprs.baselines.benchmarl_bridge.torchrl_env` (TorchRL, TensorDict),
:mod:`~sb3_mprs.baselines.benchmarl_bridge.backend` and :mod:`~sb3_mprs.baselines.benchmarl_bridge.reload`
(BenchMARL too) import the extra when they are imported (the checks of
:mod:`~sb3_mprs.baselines.benchmarl_bridge.options` read BenchMARL's config classes when they run, with the
extra installed), and importing this package does not import it:

- :mod:`~sb3_mprs.baselines.benchmarl_bridge.availability`: whether the extra imports, and the install hint;
- :mod:`~sb3_mprs.baselines.benchmarl_bridge.budget`: agent-steps to frames;
- :mod:`~sb3_mprs.baselines.benchmarl_bridge.options`: the algorithms, the override checks, the reward-scale check
  and the task's choices (env backend, critic input);
- :mod:`~sb3_mprs.baselines.benchmarl_bridge.env`: the local-observation view of the env BenchMARL wraps, and the
  critic's state;
- :mod:`~sb3_mprs.baselines.benchmarl_bridge.policy`: the trained actor behind SB3's ``predict``;
- :mod:`~sb3_mprs.baselines.benchmarl_bridge.torchrl_env`: the batched TorchRL env over the search engine (and the
  one-copy PettingZoo wrapper it replaces); imports TorchRL and TensorDict;
- :mod:`~sb3_mprs.baselines.benchmarl_bridge.backend`: the BenchMARL task, the evaluation callback,
  training and the size of a run's replay buffer;
- :mod:`~sb3_mprs.baselines.benchmarl_bridge.reload`: reloading a run's actor;
- :mod:`~sb3_mprs.baselines.benchmarl_bridge.api`: the entry points (argument checks, then the backend).
"""

from sb3_mprs.baselines.benchmarl_bridge.api import (
    benchmarl_replay_bytes,
    load_benchmarl,
    make_torchrl_env,
    task_for,
    train_benchmarl,
)
from sb3_mprs.baselines.benchmarl_bridge.availability import INSTALL_HINT, benchmarl_available, require_benchmarl
from sb3_mprs.baselines.benchmarl_bridge.budget import FrameBudget, frame_budget
from sb3_mprs.baselines.benchmarl_bridge.env import GROUP, LocalObservationEnv, env_seeds
from sb3_mprs.baselines.benchmarl_bridge.options import (
    ALGORITHM_CONFIGS,
    BENCHMARL_ALGORITHMS,
    CRITIC_INPUTS,
    ENV_BACKENDS,
    check_algorithm_overrides,
    check_critic_input,
    check_env_backend,
    check_experiment_overrides,
    check_model_overrides,
    check_reward_scale,
)
from sb3_mprs.baselines.benchmarl_bridge.policy import BenchMARLPolicy

__all__ = [
    "ALGORITHM_CONFIGS",
    "BENCHMARL_ALGORITHMS",
    "CRITIC_INPUTS",
    "ENV_BACKENDS",
    "GROUP",
    "INSTALL_HINT",
    "BenchMARLPolicy",
    "FrameBudget",
    "LocalObservationEnv",
    "benchmarl_available",
    "benchmarl_replay_bytes",
    "check_algorithm_overrides",
    "check_critic_input",
    "check_env_backend",
    "check_experiment_overrides",
    "check_model_overrides",
    "check_reward_scale",
    "env_seeds",
    "frame_budget",
    "load_benchmarl",
    "make_torchrl_env",
    "require_benchmarl",
    "task_for",
    "train_benchmarl",
]
