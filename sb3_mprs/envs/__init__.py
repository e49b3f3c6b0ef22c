"""The search world: :class:`UAVSearchEnv` (a PettingZoo ``ParallelEnv``) and its configuration."""

from sb3_mprs.envs.config import SCENARIOS, SearchConfig, make_config
from sb3_mprs.envs.uav_search import UAVSearchEnv, parallel_env
from sb3_mprs.envs.uav_search_v0 import ENV_ID
from sb3_mprs.envs.uav_search_v0 import register as _register

_register()

__all__ = ["ENV_ID", "SCENARIOS", "SearchConfig", "UAVSearchEnv", "make_config", "parallel_env"]
