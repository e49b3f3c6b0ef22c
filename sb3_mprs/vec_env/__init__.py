"""SB3 VecEnvs with one slot per agent: the search world's (two backends) and any PettingZoo env's.

:func:`make_vec_env` builds the search world's VecEnv with ``backend="batched"`` (the default:
:class:`~sb3_mprs.vec_env.UAVSearchVecEnv`, every copy stepped at once by one batched engine)
or ``backend="supersuit"`` (:class:`~sb3_mprs.vec_env.PettingZooVecEnv` over copies of
:class:`~sb3_mprs.envs.UAVSearchEnv`); both give the same episodes for the same seeds.  Given a
zero-argument callable returning any PettingZoo ``ParallelEnv``, it builds that env's VecEnv with the
``{"local", "state"}`` observation MAPPO's centralised critic reads
(:class:`~sb3_mprs.vec_env.centralise.CentralisedObservations`).  :func:`pettingzoo_to_vec_env` serves
any ``ParallelEnv`` through SuperSuit with its observations as they are (parameter-shared IPPO, plain SB3).

One module per job, as SB3's ``common/vec_env``:

- :mod:`sb3_mprs.vec_env.base`: :class:`~sb3_mprs.vec_env.SlotVecEnv`, the slot layout
  (``copy * n_agents + agent``), seeding and attribute access both backends share;
- :mod:`sb3_mprs.vec_env.batched`: the default backend, over :class:`~sb3_mprs.envs.engine.SearchEngine`;
- :mod:`sb3_mprs.vec_env.memory`: what ``n_envs`` copies hold, and the limit :func:`make_vec_env` applies;
- :mod:`sb3_mprs.vec_env.supersuit`: the SuperSuit path.  It is imported on first use of
  ``backend="supersuit"``, of a foreign env, of :func:`pettingzoo_to_vec_env` or of :class:`PettingZooVecEnv`
  (both importable from here), so the default backend runs without SuperSuit;
- :mod:`sb3_mprs.vec_env.centralise`: the ``{"local", "state"}`` observation (and padding, agent indicators,
  departed agents) for a foreign env; it imports SuperSuit's padding functions, on the same first use.

>>> venv = make_vec_env("2v3", n_envs=4, seed=0)           # 4 copies x 2 UAVs = 8 slots
>>> obs = venv.reset()                                      # {"local": (8, ...), "state": (8, ...)}
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from sb3_mprs._validation import check_choice
from sb3_mprs.envs.config import SearchConfig, make_config
from sb3_mprs.envs.uav_search import UAVSearchEnv
from sb3_mprs.vec_env.base import SlotVecEnv, _check_count
from sb3_mprs.vec_env.batched import UAVSearchVecEnv
from sb3_mprs.vec_env.memory import DEFAULT_MAX_MEMORY_BYTES, check_memory

if TYPE_CHECKING:
    from pettingzoo import ParallelEnv

    from sb3_mprs.vec_env.supersuit import PettingZooVecEnv, pettingzoo_to_vec_env

__all__ = ["BACKENDS", "PettingZooVecEnv", "SlotVecEnv", "UAVSearchVecEnv", "make_vec_env", "pettingzoo_to_vec_env"]

_SUPERSUIT = ("PettingZooVecEnv", "pettingzoo_to_vec_env")
"""The names served by :mod:`sb3_mprs.vec_env.supersuit`, imported (with SuperSuit) on first access."""

BACKENDS = ("batched", "supersuit")
"""The two ways :func:`make_vec_env` builds the VecEnv (see its docstring)."""


def make_vec_env(
    scenario_or_config: str | SearchConfig | Callable[[], ParallelEnv] = "4v6",
    n_envs: int = 8,
    seed: int | None = None,
    num_cpus: int = 1,
    *,
    render_mode: str | None = None,
    backend: str | None = None,
    max_memory_bytes: int | None = DEFAULT_MAX_MEMORY_BYTES,
    state: str = "auto",
    agent_id: bool = False,
    black_death: bool = False,
    **overrides: Any,
) -> UAVSearchVecEnv | PettingZooVecEnv:
    """SB3 ``VecEnv`` of ``n_envs`` copies of the search world, or of any PettingZoo env, one slot per agent.

    Two backends give the same VecEnv, step for step, for the same seeds (``tests/test_batched_vec_env.py``
    holds them identical):

    - ``"batched"`` (default): :class:`~sb3_mprs.vec_env.UAVSearchVecEnv`, every copy stepped at
      once by one :class:`~sb3_mprs.envs.engine.SearchEngine`, in this process;
    - ``"supersuit"``: :class:`~sb3_mprs.vec_env.PettingZooVecEnv`, copies of
      :class:`~sb3_mprs.envs.UAVSearchEnv` flattened by SuperSuit, optionally in ``num_cpus`` worker
      processes (the only backend that needs SuperSuit installed).

    >>> venv = make_vec_env("4v6", n_envs=8, seed=0, max_steps=100)   # 32 slots
    >>> venv = make_vec_env("4v6", critic_state="agent_id", local_obs="paper")   # the observation options

    **Any PettingZoo env.**  ``scenario_or_config`` may be a zero-argument callable returning a
    ``ParallelEnv`` (``render_mode`` and the env's options go there).  Its copies are flattened by SuperSuit
    (``backend="supersuit"``, the only one for a foreign env) and each agent observes ``{"local": its own
    observation, "state": the global state}`` (:class:`~sb3_mprs.vec_env.centralise.CentralisedObservations`:
    ``state`` says where the global state comes from, ``agent_id`` appends the agent's one-hot to it,
    ``black_death`` keeps agents that leave early in their slots; agents with different spaces are padded)::

        >>> from mpe2 import simple_spread_v4
        >>> venv = make_vec_env(lambda: simple_spread_v4.parallel_env(max_cycles=25), n_envs=8, seed=0)
        >>> model = MPRSPPO("MultiInputPolicy", venv, shaping="none").learn(100_000)   # MAPPO

    The search world's observation options are :class:`~sb3_mprs.envs.SearchConfig` fields, not arguments of this
    function: ``obs["state"]`` and ``obs["local"]`` are each agent's observation in the PettingZoo env
    itself, so both backends, :func:`sb3_mprs.evaluate`, the experiment runner (whose run ids hash the
    overrides) and an exported actor's metadata all see the same layout.

    :param scenario_or_config: a scenario name (``"2v3"``, ``"4v6"``, ``"6v9"``, ``"field"``), a config, or a
        zero-argument callable returning a PettingZoo ``ParallelEnv`` (a foreign env)
    :param n_envs: number of env copies; the VecEnv has ``n_envs * n_uavs`` slots
    :param seed: base seed: copy ``i`` is seeded with ``seed + i`` at the first reset (``None``: random)
    :param num_cpus: SuperSuit worker processes, in ``[1, n_envs]`` (1: no subprocess); the batched
        backend runs in one process and takes only 1
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``, passed to every copy (the search world only)
    :param backend: ``"batched"`` or ``"supersuit"``; ``None``: ``"batched"`` for the search world,
        ``"supersuit"`` for a foreign env
    :param max_memory_bytes: refuse ``n_envs`` copies that would hold more than this many bytes
        (:func:`~sb3_mprs.vec_env.memory.estimate_nbytes`: the worlds' arrays and the observations; for a foreign
        env, one copy's pickled size and its observations), before allocating any; default 4 GiB, ``None``: no limit
    :param state: a foreign env's ``obs["state"]``: ``"auto"`` (``env.state()`` if the env has a ``state_space``,
        else the agents' observations concatenated), ``"env"`` (``env.state()``, an error without one) or
        ``"concat"``; the search world's is the ``SearchConfig`` field ``critic_state``
    :param agent_id: a foreign env: append each agent's one-hot to its ``obs["state"]``
    :param black_death: a foreign env: an agent done before the others stays in its slot with a zero
        observation and reward until the episode ends (``False``: such an agent is an error naming it)
    :param overrides: :class:`~sb3_mprs.envs.SearchConfig` fields (the search world only)
    :return: a VecEnv whose ``config`` is the resolved config (``None`` for a foreign env)
    :raises ValueError: above ``max_memory_bytes``, with the estimate (and the other values out of range)
    :raises TypeError: a foreign env given search-world options, or search-world options given a foreign env
    """
    if _is_parallel_env(scenario_or_config):
        raise TypeError(
            f"make_vec_env builds its own copies of a foreign env: pass a zero-argument callable that makes one "
            f"(e.g. lambda: simple_spread_v4.parallel_env()), not the env itself ({type(scenario_or_config).__name__})"
        )
    if callable(scenario_or_config) and not isinstance(scenario_or_config, (str, SearchConfig)):
        return _foreign_vec_env(
            scenario_or_config,
            n_envs,
            seed,
            num_cpus,
            render_mode,
            backend,
            state,
            agent_id,
            black_death,
            overrides,
            max_memory_bytes,
        )
    for name, value, default in (
        ("state", state, "auto"),
        ("agent_id", agent_id, False),
        ("black_death", black_death, False),
    ):
        if value != default:
            raise TypeError(
                f"{name}={value!r} is an option of a foreign PettingZoo env (a callable); the search world's critic "
                f"state is the SearchConfig field critic_state ('global' or 'agent_id')"
            )
    backend = "batched" if backend is None else backend
    check_choice("backend", backend, BACKENDS)
    config = make_config(scenario_or_config, **overrides)
    check_memory(config, _check_count("n_envs", n_envs), max_memory_bytes)
    if backend == "batched":
        num_cpus = _check_count("num_cpus", num_cpus)
        if num_cpus != 1:
            raise ValueError(
                f"num_cpus must be 1 for backend='batched' (one process steps every copy at once), got "
                f"num_cpus={num_cpus}; pass backend='supersuit' for SuperSuit's worker processes"
            )
        return UAVSearchVecEnv(config, n_envs=n_envs, seed=seed, render_mode=render_mode)
    from sb3_mprs.vec_env.supersuit import PettingZooVecEnv

    env_fn = functools.partial(UAVSearchEnv, config, render_mode=render_mode)
    return PettingZooVecEnv(env_fn, n_envs=n_envs, num_cpus=num_cpus, seed=seed, config=config)


def _is_parallel_env(value: Any) -> bool:
    """Whether ``value`` is a PettingZoo ``ParallelEnv`` instance (PettingZoo imported only if it is loaded)."""
    import sys

    pettingzoo = sys.modules.get("pettingzoo")
    return pettingzoo is not None and isinstance(value, pettingzoo.ParallelEnv)


def _foreign_vec_env(
    env_fn: Callable[[], ParallelEnv],
    n_envs: int,
    seed: int | None,
    num_cpus: int,
    render_mode: str | None,
    backend: str | None,
    state: str,
    agent_id: bool,
    black_death: bool,
    overrides: dict[str, Any],
    max_memory_bytes: int | None,
) -> PettingZooVecEnv:
    """:func:`make_vec_env` for a callable returning a foreign ``ParallelEnv`` (its checks, then SuperSuit)."""
    if overrides:
        raise TypeError(
            f"{sorted(overrides)} are SearchConfig fields of the search world; a foreign env takes its options in "
            f"the callable that builds it"
        )
    if render_mode is not None:
        raise TypeError(
            f"render_mode={render_mode!r} goes into the callable that builds a foreign env, e.g. "
            f"lambda: simple_spread_v4.parallel_env(render_mode={render_mode!r})"
        )
    if backend not in (None, "supersuit"):
        raise ValueError(
            f"backend must be 'supersuit' (or None) for a foreign PettingZoo env, got {backend!r}; the batched "
            f"backend steps the search world's own engine"
        )
    from sb3_mprs.vec_env.centralise import centralised_env_fn
    from sb3_mprs.vec_env.supersuit import PettingZooVecEnv

    env_fn = centralised_env_fn(env_fn, state=state, agent_id=agent_id, black_death=black_death)
    return PettingZooVecEnv(env_fn, n_envs=n_envs, num_cpus=num_cpus, seed=seed, max_memory_bytes=max_memory_bytes)


def __getattr__(name: str) -> Any:
    if name not in _SUPERSUIT:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module("sb3_mprs.vec_env.supersuit"), name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    """The module's names, with the SuperSuit ones before their first import."""
    return sorted(set(globals()) | set(_SUPERSUIT))
