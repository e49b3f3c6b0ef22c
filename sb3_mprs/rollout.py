"""One policy protocol, one episode loop and one recorder: for evaluation, rendering, reports and the flight bridge.

**The protocol.**  A policy is anything with Stable-Baselines3's ``predict`` (:class:`Policy`)::

    actions, state = policy.predict(observation, state=None, episode_start=None, deterministic=True)

called on a batch of UAVs, one row per UAV in agent order, with the observation built by
:func:`policy_observation`: the dict ``{"local": (N, L) float32, "state": (N, S) float32 zeros}``.
That is the dict an :class:`~sb3_mprs.MPRSPPO` (or PPO) model's policy takes (its ``Dict``
observation space needs both entries); the ``"state"`` entry is zeros because execution is
decentralised: a centralised-critic policy never reads it to act, and a policy that does is not
decentralised and is scored as such.  The heuristics of :mod:`sb3_mprs.baselines`, an
:class:`~sb3_mprs.deploy.ExportedActor` and the BenchMARL policy read ``"local"`` alone.
``actions`` must be ``N`` integers in ``[0, N_ACTIONS - 1]``; ``state`` is ignored (no recurrent
policy is supported).  A plain callable ``local (N, L) -> actions (N,)`` is accepted too, through
one adapter (:class:`LocalCallablePolicy`, made by :func:`as_policy`).

**Privileged policies.**  A policy that needs the env itself, not only the UAVs' observations (the
oracle ceiling :class:`~sb3_mprs.baselines.OraclePolicy`, which reads the true target positions),
also has ``attach_env(env)`` (:class:`EnvAwarePolicy`).  :func:`run_episode` hands it the env after
every reset (through :func:`attach_env`), before the first ``predict`` of the episode, so
:func:`sb3_mprs.evaluate`, :func:`record_episode` and the experiment runner
fly it like any other policy.  Where no episode loop of this module runs (a VecEnv training loop,
:class:`~sb3_mprs.deploy.SearchMission`, a bare ``predict``) nobody attaches an env, and such a
policy's ``predict`` raises a ``RuntimeError`` saying so.  A wrapper around a policy forwards
``attach_env`` to it (:class:`~sb3_mprs.baselines.MixedTeamPolicy` does).

**The loop.**  :func:`run_episode` plays one seeded episode of a
:class:`~sb3_mprs.envs.UAVSearchEnv` with a policy and returns the episode's metrics row (what
:func:`sb3_mprs.evaluate` summarises); its ``on_step`` hook sees the env after the reset and
after every step.
:func:`predict_actions` is the single place where a policy is asked for actions: the loop and
:class:`~sb3_mprs.deploy.SearchMission` both go through it.

**Many episodes at once.**  :func:`run_episodes` plays a list of seeded episodes together, ``n_envs`` copies
of the world in one :class:`~sb3_mprs.envs.engine.SearchEngine`, asking the policy once per step for every
UAV of every copy still flying.  Its rows are :func:`run_episode`'s, episode for episode (tested), for a policy
that acts on teams (:func:`acts_on_teams`): one whose actions for a team depend on that team's rows alone and,
with deterministic actions, on nothing else.  An SB3 model is one (its policy acts row by row); so is the
BenchMARL policy; a policy says so itself with an ``acts_on_teams = True`` attribute.

**The recorder.**  :func:`record_episode` is that loop keeping what it saw: every step's joint
actions (:class:`RecordedEpisode`, what a run's ``trajectory.json`` holds:
:func:`sb3_mprs.experiments.trajectory.record`) and, when asked, a GIF of every step and a still of
the last, drawn by :mod:`sb3_mprs.envs.render` (which only draws).

Nothing here imports torch; Matplotlib is imported only when :func:`record_episode` draws.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from sb3_mprs.envs.kinematics import N_ACTIONS

if TYPE_CHECKING:
    from sb3_mprs.envs.config import SearchConfig
    from sb3_mprs.envs.uav_search import UAVSearchEnv

__all__ = [
    "EnvAwarePolicy",
    "LocalCallablePolicy",
    "Policy",
    "PolicyLike",
    "RecordedEpisode",
    "acts_on_teams",
    "as_policy",
    "attach_env",
    "episode_row",
    "objective",
    "policy_observation",
    "predict_actions",
    "record_episode",
    "run_episode",
    "run_episodes",
]


@runtime_checkable
class Policy(Protocol):
    """Anything with SB3's ``predict``: a trained model, an SB3 policy, a heuristic, an exported actor.

    ``isinstance(x, Policy)`` checks only that ``x`` has a ``predict`` attribute (a runtime-checkable
    protocol checks names, not signatures).  See the module docstring for the observation it gets.
    """

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[Any, Any]:
        """``(actions (N,), state)`` for a batch of ``N`` UAV observations."""
        ...


@runtime_checkable
class EnvAwarePolicy(Protocol):
    """A :class:`Policy` that is handed the env it flies in: :func:`run_episode` calls ``attach_env`` after each reset.

    ``attach_env(env)`` gets the :class:`~sb3_mprs.envs.UAVSearchEnv` (or a wrapper of it) right after
    ``env.reset``; the policy may keep it and read it in the ``predict`` calls of that episode.  Such a
    policy is privileged (it sees more than a UAV observes), and its ``predict`` cannot work where no
    env was attached: it should raise a ``RuntimeError`` that says so.
    """

    def attach_env(self, env: Any) -> None:
        """Fly in ``env`` from now on (called after every ``env.reset`` of an episode loop)."""
        ...


def attach_env(policy: Any, env: Any) -> bool:
    """Hand ``env`` to ``policy`` if it is an :class:`EnvAwarePolicy`; other policies are left alone.

    :param policy: any policy
    :param env: the env, just reset
    :return: whether ``policy`` took the env
    """
    hook = getattr(policy, "attach_env", None)
    if isinstance(policy, type) or not callable(hook):
        return False
    hook(env)
    return True


PolicyLike = Policy | Callable[[np.ndarray], Any]
"""What the entry points accept: a :class:`Policy`, or a callable ``local (N, L) -> actions (N,)``."""


class LocalCallablePolicy:
    """A callable ``local (N, L) -> actions (N,)`` with SB3's ``predict``.

    :param function: called with the ``"local"`` entry of the observation (or the bare array)
    """

    def __init__(self, function: Callable[[np.ndarray], Any]) -> None:
        if not callable(function):
            raise TypeError(f"function must be callable, got {function!r} ({type(function).__name__})")
        self.function = function

    def predict(
        self,
        observation: dict[str, np.ndarray] | np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[Any, Any]:
        """``(function(observation["local"]), state)``; ``episode_start`` and ``deterministic`` are not passed on."""
        local = observation["local"] if isinstance(observation, dict) else observation
        return self.function(local), state

    def __repr__(self) -> str:
        return f"LocalCallablePolicy({self.function!r})"


def as_policy(policy: Any) -> Policy:
    """``policy`` itself if it has ``predict``, a :class:`LocalCallablePolicy` if it is a plain callable.

    An object with both (e.g. :class:`~sb3_mprs.deploy.ExportedActor`) is used through ``predict``.

    :raises TypeError: neither a callable ``predict`` nor callable, or a class instead of an instance
    """
    if isinstance(policy, type):
        raise TypeError(f"policy must be an instance, got the class {policy.__name__}; e.g. {policy.__name__}(...)")
    if isinstance(policy, Policy):
        if not callable(policy.predict):
            raise TypeError(f"policy.predict must be callable, got {type(policy.predict).__name__}")
        return policy
    if callable(policy):
        return LocalCallablePolicy(policy)
    raise TypeError(
        "policy must have SB3's predict(observation, state, episode_start, deterministic) or be a callable "
        f"local (N, L) -> actions (N,), got {policy!r} ({type(policy).__name__})"
    )


def policy_observation(local: np.ndarray, state_size: int) -> dict[str, np.ndarray]:
    """The observation every policy is called with: ``{"local": local, "state": zeros (N, state_size)}``.

    :param local: the UAVs' local observations ``(N, L)``, in agent order
    :param state_size: length ``S`` of the ``"state"`` entry of the policy's observation space (the env's
        ``observation_space(agent)["state"]``: the global state, plus the agent-specific part of
        ``SearchConfig.critic_state``)
    :return: float32 ``"local"`` ``(N, L)`` and ``"state"`` zeros ``(N, S)``
    """
    batch = np.asarray(local, dtype=np.float32)
    if batch.ndim != 2:
        raise ValueError(f"local must be a batch of shape (N, L), got shape {batch.shape}")
    return {"local": batch, "state": np.zeros((len(batch), state_size), dtype=np.float32)}


def predict_actions(policy: Policy, local: np.ndarray, state_size: int, deterministic: bool = True) -> np.ndarray:
    """Ask ``policy`` for every UAV's action: the one place a policy is called.

    :param policy: a :class:`Policy` (pass plain callables through :func:`as_policy` first)
    :param local: the UAVs' local observations ``(N, L)``, in agent order
    :param state_size: length of the zeroed ``"state"`` entry (the policy's: the global state and the agent part)
    :param deterministic: passed to ``predict``
    :return: int64 actions ``(N,)``
    :raises ValueError: not ``N`` actions, or an action outside ``[0, N_ACTIONS - 1]``
    :raises TypeError: actions that are not integers
    """
    observation = policy_observation(local, state_size)
    n = len(observation["local"])
    raw, _ = policy.predict(observation, deterministic=deterministic)
    actions = np.asarray(raw)
    if actions.size != n:
        raise ValueError(f"the policy returned actions of shape {actions.shape}, expected ({n},)")
    if not np.issubdtype(actions.dtype, np.integer):
        raise TypeError(f"the policy must return integer actions, got dtype {actions.dtype}: {actions.tolist()}")
    actions = actions.reshape(n).astype(np.int64, copy=False)
    if n and (actions.min() < 0 or actions.max() >= N_ACTIONS):
        raise ValueError(f"the policy's actions must be in [0, {N_ACTIONS - 1}], got {actions.tolist()}")
    return actions


def objective(first_detection_steps: list[int] | np.ndarray, max_steps: int) -> float:
    """The paper's task objective: finds within the horizon minus the normalised sum of first-detection times.

    ``sum_j I(t_j <= T) - sum_j t_j / T`` with a target never found counted at ``t_j = T``
    (it contributes ``0 - 1``), so the objective lies in ``[-n_targets, n_targets)``.
    """
    t = np.asarray(first_detection_steps, dtype=np.float64)
    found = t >= 0
    times = np.where(found, t, max_steps)
    return float(found.sum() - times.sum() / max_steps)


def episode_row(metrics: dict[str, Any], max_steps: int, seed: int | None) -> dict[str, Any]:
    """The metrics row of one finished episode, from the env's ``episode_metrics()`` (``info["search"]``).

    :return: ``seed``, ``detection_rate``, ``global_return``, ``episode_length``,
        ``first_detection_step`` (mean step of the finds, ``None`` without one), ``false_confirmations``,
        ``objective`` (:func:`objective`), ``n_found``, ``n_escaped``
    """
    steps = np.asarray(metrics["first_detection_steps"])
    found_steps = steps[steps >= 0]
    return {
        "seed": seed,
        "detection_rate": metrics["detection_rate"],
        "global_return": metrics["global_return"],
        "episode_length": metrics["episode_length"],
        "first_detection_step": float(found_steps.mean()) if found_steps.size else None,
        "false_confirmations": metrics["false_confirmations"],
        "objective": objective(steps, max_steps),
        "n_found": metrics["n_found"],
        "n_escaped": metrics["n_escaped"],
    }


def run_episode(
    env: UAVSearchEnv,
    policy: PolicyLike,
    seed: int | None,
    deterministic: bool = True,
    on_step: Callable[[UAVSearchEnv], None] | None = None,
) -> dict[str, Any]:
    """Play one episode: reset with ``seed``, then ask the policy and step until every agent is done.

    :param env: a :class:`~sb3_mprs.envs.UAVSearchEnv` (PettingZoo parallel API)
    :param policy: a :class:`Policy` or a callable ``local (N, L) -> actions (N,)``
    :param seed: passed to ``env.reset`` (``None``: the env's own generator)
    :param deterministic: passed to ``predict``
    :param on_step: called with the env after the reset and after every step
        (``episode_length + 1`` calls), e.g. to render frames
    :return: :func:`episode_row` of the episode

    A policy with ``attach_env`` (:class:`EnvAwarePolicy`) is handed ``env`` right after the reset.
    """
    policy = as_policy(policy)
    obs, _ = env.reset(seed=seed)
    attach_env(policy, env)
    agents = env.possible_agents
    state_shape = env.observation_space(agents[0])["state"].shape or (0,)  # the critic's input, maybe agent-specific
    state_size = int(state_shape[0])
    if on_step is not None:
        on_step(env)
    metrics: dict[str, Any] = {}
    while env.agents:
        local = np.stack([obs[a]["local"] for a in agents])
        actions = predict_actions(policy, local, state_size, deterministic)
        obs, _, _, _, infos = env.step({a: int(u) for a, u in zip(agents, actions, strict=True)})
        if on_step is not None:
            on_step(env)
        if not env.agents:
            metrics = infos[agents[0]]["search"]
    return episode_row(metrics, env.config.max_steps, seed)


def acts_on_teams(policy: Any) -> bool:
    """Whether :func:`run_episodes` may ask ``policy`` for many teams in one call (see the module docstring).

    ``policy.acts_on_teams`` when it has that attribute; else True for a Stable-Baselines3 model or policy that
    carries no recurrent state (sb3-contrib's recurrent policies do), False for anything else (a heuristic may
    read a team as a whole, or draw from a generator in call order). Nothing is imported: a model exists only
    where SB3 has been.
    """
    flag = getattr(policy, "acts_on_teams", None)
    if flag is not None:
        return bool(flag)
    base = sys.modules.get("stable_baselines3.common.base_class")
    policies = sys.modules.get("stable_baselines3.common.policies")
    if base is not None and isinstance(policy, base.BaseAlgorithm):
        policy = policy.policy
    if policies is None or not isinstance(policy, policies.BasePolicy):
        return False
    return not hasattr(policy, "lstm_actor")


def run_episodes(
    config: SearchConfig,
    policy: PolicyLike,
    seeds: Sequence[int],
    deterministic: bool = True,
    n_envs: int = 64,
) -> list[dict[str, Any]]:
    """Play the episodes of ``seeds`` together, up to ``n_envs`` at a time: :func:`run_episode`'s rows, in order.

    Each group of ``n_envs`` seeds is one :class:`~sb3_mprs.envs.engine.SearchEngine` whose copy ``k`` is reset
    with the group's ``k``-th seed, as :meth:`UAVSearchEnv.reset <sb3_mprs.envs.UAVSearchEnv.reset>` seeds its
    world; every step asks the policy once for the UAVs of the copies still flying (whole teams, in copy and
    agent order) and a copy's row is taken the step its episode ends. A finished copy is stepped on with
    action 0 until its group ends, and nothing is read from it.

    :param config: the world
    :param policy: a policy that acts on teams (:func:`acts_on_teams`); not an env-aware one
    :param seeds: the episodes' seeds, each in ``[0, 2**32 - 1]``
    :param deterministic: passed to ``predict`` (sampled actions are drawn in another order than one episode at
        a time would draw them)
    :param n_envs: copies of the world played together, at least 1
    :return: :func:`episode_row` of each episode, in the order of ``seeds``
    """
    from sb3_mprs.envs.engine import SearchEngine
    from sb3_mprs.envs.observations import spaces

    policy = as_policy(policy)
    n_uavs = config.n_uavs
    state_size = int((spaces(config)[0]["state"].shape or (0,))[0])  # the env's observation space, as run_episode
    rows: list[dict[str, Any]] = []
    seeds = [int(s) for s in seeds]
    for first in range(0, len(seeds), n_envs):
        group = seeds[first : first + n_envs]
        engine = SearchEngine(config, len(group))
        engine.seed(range(len(group)), group)
        engine.reset()
        ended: dict[int, dict[str, Any]] = {}
        actions = np.zeros((len(group), n_uavs), dtype=np.int64)
        while engine.running.any():
            live = np.flatnonzero(engine.running)
            local = engine.local_observations(live).reshape(len(live) * n_uavs, -1)
            actions[:] = 0
            actions[live] = predict_actions(policy, local, state_size, deterministic).reshape(len(live), n_uavs)
            engine.step(actions)
            for c in live[~engine.running[live]].tolist():
                ended[c] = episode_row(engine.episode_metrics(c), config.max_steps, group[c])
        rows.extend(ended[c] for c in range(len(group)))
    return rows


@dataclass(frozen=True)
class RecordedEpisode:
    """One episode as :func:`record_episode` kept it.

    :param seed: the seed given to ``env.reset``
    :param actions: the joint action of every step, ``n_uavs`` ints in agent order (``episode_length`` lists)
    :param metrics: ``env.episode_metrics()`` at the end of the episode
    """

    seed: int | None
    actions: list[list[int]]
    metrics: dict[str, Any]


class _ActionRecorder:
    """Passes ``predict`` through to ``policy`` and keeps each step's joint actions."""

    def __init__(self, policy: Policy) -> None:
        self.policy = policy
        self.actions: list[list[int]] = []

    def attach_env(self, env: Any) -> None:
        """Hand the env on to a policy that takes one (an oracle; :func:`attach_env`)."""
        attach_env(self.policy, env)

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Any, Any]:
        joint, state = self.policy.predict(observation, state, episode_start, deterministic)
        self.actions.append([int(u) for u in np.asarray(joint).reshape(-1)])
        return joint, state


def record_episode(
    env: UAVSearchEnv,
    policy: PolicyLike,
    path_gif: str | os.PathLike | None = None,
    path_png: str | os.PathLike | None = None,
    seed: int | None = None,
    fps: float | None = None,
    deterministic: bool = True,
) -> RecordedEpisode:
    """Play one episode with :func:`run_episode`, keep its joint actions, and save a GIF and/or a still.

    The episode is the one :func:`sb3_mprs.evaluate` plays for the same policy and seed.  Frames come
    from :func:`~sb3_mprs.envs.render.render_frame` whatever the env's ``render_mode``.

    :param env: a :class:`~sb3_mprs.envs.UAVSearchEnv` (PettingZoo parallel API); left open
    :param policy: a :class:`Policy` (SB3's ``predict``: a model, a heuristic, an exported actor) or a
        callable ``local (N, L) -> actions (N,)``
    :param path_gif: where to save a GIF of every step, the reset included (``None``: no frame drawn)
    :param path_png: where to save :func:`~sb3_mprs.envs.render.save_trajectory_png`'s still of the last
        step (``None``: not saved)
    :param seed: passed to ``env.reset``
    :param fps: GIF frame rate (default: the env's ``metadata["render_fps"]``)
    :param deterministic: passed to ``predict``
    :return: the seed, the joint actions and ``env.episode_metrics()`` at the end
    """
    recorder = _ActionRecorder(as_policy(policy))
    frames: list[np.ndarray] = []
    on_step: Callable[[UAVSearchEnv], None] | None = None
    if path_gif is not None:
        from sb3_mprs.envs.render import render_frame  # Matplotlib, only to draw

        on_step = lambda e: frames.append(render_frame(e))  # noqa: E731
    run_episode(env, recorder, seed, deterministic, on_step)
    if path_gif is not None or path_png is not None:
        from sb3_mprs.envs.render import save_episode

        save_episode(env, frames, path_gif=path_gif, path_png=path_png, fps=fps)
    return RecordedEpisode(seed=seed, actions=recorder.actions, metrics=env.episode_metrics())
