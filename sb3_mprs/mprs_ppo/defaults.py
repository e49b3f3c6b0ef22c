"""The learner's input options that default by the world they read: ``feature_norm`` and ``action_prior``.

:class:`~sb3_mprs.MPRSPPO` takes ``None`` for either to mean "the default for this env";
:func:`learner_defaults` turns that into a value from the env's :class:`~sb3_mprs.envs.SearchConfig`
(``None`` for an env that has none, such as a user's own PettingZoo env). The experiment runner calls the
same function, so a run's ``spec.json`` records the values the model was built with. The measurements
behind these choices are on the documentation's algorithm and results pages.

The learner before these options existed is ``feature_norm=False, action_prior=0.0`` (:data:`LEGACY`).
"""

from __future__ import annotations

from typing import Any, cast

from sb3_mprs._validation import check_bool, check_real
from sb3_mprs.envs.config import SearchConfig

#: the residual prior's weight where the local observation has the one-step lookahead to read
DEFAULT_ACTION_PRIOR = 2.0

#: the values of the learner before ``feature_norm`` and ``action_prior`` existed (pass them to get it back)
LEGACY: dict[str, Any] = {"feature_norm": False, "action_prior": 0.0}


def learner_defaults(
    feature_norm: bool | None,
    action_prior: float | None,
    features_extractor: str,
    config: SearchConfig | None,
) -> tuple[bool, float]:
    """``(feature_norm, action_prior)`` with each ``None`` replaced by its default for the world ``config``.

    - ``feature_norm``: on, except for a flat MLP (``features_extractor="flatten"``) over the paper's
      observation (``local_obs="paper"``, pose and belief maps), where per-feature statistics of the map
      cells made the learner worse.
    - ``action_prior``: :data:`DEFAULT_ACTION_PRIOR` where the local observation carries the lookahead
      block (``local_obs="rich"``), 0 (no prior) otherwise, and for an env without a ``SearchConfig``.

    A value given (not ``None``) is checked and returned as it is.
    """
    local_obs = None if config is None else config.local_obs
    if feature_norm is None:
        feature_norm = not (local_obs == "paper" and features_extractor == "flatten")
    if action_prior is None:
        action_prior = DEFAULT_ACTION_PRIOR if local_obs == "rich" else 0.0
    return check_bool("feature_norm", feature_norm), cast(float, check_real("action_prior", action_prior, 0.0))
