"""``PettingZooVecEnv``: any PettingZoo ``ParallelEnv`` -> SuperSuit -> Stable-Baselines3 ``VecEnv``.

The ``backend="supersuit"`` path of :func:`~sb3_mprs.make_vec_env` and the whole of
:func:`~sb3_mprs.vec_env.pettingzoo_to_vec_env`: SuperSuit flattens ``n_envs`` copies of a ParallelEnv
into one slot per agent (``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``, in one process or
``num_cpus``), and :class:`~sb3_mprs.vec_env.PettingZooVecEnv`, a :class:`~sb3_mprs.vec_env.SlotVecEnv`,
serves them to SB3 in place of SuperSuit's own adaptor, fixing what that adaptor gets wrong for SB3
(seeding, truncation, dones dtype, shared infos, the VecEnv methods, per-team episode statistics): the
notes are on the env page, "SuperSuit and SB3" (``docs/env.md``), and each fix has a test in
``tests/test_vec_env.py``.

This is the only module that imports SuperSuit; :mod:`sb3_mprs.vec_env` imports it on first use.
Like SuperSuit, it needs every agent present until the episode ends and all agents ending together.

>>> from mpe2 import simple_spread_v4
>>> venv = pettingzoo_to_vec_env(lambda: simple_spread_v4.parallel_env(max_cycles=25), n_envs=4, seed=0)
>>> obs = venv.reset()                                      # 4 copies x 3 agents = 12 slots
"""

from __future__ import annotations

import copy as copy_lib
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.vec_env.base import SlotVecEnv, _check_count, _check_seed, _get_env_attr

try:
    import supersuit
    from supersuit.vector import ConcatVecEnv, ProcConcatVec
    from supersuit.vector.multiproc_vec import decompress_info, numpy_deepcopy
except ImportError as err:  # the default backend does not need it: say so only when this path is asked for
    raise ImportError(
        f"the SuperSuit path (make_vec_env(..., backend='supersuit'), pettingzoo_to_vec_env) needs SuperSuit, "
        f"which failed to import ({err}); install it with pip install 'supersuit>=3.9,<4', or use the default "
        f"backend='batched', which does not need it"
    ) from err

__all__ = ["PettingZooVecEnv", "pettingzoo_to_vec_env"]


class _FinalObsGuard(BaseParallelWrapper):
    """Thin PettingZoo wrapper between the user's env and SuperSuit's ``MarkovVectorEnv``.

    It gives every agent its own info dict (``MarkovVectorEnv`` writes ``terminal_observation`` into
    ``infos[agent]``) and, on the step that ends the episode, returns deep copies of the observations:
    ``MarkovVectorEnv`` stores those objects as ``terminal_observation`` and then auto-resets the env,
    which must not be able to overwrite them.
    """

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        agents = list(dict.fromkeys([*obs, *infos]))
        infos = {agent: dict(infos.get(agent) or {}) for agent in agents}
        if terms and all(terms.get(a, False) or truncs.get(a, False) for a in terms):
            obs = {agent: _copy_obs(o) for agent, o in obs.items()}
        return obs, rewards, terms, truncs, infos


class PettingZooVecEnv(SlotVecEnv):
    """SB3 ``VecEnv`` over SuperSuit's flattening of a PettingZoo ``ParallelEnv`` (see the module docstring).

    Slot ``copy * n_agents + i`` is agent ``possible_agents[i]`` of env copy ``copy``.  Episodes end for
    all slots of a copy at once and the copy resets itself (SuperSuit's auto-reset); a done slot's info
    holds ``terminal_observation`` and ``TimeLimit.truncated``, and the copy's first slot holds the team's
    ``episode`` record (and the env's ``search`` metrics, if any).

    With ``num_cpus > 1`` the copies live in SuperSuit's worker processes, whose loop knows only
    reset/step/render/close/env_is_wrapped: ``get_attr`` (but for ``render_mode``), ``set_attr``,
    ``env_method``, ``get_images`` and :attr:`env_copies` raise a ``NotImplementedError`` naming the
    attribute; ``has_attr`` and ``env_is_wrapped`` read :attr:`template`, of which the copies are clones.

    :param env_fn: builds one ParallelEnv; called once here, the copies are cloudpickled from that env
    :param n_envs: number of env copies (each contributes ``n_agents`` slots)
    :param num_cpus: SuperSuit worker processes (1: everything in this process); SuperSuit gives each
        process ``ceil(n_envs / num_cpus)`` consecutive copies, so fewer processes may start
    :param seed: if given, the first :meth:`reset` seeds copy ``i`` with ``seed + i`` (as :meth:`seed`)
    :param config: the :class:`~sb3_mprs.envs.SearchConfig` behind ``env_fn``, exposed as :attr:`config`
    :param max_memory_bytes: refuse ``n_envs`` copies whose estimate (one copy's pickled size, SuperSuit's clones
        being pickled copies of :attr:`template`, plus its agents' observations) is above it; ``None``: no limit
    """

    def __init__(
        self,
        env_fn: Callable[[], ParallelEnv],
        n_envs: int = 8,
        num_cpus: int = 1,
        seed: int | None = None,
        config: SearchConfig | None = None,
        max_memory_bytes: int | None = None,
    ) -> None:
        if not callable(env_fn):
            raise TypeError(f"env_fn must be a callable returning a PettingZoo ParallelEnv, got {env_fn!r}")
        n_envs = _check_count("n_envs", n_envs)
        num_cpus = _check_count("num_cpus", num_cpus)
        if num_cpus > n_envs:
            raise ValueError(
                f"num_cpus must be in [1, n_envs={n_envs}] (each process holds at least one env copy), "
                f"got num_cpus={num_cpus}"
            )
        seed = _check_seed(seed, n_envs)
        template = env_fn()
        if not isinstance(template, ParallelEnv):
            raise TypeError(
                f"env_fn must return a PettingZoo ParallelEnv, got {type(template).__name__}; convert an "
                f"AEC env with pettingzoo.utils.conversions.aec_to_parallel"
            )
        agents = list(getattr(template, "possible_agents", None) or [])
        if not agents:
            raise ValueError("the env returned by env_fn must have a non-empty possible_agents list")
        obs_space, act_space = template.observation_space(agents[0]), template.action_space(agents[0])
        for agent in agents[1:]:
            if template.observation_space(agent) != obs_space or template.action_space(agent) != act_space:
                raise ValueError(
                    f"every agent must have the same observation and action spaces for parameter sharing; "
                    f"{agent!r} differs from {agents[0]!r} (pad them with supersuit.pad_observations_v0 / "
                    f"pad_action_space_v0)"
                )
        _check_copies_fit(template, agents, n_envs, max_memory_bytes)
        self.template = template
        """The env built by ``env_fn`` in this process (never stepped; the copies are clones of it)."""
        self.config = config
        """The :class:`~sb3_mprs.envs.SearchConfig` of the copies (``None`` for a generic env)."""
        self.state_size: int | None = getattr(template, "state_size", None) if config is None else None
        """Width of the global state at the front of ``obs["state"]`` (a foreign env's
        :class:`~sb3_mprs.vec_env.centralise.CentralisedObservations`; ``None``: not known, or the search world,
        whose :class:`~sb3_mprs.envs.state.StateLayout` knows it)."""
        markov = supersuit.pettingzoo_env_to_vec_env_v1(_FinalObsGuard(template))
        self.venv: ConcatVecEnv | ProcConcatVec = supersuit.concat_vec_envs_v1(
            markov, n_envs, num_cpus=num_cpus, base_class="gymnasium"
        )
        render_mode = getattr(template, "render_mode", None)
        super().__init__(n_envs, agents, obs_space, act_space, num_cpus=num_cpus, render_mode=render_mode)
        self._ep_returns = np.zeros(n_envs, dtype=np.float64)
        self._ep_lengths = np.zeros(n_envs, dtype=np.int64)
        self._warned_no_terminal_obs = False
        if seed is not None:
            self.seed(seed)

    # ------------------------------------------------------------------ reset
    def reset(self) -> VecEnvObs:
        """Reset every copy (with the seeds of :meth:`seed`, if pending) and return the observations.

        The options of :meth:`set_options` for slot 0 are passed to every copy (SuperSuit passes one
        ``options`` to all).  Reset infos are in :attr:`reset_infos`.
        """
        seed = self._reset_seed()
        options = self._options[0] or None
        if isinstance(self.venv, ProcConcatVec):
            obs, infos = self._reset_processes(seed, options)
        else:
            obs, infos = self.venv.reset(seed=seed, options=options)
        self._finish_reset([dict(info) for info in infos])
        self._ep_returns[:] = 0.0
        self._ep_lengths[:] = 0
        return obs

    def _reset_processes(self, seed: int | None, options: dict | None) -> tuple[VecEnvObs, list[dict]]:
        # ProcConcatVec.reset(seed) sends seed + p to process p, whose ConcatVecEnv seeds its copy j with
        # seed + p + j: overlapping seeds.  Send each process the seed of its first copy instead.
        venv = self.venv
        for p, pipe in enumerate(venv.pipes):
            first_copy = venv.idx_starts[p] // self.n_agents
            pipe.send(("reset", (None if seed is None else seed + first_copy, options)))
        compressed = venv._receive_info()
        infos = decompress_info(self.num_envs, venv.idx_starts, compressed)
        return numpy_deepcopy(venv.observations_buffers), infos

    # ------------------------------------------------------------------ stepping
    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(np.asarray(actions))

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, terms, truncs, raw_infos = self.venv.step_wait()
        terms = np.asarray(terms, dtype=bool)
        truncs = np.asarray(truncs, dtype=bool)
        dones = terms | truncs
        rewards = np.asarray(rewards, dtype=np.float32).copy()
        infos = [dict(info) for info in raw_infos]
        n = self.n_agents
        self._ep_returns += rewards.reshape(self.n_copies, n).sum(axis=1, dtype=np.float64)
        self._ep_lengths += 1
        done_copies = dones.reshape(self.n_copies, n)
        for c in np.flatnonzero(done_copies.any(axis=1)):
            if not done_copies[c].all():
                raise RuntimeError(
                    f"env copy {c}: only agents {np.flatnonzero(done_copies[c]).tolist()} are done; every "
                    f"agent must stay until the episode ends and all must end together"
                )
            self._finish_episode(int(c), infos, terms, truncs)
        return obs, rewards, dones, infos

    def _finish_episode(self, c: int, infos: list[dict], terms: np.ndarray, truncs: np.ndarray) -> None:
        slots = self.copy_slots([c]).tolist()
        search = None
        for k in slots:
            info = infos[k]
            info["TimeLimit.truncated"] = bool(truncs[k] and not terms[k])
            if "terminal_observation" not in info and not self._warned_no_terminal_obs:
                self._warned_no_terminal_obs = True
                warnings.warn(
                    f"the env returned no observation for {self.possible_agents[k - slots[0]]!r} on the step "
                    f"that ended the episode: info['terminal_observation'] is missing, so SB3 will not "
                    f"bootstrap there",
                    stacklevel=3,
                )
            found = info.pop("search", None)
            if search is None:
                search = found
        leader = infos[slots[0]]
        if search is not None:
            leader["search"] = search
        if isinstance(search, dict) and "global_return" in search:
            team_return = float(search["global_return"])
        else:
            team_return = float(self._ep_returns[c])
        leader["episode"] = {
            "r": team_return,
            "l": int(self._ep_lengths[c]),
            "t": round(time.time() - self._t_start, 6),
        }
        self._ep_returns[c] = 0.0
        self._ep_lengths[c] = 0

    # ------------------------------------------------------------------ the env copies
    @property
    def env_copies(self) -> list[ParallelEnv]:
        """The PettingZoo env copies (the objects ``env_fn`` returned), ``num_cpus=1`` only."""
        if not isinstance(self.venv, ConcatVecEnv):
            raise NotImplementedError(
                f"env_copies needs num_cpus=1: the env copies live in SuperSuit's worker processes "
                f"(num_cpus={self.num_cpus})"
            )
        return [markov.par_env.env for markov in self.venv.vec_envs]

    def has_attr(self, attr_name: str) -> bool:
        """Whether the env copies have ``attr_name`` (``num_cpus > 1``: whether :attr:`template` has it)."""
        if isinstance(self.venv, ConcatVecEnv):
            return super().has_attr(attr_name)
        try:
            _get_env_attr(self.template, attr_name)
        except AttributeError:
            return False
        return True

    def _env_copies_for(self, method: str, name: str) -> list[ParallelEnv]:
        if isinstance(self.venv, ConcatVecEnv):
            return self.env_copies
        raise NotImplementedError(
            f"{method}({name!r}) needs num_cpus=1: with num_cpus={self.num_cpus} the env copies live in "
            f"SuperSuit's worker processes, whose loop only handles reset/step/render/close/env_is_wrapped; "
            f"build the VecEnv with num_cpus=1 to reach the copies"
        )

    def _wrapped_env(self) -> ParallelEnv:
        return self.template

    def _close_envs(self) -> None:
        self.venv.close()
        self.template.close()


def pettingzoo_to_vec_env(
    env_fn: Callable[[], ParallelEnv],
    n_envs: int = 8,
    num_cpus: int = 1,
    seed: int | None = None,
    max_memory_bytes: int | None = 4 * 1024**3,
) -> PettingZooVecEnv:
    """SB3 ``VecEnv`` with one slot per agent over ``n_envs`` copies of any PettingZoo ``ParallelEnv``.

    The env's agents must all stay until the episode ends (e.g. ``mpe2.simple_spread_v4.parallel_env()``)
    and share one observation and one action space.

    >>> from mpe2 import simple_spread_v4
    >>> venv = pettingzoo_to_vec_env(lambda: simple_spread_v4.parallel_env(max_cycles=25), n_envs=4, seed=0)

    :param env_fn: builds the env (``render_mode`` goes here)
    :param n_envs: number of env copies; the VecEnv has ``n_envs * n_agents`` slots
    :param num_cpus: SuperSuit worker processes, in ``[1, n_envs]`` (1: no subprocess)
    :param seed: base seed: copy ``i`` is seeded with ``seed + i`` at the first reset (``None``: random)
    :param max_memory_bytes: refuse copies estimated above this many bytes (4 GiB; ``None``: no limit)
    :return: a :class:`PettingZooVecEnv` (``config`` is ``None``)
    """
    return PettingZooVecEnv(env_fn, n_envs=n_envs, num_cpus=num_cpus, seed=seed, max_memory_bytes=max_memory_bytes)


# ---------------------------------------------------------------------- helpers
def _check_copies_fit(template: ParallelEnv, agents: list[str], n_envs: int, max_memory_bytes: int | None) -> None:
    """``ValueError`` when ``n_envs`` copies of ``template`` would take more than ``max_memory_bytes`` (an estimate)."""
    if max_memory_bytes is None:
        return
    import cloudpickle
    from gymnasium import spaces

    try:
        one = len(cloudpickle.dumps(template))
    except Exception:  # noqa: BLE001 - an env that does not pickle: SuperSuit says so when it clones it
        return
    obs = sum(int(spaces.flatdim(template.observation_space(a))) * 4 for a in agents)
    total = n_envs * (one + obs)
    if total > max_memory_bytes:
        from sb3_mprs.vec_env.memory import format_bytes

        raise ValueError(
            f"n_envs={n_envs} copies of this env would hold about {format_bytes(total)} ({format_bytes(one + obs)} a "
            f"copy, its pickled size and observations), above max_memory_bytes={max_memory_bytes} "
            f"({format_bytes(max_memory_bytes)}); use at most {max(1, max_memory_bytes // (one + obs))} copies, or "
            f"pass max_memory_bytes=<bytes> (None: no limit)"
        )


def _copy_obs(obs: Any) -> Any:
    if isinstance(obs, dict):
        return {key: _copy_obs(value) for key, value in obs.items()}
    if isinstance(obs, tuple):
        return tuple(_copy_obs(value) for value in obs)
    if isinstance(obs, np.ndarray):
        return obs.copy()
    return copy_lib.deepcopy(obs)
