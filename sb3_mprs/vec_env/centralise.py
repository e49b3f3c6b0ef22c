"""``CentralisedObservations``: any PettingZoo ``ParallelEnv`` with the ``{"local", "state"}`` observation of MAPPO.

:class:`~sb3_mprs.policies.CentralisedCriticPolicy` reads each agent's own observation (``"local"``, the
actor's input) and a global state (``"state"``, the critic's input), the layout the search world has by
construction.  This PettingZoo wrapper gives any ``ParallelEnv`` that layout, so that
:func:`~sb3_mprs.make_vec_env` can flatten it (one VecEnv slot per agent) and :class:`~sb3_mprs.MPRSPPO`
train MAPPO on it:

- ``"local"``: the agent's observation, as a ``Box`` (a ``Discrete``, ``Dict``, ``Tuple``... observation is
  flattened with ``gymnasium.spaces.flatten``).  Where the agents' observation spaces differ, every one is
  zero-padded to the common shape and an agent indicator is appended (SuperSuit's ``pad_observations_v0``
  and ``agent_indicator_v0``, whose functions this module calls);
- ``"state"``: ``env.state()`` (``state="env"``, or ``"auto"`` when the env has a ``state_space``), else the
  agents' ``"local"`` observations concatenated in ``possible_agents`` order (``state="concat"``); with
  ``agent_id=True`` the agent's one-hot is appended, so a shared critic can tell the agents apart.  An env
  whose agents already observe a ``Dict`` with ``"local"`` and ``"state"`` (``Box`` entries, the search
  world's layout) keeps its own (``state="auto"``): flattening it would hand the actor the global state;
- actions: every agent's action space must be of one kind; ``Discrete`` spaces of different sizes are
  padded to the largest (an action an agent does not have means its action 0) and ``Box`` spaces to the
  largest shape (the extra entries are dropped), as SuperSuit's ``pad_action_space_v0``.

**Agents that leave.** SuperSuit's flattening needs every agent until the episode ends.  An agent that is
done before the others (or missing from a step's observations) is an error naming the agent and the step,
unless ``black_death=True``: then a departed agent stays in its slot with a zero ``"local"`` observation, a
zero reward and ``done=False`` until the last agent is done (SuperSuit's ``black_death_v3`` semantics; its
3.11 release never ends a terminated episode, ``(terminations & truncations).all()``, SuperSuit PR 265).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, cast

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper
from supersuit.utils import agent_indicator
from supersuit.utils.action_transforms import homogenize_ops

from sb3_mprs._validation import check_bool, check_choice

__all__ = ["STATE_SOURCES", "CentralisedObservations", "centralised_env_fn"]

STATE_SOURCES = ("auto", "env", "concat")
"""Where ``obs["state"]`` comes from: ``env.state()`` if the env has one (``"auto"``), always (``"env"``),
or the agents' observations concatenated (``"concat"``)."""


class CentralisedObservations(BaseParallelWrapper):
    """A ``ParallelEnv`` whose agents observe ``{"local": own observation, "state": global state}`` (module docstring).

    :param env: the user's ``ParallelEnv`` (every agent in ``possible_agents`` present at reset)
    :param state: ``"auto"``, ``"env"`` or ``"concat"`` (:data:`STATE_SOURCES`)
    :param agent_id: append the agent's one-hot to its ``"state"``
    :param black_death: keep departed agents in their slots (zero observation and reward) until the episode ends
    :raises TypeError: the env is not a ``ParallelEnv``, or its agents' action spaces are not of one kind
    :raises ValueError: ``state="env"`` for an env without ``state()``, an agent without spaces, a bad option
    """

    def __init__(self, env: ParallelEnv, state: str = "auto", agent_id: bool = False, black_death: bool = False):
        if not isinstance(env, ParallelEnv):
            raise TypeError(
                f"the env must be a PettingZoo ParallelEnv, got {type(env).__name__}; convert an AEC env with "
                f"pettingzoo.utils.conversions.aec_to_parallel"
            )
        super().__init__(env)
        if not hasattr(env.unwrapped, "render_mode"):  # PettingZoo's API has it; SuperSuit reads it and fails without
            env.unwrapped.render_mode = None
        check_choice("state", state, STATE_SOURCES)
        self.agent_id = check_bool("agent_id", agent_id)
        self.black_death = check_bool("black_death", black_death)
        agents = list(getattr(env, "possible_agents", None) or [])
        if not agents:
            raise ValueError(f"the env {type(env).__name__} must have a non-empty possible_agents list")
        self.possible_agents = agents
        has_state = _has_state(env)
        if state == "env" and not has_state:
            raise ValueError(
                f"state='env' reads env.state(), which {type(env).__name__} does not have (no state_space, or state() "
                f"raises NotImplementedError); use state='concat' (the agents' observations concatenated) or 'auto'"
            )
        self.state_source = "env" if state == "env" or (state == "auto" and has_state) else "concat"
        """Where ``obs["state"]`` comes from: ``"env"`` (``env.state()``), ``"concat"``, or ``"own"`` (the env's
        own ``obs["state"]``)."""
        self._raw_obs_spaces = {a: env.observation_space(a) for a in agents}
        self._raw_act_spaces = {a: env.action_space(a) for a in agents}
        self._own_layout = state == "auto" and all(_has_own_layout(space) for space in self._raw_obs_spaces.values())
        if self._own_layout:  # the env gives {"local", "state"} itself: keep both entries
            self._raw_obs_spaces = {a: cast(spaces.Dict, sp)["local"] for a, sp in self._raw_obs_spaces.items()}
            self.state_source = "own"
        self._local_space, self._pad_space = _local_space(self._raw_obs_spaces)
        self._act_space = _action_space(self._raw_act_spaces)
        n = len(agents)
        if self.state_source == "own":
            own = cast(spaces.Dict, env.observation_space(agents[0]))["state"]
            self.state_size = int(spaces.flatdim(own))
        elif self.state_source == "env":
            state_space = env.state_space  # type: ignore[attr-defined]
            self.state_size = int(spaces.flatdim(state_space))
        else:
            self.state_size = n * int(np.prod(self._local_space.shape))
        """Width of the global state at the front of ``obs["state"]`` (the agent one-hot follows it)."""
        width = self.state_size + (n if self.agent_id else 0)
        state_box: spaces.Box = spaces.Box(-np.inf, np.inf, (width,), np.float32)
        if self.state_source == "own" and not self.agent_id:  # the env's own bounds
            state_box = cast(spaces.Box, cast(spaces.Dict, env.observation_space(agents[0]))["state"])
        self._obs_space = spaces.Dict({"local": self._local_space, "state": state_box})
        self._one_hot = np.eye(n, dtype=np.float32)
        self._departed: set[str] = set()
        self._steps = 0

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Dict:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._act_space

    # ------------------------------------------------------------------ the episode
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        obs, infos = self.env.reset(seed=seed, options=options)
        self._steps = 0
        self._departed = set()
        missing = [a for a in self.possible_agents if a not in obs]
        if missing:
            raise ValueError(
                f"agents {missing} have no observation after reset; every agent of possible_agents must be present "
                f"from the start (agents that join later are not supported)"
            )
        self.agents = list(self.possible_agents)
        return self._observe(obs), {a: dict(infos.get(a) or {}) for a in self.agents}

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        active = [a for a in self.possible_agents if a not in self._departed]
        inner = {a: self._inner_action(a, actions[a]) for a in active if a in actions}
        obs, rewards, terms, truncs, infos = self.env.step(inner)
        self._steps += 1
        done_now = [a for a in active if terms.get(a, False) or truncs.get(a, False)]
        over = len(done_now) == len(active)
        if not over:
            leaving = done_now + [a for a in active if a not in obs and a not in done_now]
            if leaving and not self.black_death:
                raise ValueError(
                    f"agent {leaving[0]!r} left the episode at step {self._steps} while "
                    f"{[a for a in active if a not in leaving]} remain; the one-slot-per-agent VecEnv needs every "
                    f"agent until the episode ends: pass black_death=True to keep departed agents in their slots "
                    f"(zero observation and reward) until then"
                )
            self._departed.update(leaving)
        out_rewards = {a: float(rewards.get(a, 0.0)) if a in active else 0.0 for a in self.possible_agents}
        # at the end, an agent that left earlier (black_death) counts as terminated: its slot has nothing to bootstrap
        out_terms = {a: bool(over and (a not in active or terms.get(a, False))) for a in self.possible_agents}
        out_truncs = {a: bool(over and not out_terms[a]) for a in self.possible_agents}
        out_infos = {a: dict(infos.get(a) or {}) for a in self.possible_agents}
        if over:
            self.agents = []
        return self._observe(obs), out_rewards, out_terms, out_truncs, out_infos

    # ------------------------------------------------------------------ observations and actions
    def _local(self, agent: str, obs: dict) -> np.ndarray:
        if agent in self._departed or agent not in obs:
            return np.zeros(self._local_space.shape, dtype=self._local_space.dtype)
        raw_space = self._raw_obs_spaces[agent]
        value = obs[agent]["local"] if self._own_layout else obs[agent]
        if not isinstance(raw_space, spaces.Box):
            value = spaces.flatten(raw_space, value)
        value = np.asarray(value, dtype=self._local_space.dtype)
        if self._pad_space is not None:  # the agents' spaces differ: pad, then append the agent indicator
            padded = homogenize_ops.pad_to(value, self._pad_space.shape, 0)
            value = agent_indicator.change_observation(
                padded, self._pad_space, (self.possible_agents.index(agent), len(self.possible_agents))
            )
        return np.asarray(value, dtype=self._local_space.dtype)

    def _observe(self, obs: dict) -> dict[str, dict[str, np.ndarray]]:
        local = {a: self._local(a, obs) for a in self.possible_agents}
        if self.state_source == "own":  # each present agent keeps its own; a departed one gets the first's
            present = next(a for a in self.possible_agents if a in obs)
            state = np.asarray(obs[present]["state"], dtype=np.float32).ravel()
        elif self.state_source == "env":
            raw_state = self.env.state()
            state = np.asarray(spaces.flatten(self.env.state_space, raw_state), dtype=np.float32)  # type: ignore[attr-defined]
        else:
            state = np.concatenate([local[a].ravel() for a in self.possible_agents]).astype(np.float32)
        for agent, value in local.items():  # a NaN would surface as a torch error about logits, naming nothing
            if not np.all(np.isfinite(value)):
                raise ValueError(f"agent {agent!r} observes non-finite values at step {self._steps}: {value}")
        if not np.all(np.isfinite(state)):
            raise ValueError(f"the global state has non-finite values at step {self._steps}: {state}")
        if state.shape != (self.state_size,):
            raise ValueError(
                f"the global state has shape {state.shape}, expected ({self.state_size},) from the env's state_space"
            )
        out = {}
        for i, agent in enumerate(self.possible_agents):
            own = self.state_source == "own" and agent in obs  # the env's own, possibly agent-specific, state
            base = np.asarray(obs[agent]["state"], dtype=np.float32).ravel() if own else state
            agent_state = np.concatenate([base, self._one_hot[i]]) if self.agent_id else base.copy()
            out[agent] = {"local": local[agent], "state": agent_state}
        return out

    def _inner_action(self, agent: str, action: Any) -> Any:
        space = self._raw_act_spaces[agent]
        if space == self._act_space:
            return action
        if isinstance(space, spaces.Discrete):
            action = int(np.asarray(action).item())
        return homogenize_ops.dehomogenize_actions(
            space, np.asarray(action) if isinstance(space, spaces.Box) else action
        )

    def state(self) -> np.ndarray:
        """The global state (``obs["state"]`` without the agent one-hot)."""
        if self.state_source == "env":
            return np.asarray(spaces.flatten(self.env.state_space, self.env.state()), dtype=np.float32)  # type: ignore[attr-defined]
        raise NotImplementedError("state='concat': the global state is the agents' observations, in obs['state']")


def centralised_env_fn(
    env_fn: Callable[[], ParallelEnv], state: str = "auto", agent_id: bool = False, black_death: bool = False
) -> Callable[[], CentralisedObservations]:
    """A zero-argument builder of ``CentralisedObservations(env_fn(), ...)`` (picklable if ``env_fn`` is)."""
    if not callable(env_fn):
        raise TypeError(f"env_fn must be a zero-argument callable returning a PettingZoo ParallelEnv, got {env_fn!r}")
    check_choice("state", state, STATE_SOURCES)
    check_bool("agent_id", agent_id)
    check_bool("black_death", black_death)
    return _Builder(env_fn, state, agent_id, black_death)


class _Builder:
    """``centralised_env_fn``'s callable: a class, not a closure, so SuperSuit's worker processes can pickle it."""

    def __init__(self, env_fn: Callable[[], ParallelEnv], state: str, agent_id: bool, black_death: bool) -> None:
        self.env_fn, self.state, self.agent_id, self.black_death = env_fn, state, agent_id, black_death

    def __call__(self) -> CentralisedObservations:
        env = self.env_fn()
        return CentralisedObservations(env, state=self.state, agent_id=self.agent_id, black_death=self.black_death)


# ---------------------------------------------------------------------- spaces
def _has_state(env: ParallelEnv) -> bool:
    """Whether the env implements ``state()`` and has a ``state_space`` (PettingZoo's optional global state).

    Read on the unwrapped env: a PettingZoo wrapper forwards ``state()`` whether the env has one or not.
    """
    if getattr(env, "state_space", None) is None:
        return False
    return type(env.unwrapped).state is not ParallelEnv.state


def _has_own_layout(space: spaces.Space) -> bool:
    """Whether an observation space is already a ``Dict`` with ``Box`` entries ``"local"`` and ``"state"``."""
    if not isinstance(space, spaces.Dict) or set(space.spaces) != {"local", "state"}:
        return False
    return all(isinstance(space[key], spaces.Box) for key in ("local", "state"))


def _flat_box(space: spaces.Space) -> spaces.Box:
    if isinstance(space, spaces.Box):
        return space
    try:
        flat = spaces.flatten_space(space)
    except NotImplementedError as err:
        raise TypeError(f"observation space {space} cannot be flattened to a Box ({err})") from err
    if not isinstance(flat, spaces.Box):
        raise TypeError(f"observation space {space} does not flatten to a Box (got {flat})")
    return spaces.Box(flat.low, flat.high, flat.shape, np.float32)


def _local_space(raw: dict[str, spaces.Space]) -> tuple[spaces.Box, spaces.Box | None]:
    """The common ``"local"`` space, and the padded space before the indicator (``None``: the spaces are equal)."""
    boxes = {a: _flat_box(s) for a, s in raw.items()}
    first_agent, first = next(iter(boxes.items()))
    if all(box == first for box in boxes.values()):
        return first, None
    for agent, box in boxes.items():
        if len(box.shape) != len(first.shape) or box.dtype != first.dtype:
            raise TypeError(
                f"agent {agent!r} observes {raw[agent]}, which cannot be padded to the shape of {first_agent!r}'s "
                f"{raw[first_agent]} (padding needs the same number of dimensions and dtype)"
            )
        if len(box.shape) not in (1, 2, 3):
            raise TypeError(f"agent {agent!r} observes {raw[agent]}: an agent indicator needs a 1-, 2- or 3-d Box")
    padded = homogenize_ops.homogenize_spaces(list(boxes.values()))
    return agent_indicator.change_obs_space(padded, len(boxes)), padded


def _action_space(raw: dict[str, spaces.Space]) -> spaces.Space:
    """The common action space: the agents' own if all equal, else the padded ``Discrete`` or ``Box``."""
    items = list(raw.items())
    first_agent, first = items[0]
    if all(space == first for _, space in items):
        return first
    kind = type(first)
    for agent, space in items:
        if not isinstance(space, (spaces.Discrete, spaces.Box)) or type(space) is not kind:
            raise TypeError(
                f"agent {agent!r} acts in {space} and {first_agent!r} in {first}: one shared policy needs every "
                f"agent's action space to be Discrete, or every one a Box (of one dtype and number of dimensions)"
            )
        if isinstance(space, spaces.Box) and (space.dtype != first.dtype or len(space.shape) != len(first.shape or ())):
            raise TypeError(
                f"agent {agent!r} acts in {space} and {first_agent!r} in {first}: Box action spaces are padded only "
                f"with one dtype and number of dimensions"
            )
    return homogenize_ops.homogenize_spaces([space for _, space in items])
