"""The search world: :class:`UAVSearchEnv` (a PettingZoo ``ParallelEnv``), its configuration, and the
batched engine behind it (:class:`SearchEngine`, :class:`BeliefTracker`)."""

from sb3_mprs.envs.config import HARD_WORLD, SCENARIOS, SearchConfig, hard_world, make_config
from sb3_mprs.envs.engine import SearchEngine
from sb3_mprs.envs.tracker import BeliefTracker
from sb3_mprs.envs.uav_search import UAVSearchEnv, parallel_env
from sb3_mprs.envs.uav_search_v0 import ENV_ID
from sb3_mprs.envs.uav_search_v0 import register as _register

_register()

__all__ = [
    "ENV_ID",
    "HARD_WORLD",
    "SCENARIOS",
    "BeliefTracker",
    "SearchConfig",
    "SearchEngine",
    "UAVSearchEnv",
    "hard_world",
    "make_config",
    "parallel_env",
]
