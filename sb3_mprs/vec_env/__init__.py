"""The search world's SB3 ``VecEnv``, one slot per UAV, with two backends; and any PettingZoo env's.

:func:`make_vec_env` builds the search world's VecEnv with ``backend="batched"`` (the default:
:class:`~sb3_mprs.vec_env.UAVSearchVecEnv`, every copy stepped at once by one batched engine)
or ``backend="supersuit"`` (:class:`~sb3_mprs.vec_env.PettingZooVecEnv` over copies of
:class:`~sb3_mprs.envs.UAVSearchEnv`); both give the same episodes for the same seeds.
:func:`pettingzoo_to_vec_env` serves any PettingZoo ``ParallelEnv`` through SuperSuit.

One module per job, as SB3's ``common/vec_env``:

- :mod:`sb3_mprs.vec_env.base`: :class:`~sb3_mprs.vec_env.SlotVecEnv`, the slot layout
  (``copy * n_agents + agent``), seeding and attribute access both backends share;
- :mod:`sb3_mprs.vec_env.batched`: the default backend, over :class:`~sb3_mprs.envs.engine.SearchEngine`;
- :mod:`sb3_mprs.vec_env.memory`: what ``n_envs`` copies hold, and the limit :func:`make_vec_env` applies;
- :mod:`sb3_mprs.vec_env.supersuit`: the SuperSuit path, the only module that imports SuperSuit.  It is
  imported on first use of ``backend="supersuit"``, :func:`pettingzoo_to_vec_env` or
  :class:`PettingZooVecEnv` (both importable from here), so the default backend runs without SuperSuit.

>>> venv = make_vec_env("2v3", n_envs=4, seed=0)           # 4 copies x 2 UAVs = 8 slots
>>> obs = venv.reset()                                      # {"local": (8, ...), "state": (8, ...)}
"""

from __future__ import annotations

import functools
import importlib
from typing import TYPE_CHECKING, Any

from sb3_mprs._validation import check_choice
from sb3_mprs.envs.config import SearchConfig, make_config
from sb3_mprs.envs.uav_search import UAVSearchEnv
from sb3_mprs.vec_env.base import SlotVecEnv, _check_count
from sb3_mprs.vec_env.batched import UAVSearchVecEnv
from sb3_mprs.vec_env.memory import DEFAULT_MAX_MEMORY_BYTES, check_memory

if TYPE_CHECKING:
    from sb3_mprs.vec_env.supersuit import PettingZooVecEnv, pettingzoo_to_vec_env

__all__ = ["BACKENDS", "PettingZooVecEnv", "SlotVecEnv", "UAVSearchVecEnv", "make_vec_env", "pettingzoo_to_vec_env"]

_SUPERSUIT = ("PettingZooVecEnv", "pettingzoo_to_vec_env")
"""The names served by :mod:`sb3_mprs.vec_env.supersuit`, imported (with SuperSuit) on first access."""

BACKENDS = ("batched", "supersuit")
"""The two ways :func:`make_vec_env` builds the VecEnv (see its docstring)."""


def make_vec_env(
    scenario_or_config: str | SearchConfig = "4v6",
    n_envs: int = 8,
    seed: int | None = None,
    num_cpus: int = 1,
    *,
    render_mode: str | None = None,
    backend: str = "batched",
    max_memory_bytes: int | None = DEFAULT_MAX_MEMORY_BYTES,
    **overrides: Any,
) -> UAVSearchVecEnv | PettingZooVecEnv:
    """SB3 ``VecEnv`` of ``n_envs`` copies of the search world, one slot per UAV.

    Two backends give the same VecEnv, step for step, for the same seeds (``tests/test_batched_vec_env.py``
    holds them identical):

    - ``"batched"`` (default): :class:`~sb3_mprs.vec_env.UAVSearchVecEnv`, every copy stepped at
      once by one :class:`~sb3_mprs.envs.engine.SearchEngine`, in this process;
    - ``"supersuit"``: :class:`~sb3_mprs.vec_env.PettingZooVecEnv`, copies of
      :class:`~sb3_mprs.envs.UAVSearchEnv` flattened by SuperSuit, optionally in ``num_cpus`` worker
      processes (the only backend that needs SuperSuit installed).

    >>> venv = make_vec_env("4v6", n_envs=8, seed=0, max_steps=100)   # 32 slots
    >>> venv = make_vec_env("4v6", critic_state="agent_id", local_obs="paper")   # the observation options

    The observation options are :class:`~sb3_mprs.envs.SearchConfig` fields, not arguments of this
    function: ``obs["state"]`` and ``obs["local"]`` are each agent's observation in the PettingZoo env
    itself, so both backends, :func:`sb3_mprs.evaluate`, the experiment runner (whose run ids hash the
    overrides) and an exported actor's metadata all see the same layout.

    :param scenario_or_config: a scenario name (``"2v3"``, ``"4v6"``, ``"6v9"``, ``"field"``) or a config
    :param n_envs: number of env copies; the VecEnv has ``n_envs * n_uavs`` slots
    :param seed: base seed: copy ``i`` is seeded with ``seed + i`` at the first reset (``None``: random)
    :param num_cpus: SuperSuit worker processes, in ``[1, n_envs]`` (1: no subprocess); the batched
        backend runs in one process and takes only 1
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``, passed to every copy
    :param backend: ``"batched"`` or ``"supersuit"``
    :param max_memory_bytes: refuse ``n_envs`` copies that would hold more than this many bytes
        (:func:`~sb3_mprs.vec_env.memory.estimate_nbytes`: the worlds' arrays and the observations), before
        allocating any; default 4 GiB, ``None``: no limit
    :param overrides: :class:`~sb3_mprs.envs.SearchConfig` fields
    :return: a VecEnv whose ``config`` is the resolved config
    :raises ValueError: above ``max_memory_bytes``, with the estimate (and the other values out of range)
    """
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


def __getattr__(name: str) -> Any:
    if name not in _SUPERSUIT:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module("sb3_mprs.vec_env.supersuit"), name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    """The module's names, with the SuperSuit ones before their first import."""
    return sorted(set(globals()) | set(_SUPERSUIT))
