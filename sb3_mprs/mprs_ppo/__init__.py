from sb3_mprs.mprs_ppo.mprs_ppo import MPRSPPO
from sb3_mprs.mprs_ppo.policies import MlpPolicy

__all__ = ["MPRSPPO", "MlpPolicy"]
