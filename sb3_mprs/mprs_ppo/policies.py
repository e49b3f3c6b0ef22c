"""Policy aliases of :class:`~sb3_mprs.MPRSPPO` (as in SB3's ``ppo/policies.py``)."""

from sb3_mprs.policies import CentralisedCriticPolicy

MlpPolicy = CentralisedCriticPolicy
MultiInputPolicy = CentralisedCriticPolicy
