"""Deployment: the actor alone (TorchScript / ONNX) and a bridge from a real flight to the search world.

- :func:`export_actor` / :func:`load_actor`: the actor of an :class:`~sb3_mprs.MPRSPPO` as a
  small ``local (B, L) -> logits (B, 5)`` module, written as TorchScript or ONNX;
- :class:`SearchMission`: the belief filter, UAV poses and policy observations of a real search
  in metres, with the env's exact math.
"""

from sb3_mprs.deploy.export import ExportedActor, LocalActor, argmax_actions, export_actor, load_actor
from sb3_mprs.deploy.mission import SearchMission, Waypoint

__all__ = [
    "ExportedActor",
    "LocalActor",
    "SearchMission",
    "Waypoint",
    "argmax_actions",
    "export_actor",
    "load_actor",
]
