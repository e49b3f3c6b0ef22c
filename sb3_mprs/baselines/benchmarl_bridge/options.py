"""Which BenchMARL algorithms the bridge runs, and the checks on what a caller may override.

No BenchMARL import at import time. :func:`check_experiment_overrides`,
:func:`check_algorithm_overrides` and :func:`check_model_overrides` check field names (and, for the
algorithm and model, the types of plain ``bool``/``int``/``float``/``str`` fields) against
BenchMARL's ``ExperimentConfig``, the algorithm's config (``QmixConfig``, ``MasacConfig``,
``MappoConfig``) and ``MlpConfig`` only when the extra is installed
(:func:`~sb3_mprs.baselines.benchmarl_bridge.availability.benchmarl_available`): only then do they
import those config classes, from BenchMARL itself (not through
:mod:`~sb3_mprs.baselines.benchmarl_bridge.backend`, which sits above this module). The budget fields
are refused everywhere.

``MlpConfig``'s class fields (:data:`MODEL_CLASS_FIELDS`: ``layer_class``, ``activation_class``,
``norm_class``) also take the name of a ``torch.nn`` module, e.g. ``"ReLU"``
(:func:`resolve_model_overrides`), so that a JSON override (a spec, the command line) can set them.

:func:`check_reward_scale` is the one check of the training-reward scale, wherever it is given (the env
view, ``train_benchmarl``, the specs).
"""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Mapping
from typing import Any, cast

from sb3_mprs._validation import check_choice, check_int, check_real
from sb3_mprs.baselines.benchmarl_bridge.availability import benchmarl_available

BENCHMARL_ALGORITHMS = ("qmix", "masac", "mappo")
"""Algorithms :func:`~sb3_mprs.baselines.benchmarl_bridge.api.train_benchmarl` runs."""

ALGORITHM_CONFIGS = {"qmix": "QmixConfig", "masac": "MasacConfig", "mappo": "MappoConfig"}
"""Algorithm -> the name of its config class in ``benchmarl.algorithms``."""

BUDGET_FIELDS = ("max_n_frames", "max_n_iters")
"""``ExperimentConfig`` fields the bridge owns: the budget comes from ``agent_steps`` only."""

MODEL_CLASS_FIELDS = ("layer_class", "activation_class", "norm_class")
"""``MlpConfig`` fields that hold a ``torch.nn`` module class; an override may name one (``"ReLU"``)."""

ENV_BACKENDS = ("batched", "pettingzoo")
"""How the task builds BenchMARL's env copies: ``"batched"`` (the default), one
:class:`~sb3_mprs.baselines.benchmarl_bridge.torchrl_env.SearchTorchEnv` of ``n_envs_per_worker`` copies on the
batched engine; ``"pettingzoo"``, the first path: BenchMARL's ``SerialEnv`` of one-copy TorchRL
``PettingZooWrapper`` envs (kept for comparison, ``benchmarks/benchmarl_speed.py``)."""

CRITIC_INPUTS = ("state", "observations", "augmented")
"""What the task gives the centralised parts (QMIX's mixer, the MASAC and MAPPO critics): ``"state"`` (the
default), the global state; ``"observations"``, no state, so that BenchMARL's critics and mixer read the agents'
local observations with their agent dimension (a centralised critic concatenates them); ``"augmented"``, the
global state followed by every UAV's local observation in index order
(:func:`~sb3_mprs.baselines.benchmarl_bridge.env.critic_state_of`)."""

N_ENVS_FIELDS = ("on_policy_n_envs_per_worker", "off_policy_n_envs_per_worker")
"""``ExperimentConfig`` fields that set how many env copies are collected together (the batch ``B``)."""


def check_reward_scale(value: Any, name: str = "reward_scale") -> float:
    """``value`` checked as the factor on every UAV's training reward: a finite real number above 0.

    >>> check_reward_scale(1)
    1.0

    :param value: the scale
    :param name: how the message names it (``"RunSpec.benchmarl_reward_scale"``)
    :return: ``float(value)`` (an int such as ``1`` is the same scale as ``1.0``)
    :raises TypeError: not a real number (``bool`` included)
    :raises ValueError: NaN, infinite, or not above 0 (a scale of 0 would erase the rewards, a negative one turn
        them into costs)
    """
    return cast(float, check_real(name, value, 0, low_open=True))  # not None: allow_none is off


def check_critic_input(value: Any, name: str = "critic_input") -> str:
    """``value`` checked as one of :data:`CRITIC_INPUTS`.

    :param value: the choice
    :param name: how the message names it
    :return: ``value``
    :raises ValueError: not one of :data:`CRITIC_INPUTS`
    """
    return cast(str, check_choice(name, value, CRITIC_INPUTS))


def check_env_backend(value: Any, name: str = "env_backend") -> str:
    """``value`` checked as one of :data:`ENV_BACKENDS`.

    :param value: the choice
    :param name: how the message names it
    :return: ``value``
    :raises ValueError: not one of :data:`ENV_BACKENDS`
    """
    return cast(str, check_choice(name, value, ENV_BACKENDS))


TASK_OPTIONS: dict[str, tuple[str, tuple[str, ...]]] = {
    "critic_input": ("state", CRITIC_INPUTS),
    "env_backend": ("batched", ENV_BACKENDS),
}
"""The task's own options (of :func:`~sb3_mprs.baselines.benchmarl_bridge.train_benchmarl`, not BenchMARL's configs)
a spec may set per algorithm: name -> (default, allowed values)."""


def check_task_overrides(overrides: Mapping[str, Any] | None, name: str = "task_overrides") -> dict[str, Any]:
    """``overrides`` checked as task options (:data:`TASK_OPTIONS`), with the entries at their default left out.

    >>> check_task_overrides({"critic_input": "observations", "env_backend": "batched"})
    {'critic_input': 'observations'}

    :param overrides: option -> value
    :param name: how the message names the overrides (``"--benchmarl-task masac"``)
    :return: the options that differ from their default (so that spelling out a default names the same run)
    :raises ValueError: an unknown option or a value that is not one of its choices
    """
    out = _as_dict(overrides, name)
    for key, value in out.items():
        if key not in TASK_OPTIONS:
            raise ValueError(f"{name}: unknown task option {key!r}; the task's options: {list(TASK_OPTIONS)}")
        check_choice(f"{name} {key}", value, TASK_OPTIONS[key][1])
    return {key: value for key, value in out.items() if value != TASK_OPTIONS[key][0]}


def check_experiment_overrides(overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    """Validate the ``experiment_overrides`` of ``train_benchmarl`` before any training starts.

    The budget fields (:data:`BUDGET_FIELDS`) are always refused: the budget is ``agent_steps``; the
    batch fields (:data:`N_ENVS_FIELDS`) must be ints >= 1, checked with or without the extra.
    Unknown keys are refused when BenchMARL is installed (without it there is nothing to check
    them against, and the runs that would use them cannot start anyway).

    :param overrides: ``ExperimentConfig`` field -> value
    :return: the overrides as a dict
    :raises ValueError: a budget field, a batch of fewer than 1 env, or (with the extra) a name that is not an
        ``ExperimentConfig`` field
    :raises TypeError: a batch that is not an int
    """
    out = dict(overrides or {})
    budget_keys = sorted(set(out) & set(BUDGET_FIELDS))
    if budget_keys:
        raise ValueError(
            f"experiment_overrides may not set {budget_keys}: the budget is set by agent_steps; drop them and pass "
            f"agent_steps instead"
        )
    for key in N_ENVS_FIELDS:
        if key in out:
            check_int(f"experiment_overrides[{key!r}] (env copies collected together)", out[key], 1)
    if out and benchmarl_available():
        from benchmarl.experiment import ExperimentConfig

        check_fields(ExperimentConfig, out, "ExperimentConfig")
    return out


def check_algorithm_overrides(
    algorithm: str, overrides: Mapping[str, Any] | None, name: str = "algorithm_overrides"
) -> dict[str, Any]:
    """Validate the ``algorithm_overrides`` of ``train_benchmarl`` before any training starts.

    With the extra installed, every key must be a field of the algorithm's config
    (:data:`ALGORITHM_CONFIGS`: ``QmixConfig``, ``MasacConfig``, ``MappoConfig``) and a field typed
    ``bool``, ``int``, ``float`` or ``str`` must get a value of that type (an int is a float);
    without it there is nothing to check against.

    >>> check_algorithm_overrides("masac", {"alpha_init": 0.1, "discrete_target_entropy_weight": 0.5})
    {'alpha_init': 0.1, 'discrete_target_entropy_weight': 0.5}

    :param algorithm: one of :data:`BENCHMARL_ALGORITHMS`
    :param overrides: field -> value
    :param name: how the message names the overrides (``"--benchmarl-algo masac"``)
    :return: the overrides as a dict
    :raises ValueError: an unknown algorithm or field
    :raises TypeError: a value of the wrong type
    """
    if algorithm not in ALGORITHM_CONFIGS:
        raise ValueError(f"{name}: unknown algorithm {algorithm!r}; choose one of {list(ALGORITHM_CONFIGS)}")
    out = _as_dict(overrides, name)
    if out and benchmarl_available():
        import benchmarl.algorithms

        config_class = getattr(benchmarl.algorithms, ALGORITHM_CONFIGS[algorithm])
        _check_keys_and_types(config_class, out, ALGORITHM_CONFIGS[algorithm], name)
    return out


def check_model_overrides(overrides: Mapping[str, Any] | None, name: str = "model_overrides") -> dict[str, Any]:
    """Validate the ``model_overrides`` (``MlpConfig`` fields, actor and critic) of ``train_benchmarl``.

    With the extra installed, every key must be an ``MlpConfig`` field and a plain typed field must
    get a value of its type; a class field (:data:`MODEL_CLASS_FIELDS`) given as a string must name a
    ``torch.nn`` module (checked with or without the extra).

    :param overrides: field -> value (``{"num_cells": [64, 64], "activation_class": "ReLU"}``)
    :param name: how the message names the overrides (``"--benchmarl-model"``)
    :return: the overrides as a dict, as given (class names are resolved by :func:`resolve_model_overrides`)
    :raises ValueError: an unknown field or ``torch.nn`` name, a layer size below 1
    :raises TypeError: a value of the wrong type (``num_cells`` is checked element by element)
    """
    out = _as_dict(overrides, name)
    resolve_model_overrides(out, name)
    _check_model_values(out, name)
    if out and benchmarl_available():
        from benchmarl.models.mlp import MlpConfig

        _check_keys_and_types(MlpConfig, out, "MlpConfig", name)
    return out


def _check_model_values(overrides: Mapping[str, Any], name: str) -> None:
    """The values of ``MlpConfig``'s typed containers, element by element (its ``Sequence[int]`` and
    ``Optional[dict]`` fields, which the plain-type check does not read)."""
    cells = overrides.get("num_cells")
    if "num_cells" in overrides:
        rule = "a list of layer sizes, ints >= 1 (e.g. [256, 256])"
        if not isinstance(cells, (list, tuple)):
            raise TypeError(f"{name}['num_cells'] must be {rule}, got {cells!r} ({type(cells).__name__})")
        for i, size in enumerate(cells):
            if isinstance(size, bool) or not isinstance(size, numbers.Integral):
                raise TypeError(
                    f"{name}['num_cells'] must be {rule}, got {cells!r} (element {i}: {size!r}, {type(size).__name__})"
                )
            if size < 1:
                raise ValueError(f"{name}['num_cells'] must be {rule}, got {cells!r} (element {i}: {size!r})")
    for key in ("activation_kwargs", "norm_kwargs"):
        value = overrides.get(key)
        if value is not None and not isinstance(value, Mapping):
            raise TypeError(f"{name}[{key!r}] must be None or an object of keyword arguments, got {value!r}")


def resolve_model_overrides(overrides: Mapping[str, Any] | None, name: str = "model_overrides") -> dict[str, Any]:
    """``overrides`` with each class field (:data:`MODEL_CLASS_FIELDS`) given as a name made its ``torch.nn`` class.

    >>> resolve_model_overrides({"activation_class": "ReLU", "num_cells": [64]})["activation_class"]
    <class 'torch.nn.modules.activation.ReLU'>

    :param overrides: ``MlpConfig`` field -> value
    :param name: how the message names the overrides
    :return: a new dict (other values as given)
    :raises ValueError: a name that is not a ``torch.nn`` module class
    """
    out = dict(overrides or {})
    for key in MODEL_CLASS_FIELDS:
        value = out.get(key)
        if not isinstance(value, str):
            continue
        import torch

        found = getattr(torch.nn, value, None)
        if not (isinstance(found, type) and issubclass(found, torch.nn.Module)):
            raise ValueError(
                f"{name}[{key!r}] must name a torch.nn module class (e.g. 'ReLU', 'Tanh', 'LayerNorm'), got {value!r}"
            )
        out[key] = found
    return out


def _as_dict(overrides: Mapping[str, Any] | None, name: str) -> dict[str, Any]:
    if overrides is not None and not isinstance(overrides, Mapping):
        raise TypeError(f"{name} must be a mapping of field -> value, got {overrides!r}")
    return dict(overrides or {})


# a field annotated with one of these (the class, or its name under postponed annotations) is type-checked
_PLAIN_TYPES: dict[Any, tuple[str, Any]] = {
    bool: ("a bool", lambda v: isinstance(v, bool)),
    int: ("an int", lambda v: isinstance(v, numbers.Integral) and not isinstance(v, bool)),
    float: ("a float", lambda v: isinstance(v, numbers.Real) and not isinstance(v, bool)),
    str: ("a string", lambda v: isinstance(v, str)),
}
_PLAIN_TYPES.update({cls.__name__: rule for cls, rule in list(_PLAIN_TYPES.items())})


def _check_keys_and_types(config_class: type, overrides: Mapping[str, Any], what: str, name: str) -> None:
    try:
        check_fields(config_class, overrides, what)
    except ValueError as err:
        raise ValueError(f"{name}: {err}") from None
    types = {f.name: f.type for f in dataclasses.fields(config_class)}
    for key, value in overrides.items():
        rule = _PLAIN_TYPES.get(types[key]) if isinstance(types[key], (type, str)) else None
        if rule is not None and not rule[1](value):
            raise TypeError(f"{name}: {what}.{key} must be {rule[0]}, got {value!r} ({type(value).__name__})")


def check_fields(config_class: type, overrides: Mapping[str, Any], what: str) -> None:
    """Raise ``ValueError`` naming the keys of ``overrides`` that are not fields of the dataclass ``config_class``.

    :param config_class: a dataclass (BenchMARL's configs are)
    :param overrides: field -> value
    :param what: the class as the message names it
    """
    allowed = sorted(f.name for f in dataclasses.fields(config_class))
    unknown = sorted(set(overrides) - set(allowed))
    if unknown:
        raise ValueError(f"unknown {what} field(s) {unknown}; allowed: {allowed}")


def apply_overrides(target: Any, overrides: Mapping[str, Any] | None, what: str) -> None:
    """Set the fields ``overrides`` names on the dataclass instance ``target``, after :func:`check_fields`.

    :param target: a dataclass instance (a BenchMARL config), changed in place
    :param overrides: field -> value; ``None`` or empty: nothing changes
    :param what: the class as an error message names it
    """
    if not overrides:
        return
    check_fields(type(target), overrides, what)
    for key, value in overrides.items():
        setattr(target, key, value)
