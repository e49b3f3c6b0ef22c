"""The search world: :class:`UAVSearchEnv` (a PettingZoo ``ParallelEnv``) and its configuration."""

from sb3_mprs.envs.config import SCENARIOS, SearchConfig, make_config
from sb3_mprs.envs.uav_search import UAVSearchEnv, parallel_env

__all__ = ["SCENARIOS", "SearchConfig", "UAVSearchEnv", "make_config", "parallel_env"]
