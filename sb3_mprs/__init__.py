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
    from sb3_mprs.shaping import PRESETS, Potential, ShapingConfig
    from sb3_mprs.team_evaluation import TeamEvalCallback, evaluate_policy
    from sb3_mprs.vec_env import make_vec_env, pettingzoo_to_vec_env

from sb3_mprs._version import __version__

__all__ = [
    "MPRSPPO",
    "PRESETS",
    "SCENARIOS",
    "CentralisedCriticPolicy",
    "Potential",
    "SearchConfig",
    "ShapingConfig",
    "TeamEvalCallback",
    "UAVSearchEnv",
    "__version__",
    "evaluate",
    "evaluate_policy",
    "make_vec_env",
    "parallel_env",
    "pettingzoo_to_vec_env",
]

_LAZY = {
    "MPRSPPO": "sb3_mprs.mprs_ppo",
    "PRESETS": "sb3_mprs.shaping",
    "CentralisedCriticPolicy": "sb3_mprs.policies",
    "Potential": "sb3_mprs.shaping",
    "ShapingConfig": "sb3_mprs.shaping",
    "TeamEvalCallback": "sb3_mprs.team_evaluation",
    "evaluate": "sb3_mprs.evaluation",
    "evaluate_policy": "sb3_mprs.team_evaluation",
    "make_vec_env": "sb3_mprs.vec_env",
    "pettingzoo_to_vec_env": "sb3_mprs.vec_env",
}
"""Public name -> the module that defines it, imported on first access."""


__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__, globals())
