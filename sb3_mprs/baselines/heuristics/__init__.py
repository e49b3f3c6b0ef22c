"""Hand-written search policies with Stable-Baselines3's ``predict`` signature.

Every policy here acts like a trained SB3 model at execution time::

    policy = GreedyBeliefPolicy("4v6")
    actions, _ = policy.predict(obs)          # obs: {"local": (B, L)} or a bare (B, L) / (L,) array

and reads only the UAV's own local observation (``obs["local"]``, decoded with
:class:`~sb3_mprs.envs.state.LocalLayout`): its cell, heading and index, the teammates' cells and
the fused coverage map ``C(g) = sum_j b_j(g)``.  It never reads ``obs["state"]`` or the env.  A
batch may mix UAVs and env copies: every row is decided on its own.  (The one exception to all
this is the privileged ceiling :class:`~sb3_mprs.baselines.oracle.OraclePolicy`, which is handed
the env and reads the true target positions.)

All of them are stateless: the action is a function of the observation alone (the ``state``
argument of :meth:`~sb3_mprs.baselines.heuristics.base.HeuristicPolicy.predict` is returned
unchanged, as SB3 does for a non-recurrent policy), so an evaluation loop needs nothing but ``predict``.

One module per planner family, over the shared parts:

- :mod:`~sb3_mprs.baselines.heuristics.base`: :class:`~sb3_mprs.baselines.heuristics.base.HeuristicPolicy`,
  the scenario, the observation parsing and ``predict``;
- :mod:`~sb3_mprs.baselines.heuristics.state_graph`: the UAV state graph and the *kinematic distance*
  Scanline and the greedy planner steer with;
- :mod:`~sb3_mprs.baselines.heuristics.scanline`: the paper's Scanline, a fixed coverage sweep (concentric
  rings by default, the legacy one-cell rows on request);
- :mod:`~sb3_mprs.baselines.heuristics.rings`: the rings' geometry and how they are shared out over the UAVs;
- :mod:`~sb3_mprs.baselines.heuristics.greedy`: the greedy belief planner;
- :mod:`~sb3_mprs.baselines.heuristics.random_teams`: random UAVs and mixed teams.

Every name below is importable from here (and the policies from :mod:`sb3_mprs.baselines`).
"""

from sb3_mprs.baselines.heuristics.base import HeuristicPolicy
from sb3_mprs.baselines.heuristics.greedy import GreedyBeliefPolicy
from sb3_mprs.baselines.heuristics.random_teams import MixedTeamPolicy, RandomPolicy
from sb3_mprs.baselines.heuristics.scanline import ScanlinePolicy, strip_bounds
from sb3_mprs.baselines.heuristics.state_graph import distance_to_states, transition_table

__all__ = [
    "GreedyBeliefPolicy",
    "HeuristicPolicy",
    "MixedTeamPolicy",
    "RandomPolicy",
    "ScanlinePolicy",
    "distance_to_states",
    "strip_bounds",
    "transition_table",
]
