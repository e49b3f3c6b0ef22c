"""PettingZoo entry points for the search world: ``env``, ``raw_env``, ``parallel_env`` and registry ids.

PettingZoo exposes an environment as a versioned module with these three constructors (e.g.
``pettingzoo.mpe.simple_spread_v3``), and since 1.27 through its registry as well; importing
``sb3_mprs`` registers both::

    import pettingzoo, sb3_mprs
    par = pettingzoo.make("parallel", "sb3_mprs/UAVSearch-v0", scenario_or_config="2v3")
    aec = pettingzoo.make("aec", "sb3_mprs/UAVSearch-v0", max_cycles=100)   # max_cycles -> max_steps

    from sb3_mprs.envs import uav_search_v0
    par = uav_search_v0.parallel_env("4v6")
    aec = uav_search_v0.env("4v6")          # AEC env with PettingZoo's standard wrappers
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec

from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.uav_search import UAVSearchEnv
from sb3_mprs.envs.uav_search import parallel_env as _parallel_env

__all__ = ["ENV_ID", "UAVSearchEnv", "env", "parallel_env", "raw_env", "register"]

ENV_ID = "sb3_mprs/UAVSearch-v0"


def parallel_env(
    scenario_or_config: str | SearchConfig = "4v6",
    render_mode: str | None = None,
    max_cycles: int | None = None,
    **overrides: Any,
) -> UAVSearchEnv:
    """:func:`sb3_mprs.envs.parallel_env`; PettingZoo's ``max_cycles`` is accepted as ``max_steps``."""
    if max_cycles is not None:
        overrides["max_steps"] = max_cycles
    return _parallel_env(scenario_or_config, render_mode=render_mode, **overrides)


def raw_env(scenario_or_config: str | SearchConfig = "4v6", render_mode: str | None = None, **kwargs: Any):
    """The AEC version of :func:`parallel_env`, without wrappers."""
    return parallel_to_aec(parallel_env(scenario_or_config, render_mode=render_mode, **kwargs))


def env(scenario_or_config: str | SearchConfig = "4v6", render_mode: str | None = None, **kwargs: Any):
    """The AEC version with PettingZoo's standard wrappers (action checks, order enforcing)."""
    aec = raw_env(scenario_or_config, render_mode=render_mode, **kwargs)
    aec = wrappers.AssertOutOfBoundsWrapper(aec)
    return wrappers.OrderEnforcingWrapper(aec)


def register() -> bool:
    """Register :data:`ENV_ID` in PettingZoo's registries (PettingZoo >= 1.27); returns whether it could."""
    try:
        from pettingzoo import parallel_registry
        from pettingzoo import register as pz_register
    except ImportError:  # PettingZoo < 1.27 has no registry; the module constructors still work
        return False
    if ENV_ID not in parallel_registry:
        pz_register("parallel", ENV_ID, entry_point=f"{__name__}:parallel_env")
        pz_register("aec", ENV_ID, entry_point=f"{__name__}:env")
    return True
