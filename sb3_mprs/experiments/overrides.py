"""Overrides of a spec: the mapping a spec holds, the ``KEY=VALUE`` text that gives them, the checks of their values.

- :class:`Overrides`: the immutable, hashable mapping a :class:`~sb3_mprs.experiments.RunSpec` or
  :class:`~sb3_mprs.experiments.ExperimentSpec` field holds (``env_overrides``, ``algo_overrides``, ...);
- :func:`parse_overrides`, :func:`parse_algorithm_overrides`, :func:`parse_scenario_budgets`: the ``KEY=VALUE``
  pairs of the command line (``sb3-mprs train --env grid_size=6``) or of a script as those mappings, the
  values read as JSON;
- :data:`ALGO_CHECKS`: the one table of checks of the :class:`~sb3_mprs.MPRSPPO` arguments a spec may set
  (its keys are the allowed ``algo_overrides`` keys), which :func:`check_algo_overrides` applies for the
  specs and the command line alike; its PPO part is the algorithm's own table
  (:data:`sb3_mprs.mprs_ppo.arguments.PPO_CHECKS`), which ``MPRSPPO`` checks its arguments with.

>>> parse_overrides(["grid_size=6", "outward_bias=0"], "--env")
{'grid_size': 6, 'outward_bias': 0}
>>> check_algo_overrides({"gamma": 2.0}, "RunSpec.algo_overrides[{key!r}]")
Traceback (most recent call last):
...
ValueError: RunSpec.algo_overrides['gamma'] must be a finite number in (0, 1], got 2.0

No torch or Stable-Baselines3 import: the command line parses and checks its options before it loads them.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from typing import Any

from sb3_mprs._validation import check_bool, check_choice, check_int, check_real
from sb3_mprs.baselines.benchmarl_bridge.options import check_algorithm_overrides
from sb3_mprs.mprs_ppo.arguments import PPO_CHECKS, check_policy_kwargs, check_warm_start_kwargs


class Overrides(Mapping[str, Any]):
    """Overrides as an immutable, hashable mapping (a spec field), stored as sorted ``(key, canonical JSON)`` pairs.

    Reading a value parses its JSON, so the mapping holds plain JSON values (numbers, strings,
    booleans, ``None``, lists and dicts of them) and two specs with equal overrides compare and hash
    equal however the overrides were written.
    """

    __slots__ = ("_pairs",)

    def __init__(self, pairs: Iterable[tuple[str, str]] = ()) -> None:
        self._pairs: tuple[tuple[str, str], ...] = tuple(sorted(pairs))

    @classmethod
    def build(cls, owner: str, name: str, value: Any, allowed: frozenset[str] | None) -> Overrides:
        """Validate ``value`` (a mapping or (key, value) pairs) against the ``allowed`` keys (``None``: any)."""
        if isinstance(value, Overrides):
            pairs = list(value._pairs)
        else:
            if isinstance(value, Mapping):
                items = list(value.items())
            elif isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
                raise TypeError(f"{owner}.{name} must be a mapping of overrides, got {value!r}")
            else:
                items = [tuple(pair) for pair in value]
                if any(len(pair) != 2 for pair in items):
                    raise TypeError(f"{owner}.{name} must be a mapping or (key, value) pairs, got {value!r}")
            pairs = []
            for key, v in items:
                try:
                    pairs.append((key, json.dumps(v, sort_keys=True, allow_nan=False)))
                except (TypeError, ValueError) as err:
                    raise TypeError(f"{owner}.{name}[{key!r}] must be a JSON value, got {v!r}") from err
        keys = [k for k, _ in pairs]
        if not all(isinstance(k, str) for k in keys) or len(set(keys)) != len(keys):
            raise ValueError(f"{owner}.{name} must have distinct string keys, got {keys!r}")
        if allowed is not None:
            unknown = sorted(set(keys) - allowed)
            if unknown:
                raise ValueError(f"{owner}.{name}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
        return cls(pairs)

    def __getitem__(self, key: str) -> Any:
        for k, v in self._pairs:
            if k == key:
                return json.loads(v)
        raise KeyError(key)

    def __iter__(self) -> Iterator[str]:
        return (k for k, _ in self._pairs)

    def __len__(self) -> int:
        return len(self._pairs)

    def __hash__(self) -> int:
        return hash(self._pairs)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Overrides):
            return self._pairs == other._pairs
        return isinstance(other, Mapping) and dict(self) == dict(other)

    def __repr__(self) -> str:
        return repr(dict(self))


# ------------------------------------------------------------------------------ KEY=VALUE
def parse_overrides(items: Sequence[str], option: str) -> dict[str, Any]:
    """``["k=v", ...]`` -> ``{k: json.loads(v)}`` (a value that is not JSON stays a string).

    :param items: ``KEY=VALUE`` strings
    :param option: the option's name, for the error message
    :return: the overrides
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{option} takes KEY=VALUE pairs (e.g. {option} grid_size=6), got {item!r}")
        if key in out:
            raise ValueError(f"{option} sets {key!r} twice ({key}={out[key]!r} and {item!r}): give it once")
        try:
            out[key] = json.loads(raw)
        except json.JSONDecodeError:
            out[key] = raw
    return out


def parse_algorithm_overrides(
    items: Sequence[str],
    option: str,
    algorithms: Sequence[str],
    check: Callable[[Mapping[str, Any], str], dict[str, Any]] | None = None,
) -> dict[str, dict[str, Any]]:
    """``["[ALGO.]KEY=VALUE", ...]`` -> ``{algo: {key: value}}``, each checked against ``algo``'s config.

    QMIX and MASAC have different configs, so a key names its algorithm (``masac.alpha_init=0.1``); a
    key without one is for the only BenchMARL method of the runs.

    :param items: the pairs
    :param option: the option's name, for the messages (``--benchmarl-algo``)
    :param algorithms: the BenchMARL methods of the runs the option applies to
    :param check: ``check(fields, name) -> fields`` for each algorithm's fields (``None``: against the
        algorithm's config, :func:`~sb3_mprs.baselines.benchmarl_bridge.options.check_algorithm_overrides`;
        :func:`~sb3_mprs.baselines.benchmarl_bridge.options.check_task_overrides` for the task's options)
    :return: per algorithm, its overrides (as ``check`` returns them)
    """
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key = item.partition("=")[0]
        algorithm, dot, name = key.partition(".")
        if "=" not in item or not key or (dot and not (algorithm and name)):
            raise ValueError(
                f"{option} takes [ALGO.]KEY=VALUE pairs (e.g. {option} masac.alpha_init=0.1), got {item!r}"
            )
        value = parse_overrides([item], option)[key]
        if not dot:
            if len(algorithms) != 1:
                raise ValueError(
                    f"{option} {item!r}: name the algorithm, as <algorithm>.{key}=VALUE (e.g. "
                    f"{algorithms[0] if algorithms else 'masac'}.{key}), since the runs hold "
                    f"{', '.join(algorithms) or 'no BenchMARL method'}"
                )
            algorithm, name = algorithms[0], key
        elif algorithm not in algorithms:
            raise ValueError(
                f"{option} {item!r}: {algorithm!r} is not a BenchMARL method of these runs; "
                f"they hold {', '.join(algorithms) or 'none'}"
            )
        out.setdefault(algorithm, {})[name] = value
    for algorithm, fields in out.items():
        if check is None:
            check_algorithm_overrides(algorithm, fields, f"{option} {algorithm}")
        else:
            out[algorithm] = check(fields, f"{option} {algorithm}")
    return out


def parse_scenario_budgets(items: Sequence[str], option: str, scenarios: Sequence[str]) -> dict[str, int]:
    """``["SCENARIO=AGENT_STEPS", ...]`` -> ``{scenario: agent_steps}`` (an ``ExperimentSpec.scenario_budgets``).

    :param items: the pairs (``2v3=2500000``; ``_`` may group digits, ``2_500_000``)
    :param option: the option's name, for the messages (``--scenario-budget``)
    :param scenarios: the scenarios of the experiment, the allowed keys
    :return: per scenario, its budget in agent-steps
    """
    out: dict[str, int] = {}
    for item in items:
        scenario, sep, raw = item.partition("=")
        if not sep or not scenario:
            raise ValueError(f"{option} takes SCENARIO=AGENT_STEPS pairs (e.g. {option} 2v3=2500000), got {item!r}")
        if scenario not in scenarios:
            raise ValueError(
                f"{option} {item!r}: {scenario!r} is not a scenario of these runs; they hold {', '.join(scenarios)}"
            )
        if scenario in out:
            raise ValueError(f"{option} gives {scenario!r} twice; give each scenario once")
        try:
            value = int(raw.strip())
        except ValueError:
            raise ValueError(
                f"{option} {item!r}: the budget must be an int number of agent-steps in [1, inf) "
                f"(e.g. {scenario}=2500000), got {raw!r}"
            ) from None
        out[scenario] = int(check_int(f"{option} {scenario}", value, 1) or 1)
    return out


# ------------------------------------------------------------------------------ MPRSPPO arguments
FEATURES_EXTRACTOR_NAMES = ("flatten", "map")
"""The names ``algo_overrides={"features_extractor": ...}`` takes (the keys of
:data:`sb3_mprs.torch_layers.FEATURES_EXTRACTORS`, listed here without importing torch)."""
WARM_START_PLANNERS = ("greedy", "scanline")
"""Heuristics a learned run may start from (``algo_overrides={"warm_start": "greedy"}``): they read the local
observation alone (the oracle does not)."""


ALGO_CHECKS: dict[str, Callable[[str, Any], object]] = {
    **PPO_CHECKS,  # the algorithm's own table: MPRSPPO checks its arguments with it
    "value_norm": check_bool,
    "feature_norm": check_bool,
    "action_prior": lambda n, v: check_real(n, v, 0),
    "features_extractor": lambda n, v: check_choice(n, v, FEATURES_EXTRACTOR_NAMES),
    "warm_start": lambda n, v: None if v is None else check_choice(n, v, WARM_START_PLANNERS),
    "policy_kwargs": check_policy_kwargs,
    "warm_start_kwargs": check_warm_start_kwargs,
}
"""The :class:`~sb3_mprs.MPRSPPO` (and SB3 ``PPO``) arguments a spec may set (``algo_overrides``), each with the
check of its value: ``check(name, value)`` raises ``TypeError`` for a wrong type, ``ValueError`` outside the range.
The PPO arguments are :data:`~sb3_mprs.mprs_ppo.arguments.PPO_CHECKS` (the checks ``MPRSPPO`` itself applies);
the others are MPRSPPO's options as a spec gives them (a planner by name, JSON objects).  The other arguments
(env, policy, seed, shaping, ...) belong to the runner."""

ALGO_FIELDS: frozenset[str] = frozenset(ALGO_CHECKS)
"""The keys ``algo_overrides`` takes (those of :data:`ALGO_CHECKS`)."""


def check_algo_overrides(overrides: Mapping[str, Any], name: str) -> dict[str, Any]:
    """Check the values of ``algo_overrides`` against :data:`ALGO_CHECKS` (a key not in it is left to the caller).

    :param overrides: argument -> value
    :param name: how a message names one value, a format string of ``key`` (``"--algo {key}"``,
        ``"RunSpec.algo_overrides[{key!r}]"``)
    :return: the overrides as a dict
    :raises TypeError: a value of the wrong type
    :raises ValueError: a value outside its range, naming the argument, the value and the range
    """
    for key, value in overrides.items():
        check = ALGO_CHECKS.get(key)
        if check is not None:
            check(name.format(key=key), value)
    return dict(overrides)
