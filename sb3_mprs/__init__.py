"""sb3_mprs: MPRS-MAPPO (multi-potential-field fusion reward shaping MAPPO) for Stable-Baselines3."""

from sb3_mprs.envs import SCENARIOS, SearchConfig, UAVSearchEnv, parallel_env

__version__ = "0.1.0"

__all__ = ["SCENARIOS", "SearchConfig", "UAVSearchEnv", "__version__", "parallel_env"]
