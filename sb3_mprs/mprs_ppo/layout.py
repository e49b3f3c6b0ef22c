"""The extractor layout in the policy's keyword arguments, filled from the env's ``SearchConfig`` (``MPRSPPO``'s
``features_extractor="map"`` and ``action_prior``)."""

from __future__ import annotations

import inspect
from typing import Any

import gymnasium

from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.kinematics import N_ACTIONS
from sb3_mprs.envs.state import LocalLayout
from sb3_mprs.mprs_ppo import arguments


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


_SPACES = ("observation_space", "action_space", "lr_schedule")

PYTHON_POLICY_KWARGS = ("activation_fn", "features_extractor_class", "optimizer_class")
"""The policy's keyword arguments that take a Python class (given from Python, never from a spec)."""


def _keywords(cls: type, skip: tuple[str, ...]) -> tuple[str, ...] | None:
    """The keyword arguments of ``cls.__init__`` less ``skip``; ``None`` when it takes ``**kwargs``."""
    parameters = inspect.signature(cls.__init__).parameters.values()  # type: ignore[misc]
    if any(p.kind is p.VAR_KEYWORD for p in parameters):
        return None
    return tuple(p.name for p in parameters if p.name not in ("self", *skip) and p.kind is not p.VAR_POSITIONAL)


def check_custom_policy(
    policy: Any, value_norm: bool, feature_norm: bool, features_extractor: str, action_prior: float
) -> None:
    """``ValueError`` for an option of MPRSPPO's own policy given to another policy class (off by default)."""
    for name, value, default in (
        ("value_norm", value_norm, False),
        ("feature_norm", feature_norm, False),
        ("features_extractor", features_extractor, "flatten"),
        ("action_prior", action_prior, 0.0),
    ):
        if value != default:
            raise ValueError(
                f"{name}={value!r} needs a CentralisedCriticPolicy (the 'MlpPolicy' of MPRSPPO), got policy {policy!r}"
            )


def check_policy_kwargs(
    policy_kwargs: Any, extractor: type, extractor_name: str, env: Any, policy_class: Any = None
) -> None:
    """Check the ``policy_kwargs`` of a :class:`~sb3_mprs.policies.CentralisedCriticPolicy` before it is built.

    The spec's checks (:data:`~sb3_mprs.mprs_ppo.arguments.POLICY_KWARGS_CHECKS`), less the JSON rule for the keys
    that take a Python class; ``optimizer_kwargs`` against the optimizer class's signature (no ``lr``: that is
    ``learning_rate``), ``features_extractor_kwargs`` against the extractor class's, ``prior_block`` against the
    actor's entry and the actions.

    :param policy_class: the policy class (a subclass of CentralisedCriticPolicy may take keys of its own)
    :raises TypeError: not a dict, or a value of the wrong type
    :raises ValueError: a key the policy, its optimizer or its extractor does not take, or a value out of range
    """
    import torch as th

    name = "policy_kwargs"
    if not isinstance(policy_kwargs, dict):
        raise TypeError(f"{name} must be None or a dict, got {policy_kwargs!r} ({type(policy_kwargs).__name__})")
    allowed = {*arguments.POLICY_KWARGS_CHECKS, *PYTHON_POLICY_KWARGS}
    named = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    for cls in getattr(policy_class, "__mro__", ()):  # a user's subclass's own keywords (its **kwargs reach ours)
        if "__init__" in vars(cls) and not cls.__module__.startswith(("sb3_mprs.", "stable_baselines3.")):
            parameters = inspect.signature(cls.__init__).parameters.values()
            allowed |= {p.name for p in parameters if p.kind in named} - {"self", *_SPACES}
    unknown = sorted(set(policy_kwargs) - allowed, key=str)
    if unknown:
        owner = getattr(policy_class, "__name__", "CentralisedCriticPolicy")
        raise ValueError(f"{name}: unknown key(s) {unknown} of {owner}; allowed: {sorted(allowed)}")
    for key, value in policy_kwargs.items():
        if key in arguments.POLICY_KWARGS_CHECKS and key not in ("optimizer_kwargs", "prior_block"):  # below
            arguments.POLICY_KWARGS_CHECKS[key](f"{name}[{key!r}]", value)
    optimizer = policy_kwargs.get("optimizer_class") or th.optim.Adam
    if policy_kwargs.get("optimizer_kwargs") is not None:
        if optimizer is th.optim.Adam:
            checks: dict[str, Any] = dict(arguments.ADAM_CHECKS)
        else:
            keys = _keywords(optimizer, ("params", "lr"))
            checks = dict.fromkeys(keys or policy_kwargs["optimizer_kwargs"])
        arguments.check_optimizer_kwargs(
            f"{name}['optimizer_kwargs']",
            policy_kwargs["optimizer_kwargs"],
            checks,
            getattr(optimizer, "__name__", repr(optimizer)),
        )
    extractor = policy_kwargs.get("features_extractor_class") or extractor
    spaces = getattr(getattr(env, "observation_space", None), "spaces", None)
    key = policy_kwargs.get("actor_key", "local")
    width = gymnasium.spaces.flatdim(spaces[key]) if isinstance(spaces, dict) and key in spaces else None
    n_actions = getattr(getattr(env, "action_space", None), "n", None)
    arguments.check_policy_context(
        name,
        policy_kwargs,
        extractor=getattr(extractor, "__name__", extractor_name),
        extractor_kwargs=_keywords(extractor, ("observation_space",)),
        width=width,
        n_actions=None if n_actions is None else int(n_actions),
    )
