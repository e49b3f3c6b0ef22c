"""The search world as BenchMARL sees it: local observations for the actors, the global state beside them.

No BenchMARL import. The default path is the batched TorchRL env
(:class:`~sb3_mprs.baselines.benchmarl_bridge.torchrl_env.SearchTorchEnv`), which reads the engine directly and
shares :func:`env_seeds` and :func:`critic_state_of` with this module; the first path, kept selectable
(``env_backend="pettingzoo"``), goes through :class:`LocalObservationEnv`, a PettingZoo ``ParallelEnv``, which
:func:`~sb3_mprs.baselines.benchmarl_bridge.torchrl_env.build_pettingzoo_env` wraps in TorchRL's
``PettingZooWrapper(categorical_actions=True, return_state=True,
group_map=MarlGroupMapType.ALL_IN_ONE_GROUP)``. That puts every UAV in one group, :data:`GROUP`,
with a leading agent dimension; every UAV stays present until the episode ends, so no mask is
needed.

- :class:`LocalObservationEnv` exposes each UAV's ``obs["local"]`` as its observation (a ``Box``;
  the actor never sees the global state) and keeps ``state()`` / ``state_space``, so the global
  state feeds QMIX's mixer and the MASAC / MAPPO critics (BenchMARL uses the state whenever the
  task has one); with ``critic_input="augmented"`` the state is followed by every UAV's local
  observation (:func:`critic_state_of`), with ``"observations"`` the task reports none and the
  critics read the local observations.
- Episodes are truncated at ``SearchConfig.max_steps`` by the env itself.
- Rewards are the env's per-UAV base rewards (no shaping), times ``reward_scale`` (default 1: as the
  env gives them). QMIX trains on one team reward, which BenchMARL forms as the *mean* over agents
  (``QmixConfig.process_batch``): the global return / n_uavs.
- The scale is for training only: it changes what BenchMARL learns from (and logs as collected
  rewards), not the world. The infos (``global_return``, detections, ...) pass through unscaled, and
  the trained actor is scored by :func:`~sb3_mprs.evaluation.evaluate` on a
  :class:`~sb3_mprs.envs.UAVSearchEnv` of its own, so the reported returns are in the world's units.
"""

from __future__ import annotations

from typing import Any, cast

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from sb3_mprs._validation import check_int
from sb3_mprs.baselines.benchmarl_bridge.options import check_critic_input, check_reward_scale
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.uav_search import UAVSearchEnv

GROUP = "agents"
"""The one agent group of TorchRL's ``MarlGroupMapType.ALL_IN_ONE_GROUP``."""


class LocalObservationEnv(ParallelEnv):
    """A view of :class:`~sb3_mprs.envs.UAVSearchEnv` whose observations are the ``"local"`` entries only.

    TorchRL would turn the ``Dict`` observation into a nested spec that BenchMARL's MLP concatenates,
    which would hand the global state to the actors; here the actor sees ``obs["local"]`` and the
    global state is reached through :meth:`state` / :attr:`state_space` (for QMIX's mixer and the
    centralised critics). Every UAV's reward is multiplied by ``reward_scale``; everything else (agents,
    actions, terminations, truncations, infos) passes through.

    :param env: the search world
    :param reward_scale: factor on every UAV's reward, for training (a finite number > 0; 1: the env's
        rewards). The scale reaches only what the learner sees: the infos, and
        :func:`~sb3_mprs.evaluation.evaluate` on the world itself, stay in the world's units
    :param critic_input: what :meth:`state` returns
        (:data:`~sb3_mprs.baselines.benchmarl_bridge.options.CRITIC_INPUTS`, :func:`critic_state_of`):
        the global state (``"state"``, and ``"observations"``, for which the TorchRL wrapper is built without
        the state) or the global state followed by every UAV's local observation (``"augmented"``)
    :raises TypeError: ``env`` is not a :class:`~sb3_mprs.envs.UAVSearchEnv`, or ``reward_scale`` is not a real
        number
    :raises ValueError: ``reward_scale`` is not finite or not above 0, or ``critic_input`` is not a choice
    """

    metadata = UAVSearchEnv.metadata

    def __init__(self, env: UAVSearchEnv, reward_scale: float = 1.0, critic_input: str = "state") -> None:
        if not isinstance(env, UAVSearchEnv):
            raise TypeError(
                f"LocalObservationEnv: env must be the search world (a UAVSearchEnv), got {type(env).__name__}"
            )
        self.reward_scale = check_reward_scale(reward_scale)
        self.critic_input = check_critic_input(critic_input)
        self.env = env
        self.possible_agents = list(env.possible_agents)
        local = cast(gymnasium.spaces.Box, env.observation_space(self.possible_agents[0])["local"])
        self._observation_space = local
        self.state_space = env.state_space
        if self.critic_input == "augmented":
            n, box = len(self.possible_agents), env.state_space
            self.state_space = gymnasium.spaces.Box(
                low=np.concatenate([box.low, np.tile(local.low, n)]),
                high=np.concatenate([box.high, np.tile(local.high, n)]),
                dtype=np.float32,
            )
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
        scaled = {a: r * self.reward_scale for a, r in rewards.items()}
        return {a: o["local"] for a, o in obs.items()}, scaled, terms, truncs, infos

    def state(self) -> np.ndarray:
        state = self.env.state()
        if self.critic_input != "augmented":
            return state
        local = self.env.engine.local_observations(np.array([self.env.copy]))[0]
        return critic_state_of(self.critic_input, state, local)

    def close(self) -> None:
        self.env.close()


def env_seeds(seed: int, n: int) -> list[int]:
    """Distinct, reproducible seeds for the ``n`` environment copies BenchMARL creates from one seed.

    BenchMARL builds every copy of a non-vectorised env with the same seed; identical seeds would
    give every copy the same target starts, so copy ``k`` gets ``SeedSequence([seed, k])``'s draw.

    :param seed: the experiment's seed (>= 0)
    :param n: how many copies (>= 0)
    :return: ``n`` seeds; the first ``m`` are the same for every ``n >= m``
    """
    check_int("seed", seed, 0)
    check_int("n", n, 0)
    return [int(np.random.SeedSequence([int(seed), k]).generate_state(1)[0]) for k in range(int(n))]


def critic_state_size(critic_input: str, state_size: int, n_agents: int, local_size: int) -> int:
    """Length of the ``"state"`` a task with ``critic_input`` reports (:func:`critic_state_of`).

    :param critic_input: one of :data:`~sb3_mprs.baselines.benchmarl_bridge.options.CRITIC_INPUTS`
    :param state_size: the global state's length ``S``
    :param n_agents: UAVs ``N``
    :param local_size: one local observation's length ``L``
    :return: ``S`` (``"state"``), ``S + N * L`` (``"augmented"``) or 0 (``"observations"``: no state)
    """
    check_critic_input(critic_input)
    if critic_input == "observations":
        return 0
    return int(state_size) + (int(n_agents) * int(local_size) if critic_input == "augmented" else 0)


def critic_state_of(critic_input: str, state: np.ndarray, local: np.ndarray) -> np.ndarray:
    """The ``"state"`` a task with ``critic_input`` reports, from the global state and the local observations.

    ``"augmented"``: ``concat(state, local[0], ..., local[N-1])``, each UAV's observation in index order (with
    ``local_obs="rich"`` it carries the UAV's lookahead and its index one-hot; in a team's state the block's place
    also says whose it is). Otherwise the global state itself.

    :param critic_input: ``"state"`` or ``"augmented"`` (``"observations"`` reports no state; its view is the
        global state, which the TorchRL wrapper then leaves out)
    :param state: ``(..., S)`` float32 global states
    :param local: ``(..., N, L)`` float32 local observations of the same worlds
    :return: ``(..., S)`` or ``(..., S + N * L)`` float32
    """
    check_critic_input(critic_input)
    if critic_input != "augmented":
        return state
    flat = local.reshape(*local.shape[:-2], local.shape[-2] * local.shape[-1])
    return np.concatenate([state, flat], axis=-1)
