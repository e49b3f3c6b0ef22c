"""The algorithm: :class:`~sb3_mprs.MPRSPPO` (``mprs_ppo``), its policy aliases (``policies``), the checks of its
arguments (``arguments``), its warm start (``warm_start``) and its model files (``saving``).

``MPRSPPO`` and ``MlpPolicy`` are imported on first access (PEP 562), so that the torch-free modules
(:mod:`~sb3_mprs.mprs_ppo.arguments`, which the command line checks ``--algo`` with before it loads torch)
import without torch and Stable-Baselines3.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sb3_mprs._lazy import lazy_names

if TYPE_CHECKING:
    from sb3_mprs.mprs_ppo.mprs_ppo import MPRSPPO
    from sb3_mprs.mprs_ppo.policies import MlpPolicy

__all__ = ["MPRSPPO", "MlpPolicy"]

__getattr__, __dir__ = lazy_names(
    __name__, {"MPRSPPO": "sb3_mprs.mprs_ppo.mprs_ppo", "MlpPolicy": "sb3_mprs.mprs_ppo.policies"}, __all__, globals()
)
