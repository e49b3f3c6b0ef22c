"""``SlotVecEnv``: what both backends of :func:`~sb3_mprs.make_vec_env` share, one slot per agent.

A slot VecEnv holds ``n_copies`` copies of a multi-agent env and gives every agent of every copy a
``VecEnv`` slot, so that one shared policy drives every agent (parameter sharing):

- slot ``copy * n_agents + i`` is agent ``possible_agents[i]`` of copy ``copy`` (:meth:`~SlotVecEnv.copy_index`,
  :meth:`~SlotVecEnv.copy_slots`);
- :meth:`~SlotVecEnv.seed` seeds copy ``i`` with ``seed + i`` at the next ``reset()`` (SB3's protocol); the
  first reset without a seed draws a fresh base seed, so the copies never start alike;
- ``get_attr`` / ``set_attr`` / ``env_method`` act on the env copies (once per copy: its slots share
  it), ``get_images`` renders one frame per copy, ``env_is_wrapped`` answers per slot.

A backend subclasses :class:`SlotVecEnv`, implements ``reset`` / ``step_async`` / ``step_wait`` and says
where its env copies are (:meth:`~SlotVecEnv._env_copies_for`, :meth:`~SlotVecEnv._wrapped_env`,
:meth:`~SlotVecEnv._close_envs`).  The backends: :class:`~sb3_mprs.vec_env.UAVSearchVecEnv` and
:class:`~sb3_mprs.vec_env.PettingZooVecEnv`.
"""

from __future__ import annotations

import abc
import time
import warnings
from collections.abc import Iterable, Sequence
from typing import Any, cast

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices

from sb3_mprs._validation import check_int

__all__ = ["SlotVecEnv"]

_MAX_SEED = 2**32 - 1


class SlotVecEnv(VecEnv):
    """SB3 ``VecEnv`` with one slot per agent of ``n_copies`` env copies (see the module docstring).

    :param n_copies: number of env copies (each contributes ``len(possible_agents)`` slots)
    :param possible_agents: agent names, in slot order within a copy
    :param observation_space: one agent's observation space (every agent's)
    :param action_space: one agent's action space (every agent's)
    :param num_cpus: processes the copies are spread over (1: this process)
    :param render_mode: the copies' render mode
    """

    def __init__(
        self,
        n_copies: int,
        possible_agents: Sequence[str],
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *,
        num_cpus: int = 1,
        render_mode: str | None = None,
    ) -> None:
        self.possible_agents: list[str] = list(possible_agents)
        """Agent names, in slot order within a copy."""
        self.n_agents = len(self.possible_agents)
        """Slots per env copy."""
        self.n_copies = n_copies
        """Number of env copies."""
        self.num_cpus = num_cpus
        """Processes the copies are spread over (1: all copies in this process)."""
        self.env_render_mode = render_mode
        """The copies' render mode (what ``get_attr("render_mode")`` returns for every slot)."""
        self._closed = False
        self._warned_per_slot = False  # env_is_wrapped(Monitor) warned that SB3 counts slot episodes
        self._seed_base: int | None = None
        self._was_reset = False
        self._t_start = time.time()
        super().__init__(n_copies * self.n_agents, observation_space, action_space)

    # ------------------------------------------------------------------ slots and copies
    def copy_index(self, slot: int) -> int:
        """The env copy that holds ``slot``."""
        if not 0 <= slot < self.num_envs:
            raise IndexError(f"slot must be in [0, {self.num_envs - 1}], got {slot}")
        return slot // self.n_agents

    def copy_slots(self, copies: Iterable[int]) -> np.ndarray:
        """The slots of ``copies``, copy after copy (``copy * n_agents + i`` for each agent ``i``)."""
        copies = np.asarray(list(copies), dtype=np.int64)
        return (copies[:, None] * self.n_agents + np.arange(self.n_agents)).reshape(-1)

    def _slots(self, indices: VecEnvIndices) -> list[int]:
        slots = [int(k) for k in self._get_indices(indices)]
        for k in slots:
            if not 0 <= k < self.num_envs:
                raise IndexError(f"slot indices must be in [0, {self.num_envs - 1}], got {k}")
        return slots

    def _copies_of(self, slots: Iterable[int]) -> list[int]:
        return sorted({k // self.n_agents for k in slots})

    # ------------------------------------------------------------------ seeding
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next ``reset()``: copy ``i`` gets ``seed + i`` (SB3's ``VecEnv.seed`` protocol).

        :param seed: base seed (a non-negative int), or ``None`` for a fresh random one
        :return: the seed of each slot (the seed of its copy)
        """
        base = _random_seed(self.n_copies) if seed is None else _check_seed(seed, self.n_copies)
        assert base is not None  # _check_seed returns None only for None, handled above
        self._seed_base = base
        self._seeds = [base + k // self.n_agents for k in range(self.num_envs)]
        return list(self._seeds)

    def _reset_seed(self) -> int | None:
        """The base seed of this reset: the one :meth:`seed` left, or a fresh one on the first reset."""
        seed = self._seed_base
        if seed is None and not self._was_reset:
            seed = _random_seed(self.n_copies)  # never start the copies from the same (unseeded) state
        return seed

    def _finish_reset(self, reset_infos: list[dict[str, Any]]) -> None:
        """Record a reset: its infos, the pending seeds and options used up."""
        self.reset_infos = reset_infos
        self._seed_base = None
        self._reset_seeds()
        self._reset_options()
        self._was_reset = True

    # ------------------------------------------------------------------ the env copies
    @abc.abstractmethod
    def _env_copies_for(self, method: str, name: str) -> Sequence[Any]:
        """The env copies ``method(name)`` acts on, in copy order; raise if this backend cannot reach them."""

    @abc.abstractmethod
    def _wrapped_env(self) -> Any:
        """The env whose wrapper chain :meth:`env_is_wrapped` reads (every copy has the same chain)."""

    @abc.abstractmethod
    def _close_envs(self) -> None:
        """Release the env copies (called once, by :meth:`close`)."""

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._close_envs()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute of the env copy behind each requested slot (one value per slot)."""
        slots = self._slots(indices)
        if attr_name == "render_mode":
            return [self.env_render_mode for _ in slots]
        envs = self._env_copies_for("get_attr", attr_name)
        return [_get_env_attr(envs[k // self.n_agents], attr_name) for k in slots]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute on the env copies behind the requested slots (once per copy: slots share it)."""
        envs = self._env_copies_for("set_attr", attr_name)
        for c in self._copies_of(self._slots(indices)):
            setattr(envs[c], attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call a method of the env copies behind the requested slots.

        The method runs once per copy (in copy order); its result is repeated for each requested slot of
        that copy, so the list has one entry per requested slot.
        """
        envs = self._env_copies_for("env_method", method_name)
        slots = self._slots(indices)
        results = {
            c: _get_env_attr(envs[c], method_name)(*method_args, **method_kwargs) for c in self._copies_of(slots)
        }
        return [results[k // self.n_agents] for k in slots]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """Per slot: whether the env copy is a ``wrapper_class`` or a wrapper chain holding one.

        SB3's gymnasium ``Monitor`` is never in a PettingZoo chain.  SB3's ``evaluate_policy`` (so
        ``EvalCallback``) and ``VecMonitor`` ask whether the env is monitored before they count episodes per
        slot; that question gets a one-time warning that they will report per-agent returns and count every
        team episode ``n_agents`` times, and what gives team episodes (:mod:`sb3_mprs.team_evaluation`).
        """
        from stable_baselines3.common.monitor import Monitor

        if wrapper_class is Monitor and not self._warned_per_slot:
            self._warned_per_slot = True
            warnings.warn(
                f"SB3's evaluate_policy, EvalCallback and VecMonitor count every slot of this VecEnv as an episode of "
                f"its own: each agent's return, every team episode counted {self.n_agents} times. For team episodes "
                f"use sb3_mprs.evaluate_policy and sb3_mprs.TeamEvalCallback (this VecEnv's info['episode'] records, "
                f"which rollout/ep_rew_mean reads, are already one per team episode)",
                UserWarning,
                stacklevel=2,
            )
        wrapped = _is_wrapped(self._wrapped_env(), wrapper_class)
        return [wrapped for _ in self._slots(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One RGB frame per env **copy** (not per slot: its agents share one world).

        Needs ``render_mode="rgb_array"``; otherwise warns and returns ``None`` per copy, as SB3's
        ``DummyVecEnv`` does.
        """
        envs = self._env_copies_for("get_images", "render")
        if self.env_render_mode != "rgb_array":
            warnings.warn(
                f"the env's render_mode is {self.env_render_mode!r}, not 'rgb_array': get_images() has no frames",
                stacklevel=2,
            )
            return [None for _ in envs]
        return [env.render() for env in envs]


# ---------------------------------------------------------------------- helpers
def _check_count(name: str, value: Any) -> int:
    """``value`` as an int >= 1 (``n_envs``, ``num_cpus``)."""
    return cast(int, check_int(name, value, 1))


def _check_seed(seed: Any, n_copies: int) -> int | None:
    """``seed`` as an int such that every copy's ``seed + i`` is a valid seed (``None`` passes)."""
    return check_int("seed", seed, 0, _MAX_SEED - (n_copies - 1), allow_none=True)


def _random_seed(n_copies: int) -> int:
    """A fresh base seed from the OS's entropy (no global generator), valid for ``n_copies`` copies."""
    return int(np.random.SeedSequence().generate_state(1, dtype=np.uint64)[0] % (_MAX_SEED - n_copies))


def _get_env_attr(env: Any, name: str) -> Any:
    """``env.name``, or ``env.unwrapped.name`` when the wrappers do not forward it."""
    try:
        return getattr(env, name)
    except AttributeError:
        inner = env.unwrapped
        if inner is env:
            raise
        return getattr(inner, name)


def _is_wrapped(env: Any, wrapper_class: type) -> bool:
    """Whether ``env`` or an env down its ``env`` / ``aec_env`` chain is a ``wrapper_class``."""
    seen: set[int] = set()
    while env is not None and id(env) not in seen:
        if isinstance(env, wrapper_class):
            return True
        seen.add(id(env))
        attrs = vars(env) if hasattr(env, "__dict__") else {}
        env = attrs.get("env", attrs.get("aec_env"))
    return False
