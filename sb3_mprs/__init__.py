"""sb3_mprs: MPRS-MAPPO (multi-potential-field fusion reward shaping MAPPO) for Stable-Baselines3."""

from sb3_mprs.envs import SCENARIOS, SearchConfig, UAVSearchEnv, parallel_env
from sb3_mprs.evaluation import evaluate
from sb3_mprs.mprs_ppo import MPRSPPO
from sb3_mprs.policies import CentralisedCriticPolicy
from sb3_mprs.shaping import PRESETS, ShapingConfig
from sb3_mprs.vec_env import make_vec_env

__version__ = "0.1.0"

__all__ = [
    "MPRSPPO",
    "PRESETS",
    "SCENARIOS",
    "CentralisedCriticPolicy",
    "SearchConfig",
    "ShapingConfig",
    "UAVSearchEnv",
    "__version__",
    "evaluate",
    "make_vec_env",
    "parallel_env",
]
