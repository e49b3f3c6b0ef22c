"""The library's messages in the command line's words: a field of a spec or a config named as the flag that sets it.

The library names what it checks by its Python name (``RunSpec.n_envs``, ``ExperimentSpec.seeds[...]``,
``RunSpec.algo_overrides['gamma']``, ``SearchConfig.grid_size``, ``ShapingConfig.eta``), which is right for a
script and wrong on a command line, where the user typed ``--n-envs``, ``--seeds``, ``--algo gamma``,
``--env grid_size`` and ``--shaping eta``.  :func:`as_flags` rewrites a message at the boundary, for the
options of one subcommand; a field that no flag of that subcommand sets keeps its Python name.

>>> from dataclasses import dataclass
>>> @dataclass
... class Options:
...     n_envs: int = 8
...     env: tuple[str, ...] = ()
>>> as_flags("RunSpec.n_envs must be an int in [1, inf), got 0", Options)
'--n-envs must be an int in [1, inf), got 0'
>>> as_flags("RunSpec.env_overrides: SearchConfig.grid_size must be an int in [3, 1024], got 'abc' (str)", Options)
"--env grid_size must be an int in [3, 1024], got 'abc' (str)"

No torch or Stable-Baselines3 import.
"""

from __future__ import annotations

import dataclasses
import re

OVERRIDE_FLAGS: dict[str, str] = {
    "env_overrides": "--env",
    "algo_overrides": "--algo",
    "shaping_overrides": "--shaping",
    "benchmarl_overrides": "--benchmarl",
    "benchmarl_algorithm_overrides": "--benchmarl-algo",
    "benchmarl_model_overrides": "--benchmarl-model",
    "benchmarl_reward_scale": "--benchmarl-reward-scale",
    "heuristic_overrides": "--heuristic",
    "benchmarl_task_overrides": "--benchmarl-task",
    "scenario_budgets": "--scenario-budget",
}
"""A spec's field -> the flag that sets it, where the two names differ (a mapping's key follows the flag)."""

CONFIG_FLAGS: dict[str, str] = {"SearchConfig": "--env", "ShapingConfig": "--shaping"}
"""A config whose fields the command line sets as ``KEY=VALUE`` pairs -> the flag of those pairs."""

_SPEC_FIELD = re.compile(r"\b(?:RunSpec|ExperimentSpec)\.(\w+)((?:\[[^\]]*\])*)")
_CONFIG_FIELD = re.compile(r"\b(" + "|".join(CONFIG_FLAGS) + r")\.(\w+)")
_KEY = re.compile(r"\[(?:'([^']*)'|\"([^\"]*)\"|\.\.\.)\]")


def _option(flag: str) -> str:
    """The field of an options dataclass behind ``flag`` (``--n-envs`` -> ``n_envs``)."""
    return flag[2:].replace("-", "_")


def _flag(field: str, options: type) -> str | None:
    """The flag of a spec's ``field`` among the fields of the ``options`` dataclass, or ``None``."""
    flag = OVERRIDE_FLAGS.get(field, "--" + field.replace("_", "-"))
    return flag if _option(flag) in {f.name for f in dataclasses.fields(options)} else None


def as_flags(message: str, options: type) -> str:
    """``message`` with every spec field and config field that a flag of ``options`` sets named as that flag.

    ``RunSpec.X`` and ``ExperimentSpec.X`` become ``--x`` (``--algo`` for ``algo_overrides``, a key after it:
    ``RunSpec.algo_overrides['gamma']`` -> ``--algo gamma``; ``[...]`` is dropped); ``SearchConfig.X`` becomes
    ``--env X`` and ``ShapingConfig.X`` ``--shaping X``; ``--env: --env X`` (a spec's field naming the config's)
    is said once.

    :param message: the library's message
    :param options: the subcommand's options dataclass (:mod:`sb3_mprs.cli.options`)
    """

    def spec_field(match: re.Match[str]) -> str:
        flag = _flag(match.group(1), options)
        if flag is None:
            return match.group(0)
        keys = [k1 or k2 for k1, k2 in _KEY.findall(match.group(2)) if k1 or k2]
        return " ".join([flag, *keys]) if _KEY.sub("", match.group(2)) == "" else match.group(0)

    def config_field(match: re.Match[str]) -> str:
        flag = CONFIG_FLAGS[match.group(1)]
        given = _option(flag) in {f.name for f in dataclasses.fields(options)}
        return f"{flag} {match.group(2)}" if given else match.group(0)

    text = _CONFIG_FIELD.sub(config_field, _SPEC_FIELD.sub(spec_field, message))
    for flag in {*OVERRIDE_FLAGS.values(), *CONFIG_FLAGS.values()}:
        text = text.replace(f"{flag}: {flag} ", f"{flag} ")
    return text
