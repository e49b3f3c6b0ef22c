"""sb3_mprs: MPRS-MAPPO (multi-potential-field fusion reward shaping MAPPO) for Stable-Baselines3.

``import sb3_mprs`` loads the search world only (NumPy, SciPy, PettingZoo; it registers the env
with PettingZoo).  The other public names are imported on first access (PEP 562), so that the
torch-free parts -- the env, :mod:`sb3_mprs.rollout`, :mod:`sb3_mprs.deploy`'s ONNX actor and
flight bridge -- load without torch; ``sb3_mprs.MPRSPPO`` imports torch and Stable-Baselines3.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sb3_mprs._lazy import lazy_names
from sb3_mprs.envs import SCENARIOS, SearchConfig, UAVSearchEnv, parallel_env

if TYPE_CHECKING:
    from sb3_mprs.evaluation import evaluate
    from sb3_mprs.mprs_ppo import MPRSPPO
    from sb3_mprs.policies import CentralisedCriticPolicy
    from sb3_mprs.shaping import PRESETS, ShapingConfig
    from sb3_mprs.vec_env import make_vec_env

from sb3_mprs._version import __version__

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

_LAZY = {
    "MPRSPPO": "sb3_mprs.mprs_ppo",
    "PRESETS": "sb3_mprs.shaping",
    "CentralisedCriticPolicy": "sb3_mprs.policies",
    "ShapingConfig": "sb3_mprs.shaping",
    "evaluate": "sb3_mprs.evaluation",
    "make_vec_env": "sb3_mprs.vec_env",
}
"""Public name -> the module that defines it, imported on first access."""


__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__, globals())
