"""Heuristic baselines with SB3's ``predict``: lawnmower sweep, greedy belief planner, random, mixed teams."""

from sb3_mprs.baselines.heuristics import (
    GreedyBeliefPolicy,
    HeuristicPolicy,
    MixedTeamPolicy,
    RandomPolicy,
    ScanlinePolicy,
    strip_bounds,
)

__all__ = [
    "GreedyBeliefPolicy",
    "HeuristicPolicy",
    "MixedTeamPolicy",
    "RandomPolicy",
    "ScanlinePolicy",
    "strip_bounds",
]
