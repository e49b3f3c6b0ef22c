"""Where :class:`~sb3_mprs.vec_env.UAVSearchVecEnv` lived before :mod:`sb3_mprs.vec_env` became a
package: a re-export, so that ``from sb3_mprs.batched_vec_env import UAVSearchVecEnv`` keeps working.

New code imports it from :mod:`sb3_mprs.vec_env` (``from sb3_mprs.vec_env import UAVSearchVecEnv``).
"""

from __future__ import annotations

from sb3_mprs.vec_env.batched import UAVSearchVecEnv

__all__ = ["UAVSearchVecEnv"]
