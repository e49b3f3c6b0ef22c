"""PettingZoo-style entry points for the search world (``env``, ``raw_env``, ``parallel_env``).

PettingZoo registers an environment as a versioned module exposing these three constructors
(e.g. ``pettingzoo.mpe.simple_spread_v3``); this is that module for ``UAVSearchEnv``::

    from sb3_mprs.envs import uav_search_v0
    par = uav_search_v0.parallel_env("4v6")     # ParallelEnv
    aec = uav_search_v0.env("4v6")              # AEC env with PettingZoo's standard wrappers
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec

from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.uav_search import UAVSearchEnv
from sb3_mprs.envs.uav_search import parallel_env as parallel_env

__all__ = ["UAVSearchEnv", "env", "parallel_env", "raw_env"]


def raw_env(scenario_or_config: str | SearchConfig = "4v6", render_mode: str | None = None, **overrides: Any):
    """The AEC version of :func:`parallel_env`, without wrappers."""
    return parallel_to_aec(parallel_env(scenario_or_config, render_mode=render_mode, **overrides))


def env(scenario_or_config: str | SearchConfig = "4v6", render_mode: str | None = None, **overrides: Any):
    """The AEC version with PettingZoo's standard wrappers (action checks, order enforcing)."""
    aec = raw_env(scenario_or_config, render_mode=render_mode, **overrides)
    aec = wrappers.AssertOutOfBoundsWrapper(aec)
    return wrappers.OrderEnforcingWrapper(aec)
