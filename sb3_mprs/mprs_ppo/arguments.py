"""The checks of the PPO arguments of :class:`~sb3_mprs.MPRSPPO`: one table, for the Python API and the specs alike.

:data:`PPO_CHECKS` maps each numeric (and flag) argument that :class:`~sb3_mprs.MPRSPPO` hands to SB3's
``PPO`` to its check; :func:`check_ppo_arguments` applies it.  ``MPRSPPO.__init__`` checks its arguments with
it, and :data:`sb3_mprs.experiments.overrides.ALGO_CHECKS` (``RunSpec.algo_overrides``, ``sb3-mprs train
--algo``) is this table plus the spec's own keys, so a value is refused in the same words wherever it is given:

>>> check_ppo_arguments({"gamma": 2.0})
Traceback (most recent call last):
...
ValueError: gamma must be a finite number in (0, 1], got 2.0

SB3 itself checks little of these (``clip_range=nan`` or ``ent_coef=nan`` train on, and the loss turns NaN
inside torch).  No torch or Stable-Baselines3 import: the command line checks ``--algo`` before it loads them.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Collection, Mapping
from typing import Any, cast

from sb3_mprs._validation import check_bool, check_choice, check_int, check_real, interval

SCHEDULE = "a schedule (a callable of the remaining progress, 1 -> 0)"
"""How the messages name SB3's alternative to a constant ``learning_rate`` / ``clip_range``."""


def check_rate(name: str, value: Any, *, allow_none: bool = False) -> Any:
    """``value`` if it is a finite number in ``(0, inf)`` or a schedule (SB3's ``Schedule``: a callable).

    :param name: the argument as the caller knows it
    :param value: what was passed
    :param allow_none: accept ``None`` (``clip_range_vf``: no value clipping)
    :return: the value, a number as a ``float``
    :raises TypeError: neither a real number (``bool`` excluded) nor a callable
    :raises ValueError: NaN, infinite or not positive
    """
    if value is None and allow_none:
        return None
    if callable(value) and not isinstance(value, numbers.Number):
        return value
    rule = f"{'None, ' if allow_none else ''}a finite number in {interval(0, None, low_open=True)} or {SCHEDULE}"
    try:
        return check_real(name, value, 0, low_open=True)
    except TypeError:
        raise TypeError(f"{name} must be {rule}, got {value!r} ({type(value).__name__})") from None
    except ValueError:
        raise ValueError(f"{name} must be {rule}, got {value!r}") from None


def check_schedule_value(name: str, value: Any, progress: float) -> float:
    """The value a ``learning_rate`` / ``clip_range`` schedule returned at ``progress``, as a finite float > 0.

    :class:`~sb3_mprs.MPRSPPO` checks it each time it applies it: a schedule is a function, known only by
    what it returns, and one NaN learning rate turns every weight NaN.

    :raises ValueError: not a finite number > 0, naming the argument, the progress and the value
    """
    try:
        return cast(float, check_real(name, value, 0, low_open=True))
    except (TypeError, ValueError):
        raise ValueError(
            f"{name}: the schedule returned {value!r} at progress_remaining={float(progress):.6g} (1 -> 0); it must "
            f"return a finite number in {interval(0, None, low_open=True)} at every progress"
        ) from None


PPO_CHECKS: dict[str, Callable[[str, Any], object]] = {
    "learning_rate": check_rate,
    "n_steps": lambda n, v: check_int(n, v, 1),
    # SB3 normalises the advantages over each minibatch: one sample has no spread (its own assert)
    "batch_size": lambda n, v: check_int(n, v, 2),
    "n_epochs": lambda n, v: check_int(n, v, 1),
    "gamma": lambda n, v: check_real(n, v, 0, 1, low_open=True),
    "gae_lambda": lambda n, v: check_real(n, v, 0, 1),
    "clip_range": check_rate,
    "clip_range_vf": lambda n, v: check_rate(n, v, allow_none=True),
    "normalize_advantage": check_bool,
    "ent_coef": lambda n, v: check_real(n, v, 0),
    "vf_coef": lambda n, v: check_real(n, v, 0),
    "max_grad_norm": lambda n, v: check_real(n, v, 0, low_open=True),
    "target_kl": lambda n, v: check_real(n, v, 0, low_open=True, allow_none=True),
}
"""SB3 ``PPO`` argument -> ``check(name, value)``, which raises ``TypeError`` for a wrong type and ``ValueError``
outside the range, naming the argument, the rule and the value: ``gamma`` in ``(0, 1]``, ``gae_lambda`` in
``[0, 1]``, ``learning_rate`` / ``clip_range`` > 0 and finite or a schedule, ``clip_range_vf`` the same or
``None``, ``ent_coef`` / ``vf_coef`` finite and >= 0, ``max_grad_norm`` > 0, ``target_kl`` ``None`` or > 0,
``n_steps`` / ``n_epochs`` ints >= 1, ``batch_size`` an int >= 2, ``normalize_advantage`` a bool."""


def check_ppo_arguments(arguments: Mapping[str, Any], name: str = "{key}") -> None:
    """Check the values of ``arguments`` that :data:`PPO_CHECKS` knows (the other keys are left to their owner).

    :param arguments: argument -> value
    :param name: how a message names one argument, a format string of ``key`` (``"{key}"``, ``"--algo {key}"``)
    :raises TypeError: a value of the wrong type
    :raises ValueError: a value outside its range
    """
    for key, value in arguments.items():
        check = PPO_CHECKS.get(key)
        if check is not None:
            check(name.format(key=key), value)


def check_total_timesteps(value: Any) -> int:
    """``learn``'s budget as an int >= 1 (SB3 returns at once from ``learn(0)`` or a negative budget).

    :raises TypeError: not an int (``1e5`` included: pass ``100_000``)
    :raises ValueError: below 1
    """
    return cast(int, check_int("total_timesteps", value, 1))


ROLLOUT_MEMORY_LIMIT = 4 * 1024**3
"""Bytes a rollout buffer may take (as :data:`~sb3_mprs.vec_env.memory.DEFAULT_MAX_MEMORY_BYTES` for the envs)."""


def check_rollout_memory(n_steps: int, num_envs: int, observation_space: Any) -> None:
    """``ValueError`` when SB3's rollout buffer of ``n_steps`` x ``num_envs`` would take more than 4 GiB.

    The buffer holds, per entry, the observation (float32) and six scalars (action, reward, return, advantage,
    value, log-probability) beside the episode start; SB3 allocates it whole when the model is built.
    """
    from gymnasium import spaces

    obs_floats = int(spaces.flatdim(observation_space)) if observation_space is not None else 0
    total = int(n_steps) * int(num_envs) * (obs_floats + 7) * 4
    if total > ROLLOUT_MEMORY_LIMIT:
        fit = max(1, ROLLOUT_MEMORY_LIMIT // max(1, int(num_envs) * (obs_floats + 7) * 4))
        raise ValueError(
            f"n_steps={n_steps} x {num_envs} env slots would make a rollout buffer of about {total / 1024**3:.1f} GiB "
            f"(above 4 GiB); use n_steps <= {fit}, or fewer env copies"
        )


def check_layers(name: str, arch: Any) -> None:
    """``TypeError`` unless ``arch`` is an SB3 ``net_arch``: a list of layer sizes or ``dict(pi=[...], vf=[...])``."""

    def layers(value: Any) -> bool:
        return isinstance(value, (list, tuple)) and all(
            isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in value
        )

    if layers(arch) or (isinstance(arch, dict) and set(arch) <= {"pi", "vf"} and all(map(layers, arch.values()))):
        return
    raise TypeError(
        f"{name} must be a list of layer sizes (ints > 0, e.g. [64, 64]) or dict(pi=[...], vf=[...]), got {arch!r}"
    )


def check_net_arch(policy_kwargs: Mapping[str, Any]) -> None:
    """``TypeError`` unless ``policy_kwargs["net_arch"]`` (if given) is SB3's: a list of ints or ``dict(pi=, vf=)``."""
    if policy_kwargs.get("net_arch") is not None:
        check_layers("policy_kwargs['net_arch']", policy_kwargs["net_arch"])


def check_json_object(name: str, value: Any) -> None:
    """``TypeError`` unless ``value`` is a JSON object (a ``dict``)."""
    if not isinstance(value, dict):
        raise TypeError(f"{name} must be a JSON object, got {value!r} ({type(value).__name__})")


def _check_false(name: str, value: Any) -> None:
    if check_bool(name, value):
        raise ValueError(f"{name} must be false (the actor and the critic read different keys), got {value!r}")


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def check_prior_block(name: str, value: Any, width: int | None = None, n_actions: int | None = None) -> None:
    """``None``, or ``[start, stop]``: two ints with ``0 <= start < stop`` (``<= width``, the width of the actor's
    entry, and ``stop - start == n_actions``, one score per action, where they are known).

    :raises TypeError: not two ints
    :raises ValueError: out of order, past the entry or of another length than the actions
    """
    if value is None:
        return
    bound = "the width of the local observation" if width is None else str(width)
    per_action = "" if n_actions is None else f" and stop - start = {n_actions} (one score per action)"
    rule = f"None or [start, stop], two ints with 0 <= start < stop <= {bound}{per_action}"
    if not (isinstance(value, (list, tuple)) and len(value) == 2 and all(map(_is_int, value))):
        raise TypeError(f"{name} must be {rule}, got {value!r}")
    start, stop = int(value[0]), int(value[1])
    ok = 0 <= start < stop and (width is None or stop <= width) and (n_actions is None or stop - start == n_actions)
    if not ok:
        raise ValueError(f"{name} must be {rule}, got {value!r}")


def _optional_bool(name: str, value: Any) -> bool | None:
    return None if value is None else check_bool(name, value)


def _betas(name: str, value: Any) -> None:
    if not (isinstance(value, (list, tuple)) and len(value) == 2):
        raise TypeError(f"{name} must be [beta1, beta2], two finite numbers in [0.0, 1.0), got {value!r}")
    for i, beta in enumerate(value):
        check_real(f"{name}[{i}]", beta, 0.0, 1.0, high_open=True)


ADAM_CHECKS: dict[str, Callable[[str, Any], object]] = {
    "betas": _betas,
    "eps": lambda n, v: check_real(n, v, 0.0),
    "weight_decay": lambda n, v: check_real(n, v, 0.0),
    "amsgrad": check_bool,
    "foreach": _optional_bool,
    "maximize": check_bool,
    "capturable": check_bool,
    "differentiable": check_bool,
    "fused": _optional_bool,
    "decoupled_weight_decay": check_bool,
}
"""The keyword arguments of ``torch.optim.Adam`` (the policy's optimizer; a spec cannot change it) that
``policy_kwargs['optimizer_kwargs']`` may give, each with its check (listed here without importing torch;
tests/test_strict_api_more.py checks them against Adam's signature).  ``lr`` is not one: SB3 gives the optimizer
MPRSPPO's ``learning_rate`` itself."""


def check_optimizer_kwargs(
    name: str,
    value: Any,
    checks: Mapping[str, Callable[[str, Any], object] | None] = ADAM_CHECKS,
    optimizer: str = "Adam",
) -> None:
    """Check ``policy_kwargs['optimizer_kwargs']``: an object of the optimizer's keyword arguments, no ``lr``.

    :param name: how the messages name them (``"--algo policy_kwargs['optimizer_kwargs']"``)
    :param value: the optimizer's keyword arguments
    :param checks: the keys allowed, each with the check of its value (``None``: any value)
    :param optimizer: the optimizer's name, for the messages
    :raises TypeError: not an object, or a value of the wrong type
    :raises ValueError: ``lr`` (the learning rate is MPRSPPO's ``learning_rate``), a key the optimizer does not
        take, or a value outside its range
    """
    check_json_object(name, value)
    if "lr" in value:
        raise ValueError(
            f"{name}['lr'] cannot be given (got {value['lr']!r}): the learning rate is MPRSPPO's learning_rate "
            f"(--algo learning_rate=..., MPRSPPO(learning_rate=...)), which SB3 gives the optimizer itself"
        )
    unknown = sorted(set(value) - set(checks), key=str)
    if unknown:
        raise ValueError(f"{name}: unknown key(s) {unknown} of {optimizer}; allowed: {sorted(checks)}")
    for key, item in value.items():
        check = checks[key]
        if check is not None:
            check(f"{name}[{key!r}]", item)


EXTRACTOR_KWARGS: dict[str, tuple[str, ...]] = {
    "flatten": ("key", "normalize", "prior_block"),
    "map": ("key", "map_block", "grid_size", "position", "channels", "strides", "cnn_dim", "normalize", "prior_block"),
}
"""The keyword arguments of each features extractor by name (``features_extractor``; the classes of
:data:`sb3_mprs.torch_layers.FEATURES_EXTRACTORS`, listed here without importing torch; a test checks them against
the classes' signatures) that ``policy_kwargs['features_extractor_kwargs']`` may give."""


def check_policy_context(
    name: str,
    value: Mapping[str, Any],
    *,
    extractor: str,
    extractor_kwargs: Collection[str] | None,
    width: int | None,
    n_actions: int | None,
) -> None:
    """The checks of ``policy_kwargs`` that need the model they build: the keys of ``features_extractor_kwargs``
    against the extractor's arguments, and each ``prior_block`` against the actor's entry and the actions.

    :param name: how the messages name them (``"RunSpec.algo_overrides['policy_kwargs']"``)
    :param value: the policy's keyword arguments (their types already checked)
    :param extractor: the features extractor's name, for the messages
    :param extractor_kwargs: the extractor's keyword arguments (``None``: it takes any)
    :param width: the width of the actor's flat entry, or ``None`` where unknown
    :param n_actions: the number of actions, or ``None`` where unknown
    :raises ValueError: a key the extractor does not take, or a ``prior_block`` past the entry or of another
        length than the actions
    """
    fx = value.get("features_extractor_kwargs") or {}
    if extractor_kwargs is not None:
        unknown = sorted(set(fx) - set(extractor_kwargs), key=str)
        if unknown:
            raise ValueError(
                f"{name}['features_extractor_kwargs']: unknown key(s) {unknown} of the features extractor "
                f"{extractor}; allowed: {sorted(extractor_kwargs)}"
            )
    check_prior_block(f"{name}['prior_block']", value.get("prior_block"), width, n_actions)
    check_prior_block(f"{name}['features_extractor_kwargs']['prior_block']", fx.get("prior_block"), width)


POLICY_KWARGS_CHECKS: dict[str, Callable[[str, Any], object]] = {
    # SB3's ActorCriticPolicy
    "net_arch": lambda n, v: None if v is None else check_layers(n, v),
    "ortho_init": check_bool,
    "use_sde": check_bool,
    "log_std_init": check_real,
    "full_std": check_bool,
    "use_expln": check_bool,
    "squash_output": check_bool,
    "features_extractor_kwargs": check_json_object,
    "share_features_extractor": _check_false,
    "normalize_images": check_bool,
    "optimizer_kwargs": check_optimizer_kwargs,
    # CentralisedCriticPolicy's own
    "actor_key": lambda n, v: check_choice(n, v, ("local", "state")),
    "critic_key": lambda n, v: check_choice(n, v, ("local", "state")),
    "value_normalization": check_bool,
    "feature_norm": check_bool,
    "action_prior": lambda n, v: check_real(n, v, 0),
    "prior_block": check_prior_block,
}
"""The keyword arguments of the policy (:class:`~sb3_mprs.policies.CentralisedCriticPolicy` and SB3's
``ActorCriticPolicy``) that a JSON value can give, each with the check of its value (``check(name, value)``).
The others (``activation_fn``, ``features_extractor_class``, ``optimizer_class``) take a Python class: give them
to :class:`~sb3_mprs.MPRSPPO` from Python.  tests/test_faults.py checks that every key is an argument of the
policy, so a key the policy does not take is refused here rather than when the model is built.  ``optimizer_kwargs``
are checked against :data:`ADAM_CHECKS`; what needs the world (the extractor's keys, ``prior_block``'s bounds) is
:func:`check_policy_context`'s, which ``RunSpec`` and ``MPRSPPO`` apply."""


def check_policy_kwargs(name: str, value: Any) -> None:
    """Check ``policy_kwargs`` as a spec gives them (JSON): an object whose keys and values :data:`POLICY_KWARGS_CHECKS`
    takes.

    :param name: how the message names them (``"--algo policy_kwargs"``)
    :param value: the policy's keyword arguments
    :raises TypeError: not a JSON object, or a value of the wrong type
    :raises ValueError: a key the policy does not take from a spec, or a value outside its range
    """
    check_json_object(name, value)
    unknown = sorted(set(value) - set(POLICY_KWARGS_CHECKS))
    if unknown:
        raise ValueError(
            f"{name}: unknown key(s) {unknown} (a key that takes a Python class, such as activation_fn, is given "
            f"to MPRSPPO from Python); allowed: {sorted(POLICY_KWARGS_CHECKS)}"
        )
    for key, item in value.items():
        POLICY_KWARGS_CHECKS[key](f"{name}[{key!r}]", item)


WARM_START_CHECKS: dict[str, Callable[[str, Any], object]] = {
    "steps": lambda n, v: check_int(n, v, 1),
    "epochs": lambda n, v: check_int(n, v, 1),
    "batch_size": lambda n, v: check_int(n, v, 1),
    "learning_rate": lambda n, v: check_real(n, v, 0, low_open=True),
    "critic_rollouts": lambda n, v: check_int(n, v, 0),
    "bc_coef": lambda n, v: check_real(n, v, 0),
    "decay_steps": lambda n, v: check_int(n, v, 1),
}
"""The fields of :class:`~sb3_mprs.mprs_ppo.warm_start.WarmStartConfig` (``warm_start_kwargs``), each with the
check of its value: ``steps``, ``epochs``, ``batch_size``, ``decay_steps`` ints >= 1, ``critic_rollouts`` an int
>= 0, ``learning_rate`` > 0, ``bc_coef`` >= 0.  ``WarmStartConfig`` checks itself with this table (it imports
torch), and a spec's ``algo_overrides['warm_start_kwargs']`` (``sb3-mprs train --algo warm_start_kwargs=...``)
is checked with it before anything is written; tests/test_faults.py checks that its keys are the config's fields."""


def check_warm_start_kwargs(name: str, value: Any, field: str = "{name}[{key!r}]") -> None:
    """Check ``warm_start_kwargs`` as a spec gives them (JSON): an object whose keys and values
    :data:`WARM_START_CHECKS` takes (``None``: the defaults).

    :param name: how the message names them (``"--algo warm_start_kwargs"``, ``"warm_start_kwargs"``)
    :param value: the warm start's fields
    :param field: how a message names one value, a format string of ``name`` and ``key``
        (``"WarmStartConfig.{key}"``)
    :raises TypeError: not a JSON object, or a value of the wrong type
    :raises ValueError: a key that is not a field of the warm start, or a value outside its range
    """
    if value is None:
        return
    check_json_object(name, value)
    unknown = sorted(set(value) - set(WARM_START_CHECKS))
    if unknown:
        raise ValueError(f"{name}: unknown key(s) {unknown}; allowed: {sorted(WARM_START_CHECKS)}")
    for key, item in value.items():
        WARM_START_CHECKS[key](field.format(name=name, key=key), item)
