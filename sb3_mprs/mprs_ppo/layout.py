"""The extractor layout in the policy's keyword arguments, filled from the env's ``SearchConfig`` (``MPRSPPO``'s
``features_extractor="map"`` and ``action_prior``)."""

from __future__ import annotations

from typing import Any

from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.kinematics import N_ACTIONS
from sb3_mprs.envs.state import LocalLayout


def layout_kwargs(
    policy_kwargs: dict[str, Any],
    extractor: type,
    name: str,
    action_prior: float,
    config: SearchConfig | None,
) -> None:
    """Fill the policy's extractor layout (maps, UAV cell, prior block) from the env's ``SearchConfig``.

    Keys the user set in ``policy_kwargs`` win; without a ``SearchConfig`` (a foreign env, or a model being
    loaded) nothing is filled and the policy's own checks name what is missing.
    """
    policy_kwargs.setdefault("features_extractor_class", extractor)
    kwargs = dict(policy_kwargs.get("features_extractor_kwargs") or {})
    if config is not None:
        layout = LocalLayout.from_config(config)
        blocks = layout.blocks
        if name == "map":
            maps = blocks["beliefs"] if layout.kind == "paper" else blocks["coverage"]
            kwargs.setdefault("map_block", (maps.start, maps.stop))
            kwargs.setdefault("grid_size", config.grid_size)
            kwargs.setdefault("position", (blocks["position"].start, blocks["position"].start + 1))
        if action_prior:
            if "lookahead" not in blocks:
                raise ValueError(
                    f"action_prior={action_prior!r} reads the lookahead block of the rich local observation; this "
                    f"env has local_obs={config.local_obs!r} (no lookahead). Use action_prior=0 or local_obs='rich'"
                )
            # the lookahead's second row: each action's distance-weighted coverage mass around the cell it
            # leads to (the better one-step rule of the two rows: docs/mprs_ppo.md has the measurement)
            start = blocks["lookahead"].start + N_ACTIONS
            policy_kwargs.setdefault("prior_block", (start, start + N_ACTIONS))
    policy_kwargs["features_extractor_kwargs"] = kwargs
