"""The ``KEY=VALUE`` options shared by the subcommands that make runs: :class:`OverrideOptions`, and the parsing of
``--env`` and ``--heuristic`` that ``evaluate`` and ``render`` use too.

Each field is an option and its docstring the option's ``--help``; the pairs are read by
:mod:`sb3_mprs.experiments.overrides`.  No torch or Stable-Baselines3 import.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from sb3_mprs.baselines.benchmarl_bridge.options import check_experiment_overrides as check_benchmarl_overrides
from sb3_mprs.baselines.benchmarl_bridge.options import check_model_overrides, check_reward_scale, check_task_overrides
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.experiments import methods
from sb3_mprs.experiments.overrides import check_algo_overrides, parse_algorithm_overrides, parse_overrides
from sb3_mprs.shaping.config import shaping_takes_effect


def world_config(scenario: str, env: Sequence[str]) -> SearchConfig:
    """The world of ``--scenario`` with the ``--env`` pairs (``ValueError`` for a bad pair)."""
    from sb3_mprs.envs.config import make_config

    try:
        return make_config(scenario, **parse_overrides(env, "--env"))
    except TypeError as err:
        raise ValueError(str(err)) from err


def heuristic_options(policy: str, pairs: Sequence[str]) -> dict[str, Any]:
    """The ``--heuristic`` pairs of ``policy``, parsed and checked (``ValueError``; none for a model zip)."""
    options = parse_overrides(pairs, "--heuristic")
    if not options:
        return options
    if policy not in methods.keys(methods.HEURISTIC):
        raise ValueError(
            f"--heuristic applies to a heuristic ({', '.join(methods.keys(methods.HEURISTIC))}), not to {policy!r}"
        )
    methods.get(policy).check_options(options, "--heuristic {key}")
    return options


def shaping_methods() -> tuple[str, ...]:
    """The shaping presets whose shaping is on (``mprs``, ``no_warmup``, ... but not ``none`` or ``ippo``)."""
    from sb3_mprs.shaping.config import PRESETS

    return tuple(key for key, (config, _) in PRESETS.items() if config.enabled)


@dataclass(frozen=True, kw_only=True)
class OverrideOptions:
    """The ``KEY=VALUE`` options of the subcommands that make runs (``train``, ``reproduce``): their spec's overrides.

    Values are JSON (``--env grid_size=6 outward_bias=0``, ``--benchmarl lr=0.0003``); a value that is not
    JSON is a string.  An override makes runs of their own, with other run ids.
    """

    env: tuple[str, ...] = ()
    """SearchConfig overrides of the runs, KEY=VALUE (grid_size=6, outward_bias=0, ...): new runs, other ids"""
    algo: tuple[str, ...] = ()
    """MPRSPPO arguments of the SB3 runs, KEY=VALUE (learning_rate, n_steps, batch_size, feature_norm=true, action_prior=2, features_extractor=map, warm_start=greedy, ...): new runs, other ids"""  # noqa: E501
    shaping: tuple[str, ...] = ()
    """ShapingConfig overrides of the SB3 runs, KEY=VALUE (warmup_rollouts, eta, scale, ...): new runs, other ids"""
    benchmarl: tuple[str, ...] = ()
    """BenchMARL ExperimentConfig fields of the qmix/masac runs, [ALGO.]KEY=VALUE (lr, gamma, off_policy_n_optimizer_steps, ...; qmix.lr=0.0005 for the qmix runs alone, on top of the unprefixed ones): new runs, other ids"""  # noqa: E501
    benchmarl_algo: tuple[str, ...] = ()
    """BenchMARL algorithm config fields of the qmix/masac runs (QmixConfig, MasacConfig), [ALGO.]KEY=VALUE (masac.alpha_init=0.1, masac.discrete_target_entropy_weight=0.5, qmix.mixing_embed_dim=64; ALGO. may be left out when the runs hold one BenchMARL method): new runs of that algorithm, other ids"""  # noqa: E501
    benchmarl_model: tuple[str, ...] = ()
    """BenchMARL MlpConfig fields of the qmix/masac runs, KEY=VALUE (num_cells=[64,64], activation_class=ReLU, ...): new runs, other ids"""  # noqa: E501
    benchmarl_reward_scale: float = 1.0
    """factor on every UAV's training reward for the qmix/masac runs only (> 0; e.g. 0.1 for smaller Q-targets); their evaluations are unscaled, in the world's units; not 1: new runs, other ids"""  # noqa: E501
    heuristic: tuple[str, ...] = ()
    """options of the heuristic runs' policies, KEY=VALUE, each for the methods that take it (scanline: pattern=rings|rows, inset=2; pattern=rows names the Scanline runs made before the rings): new runs, other ids"""  # noqa: E501
    benchmarl_task: tuple[str, ...] = ()
    """the task's own options for the qmix/masac runs, [ALGO.]KEY=VALUE (masac.critic_input=state|observations|augmented: what the MASAC critic (or QMIX's mixer) reads; env_backend=batched|pettingzoo; ALGO. may be left out when the runs hold one BenchMARL method); an option at its default names the same run, any other value new runs, other ids"""  # noqa: E501

    def reward_scale(self) -> float:
        """``--benchmarl-reward-scale``, checked."""
        return check_reward_scale(self.benchmarl_reward_scale, "--benchmarl-reward-scale")

    def benchmarl_option_given(self) -> str | None:
        """The first BenchMARL option given (a reward scale other than 1 counts), or ``None``."""
        scale = self.reward_scale()
        for option, given in (
            ("--benchmarl", self.benchmarl),
            ("--benchmarl-algo", self.benchmarl_algo),
            ("--benchmarl-model", self.benchmarl_model),
            ("--benchmarl-reward-scale", scale != 1.0),
            ("--benchmarl-task", self.benchmarl_task),
        ):
            if given:
                return option
        return None

    def check_shaping_applies(self, run_methods: Sequence[str], where: str) -> None:
        """``ValueError`` when ``--shaping`` is given and changes how none of ``run_methods`` trains
        (:func:`~sb3_mprs.shaping.config.shaping_takes_effect`): it would only give the runs other ids.

        :param run_methods: the methods of the command's runs
        :param where: how the message names them (``"--method none"``)
        """
        if not self.shaping:
            return
        overrides = parse_overrides(self.shaping, "--shaping")
        if any(shaping_takes_effect(method, overrides) for method in run_methods):
            return
        from sb3_mprs.shaping.config import PRESETS

        off = [method for method in run_methods if method in PRESETS]
        raise ValueError(
            f"--shaping {' '.join(self.shaping)} has no effect on {where}: the shaping of {', '.join(off)} is off (no "
            f"potential fields to fuse), so the runs would train as without it, under other run ids; drop --shaping, "
            f"or run a method that shapes ({', '.join(shaping_methods())})"
        )

    def experiment_overrides(self, algorithms: Sequence[str]) -> dict[str, Any]:
        """``--benchmarl``'s pairs: an unprefixed field for every BenchMARL run, ``<algorithm>.<field>`` under the
        algorithm's name, for its runs alone (:attr:`.ExperimentSpec.benchmarl_overrides`)."""
        shared = [item for item in self.benchmarl if "." not in item.partition("=")[0]]
        own = [item for item in self.benchmarl if "." in item.partition("=")[0]]
        out: dict[str, Any] = check_benchmarl_overrides(parse_overrides(shared, "--benchmarl"))
        per_algorithm = parse_algorithm_overrides(
            own, "--benchmarl", algorithms, check=lambda fields, name: check_benchmarl_overrides(fields)
        )
        return {**out, **per_algorithm}

    def spec_overrides(self, algorithms: Sequence[str]) -> dict[str, Any]:
        """The override fields of the spec, parsed and checked (``env_overrides``, ``algo_overrides``, ...).

        :param algorithms: the BenchMARL methods of the runs (``--benchmarl-algo``'s keys name one of them)
        :return: keyword arguments of an :class:`~sb3_mprs.experiments.ExperimentSpec`, whose
            ``benchmarl_algorithm_overrides`` and ``benchmarl_task_overrides`` are per algorithm (a
            :class:`~sb3_mprs.experiments.RunSpec` takes its method's entry)
        """
        return {
            "env_overrides": parse_overrides(self.env, "--env"),
            "algo_overrides": check_algo_overrides(parse_overrides(self.algo, "--algo"), "--algo {key}"),
            "shaping_overrides": parse_overrides(self.shaping, "--shaping"),
            "benchmarl_overrides": self.experiment_overrides(algorithms),
            "benchmarl_algorithm_overrides": parse_algorithm_overrides(
                self.benchmarl_algo, "--benchmarl-algo", algorithms
            ),
            "benchmarl_model_overrides": check_model_overrides(
                parse_overrides(self.benchmarl_model, "--benchmarl-model"), "--benchmarl-model"
            ),
            "benchmarl_reward_scale": self.reward_scale(),
            "heuristic_overrides": parse_overrides(self.heuristic, "--heuristic"),
            "benchmarl_task_overrides": parse_algorithm_overrides(
                self.benchmarl_task, "--benchmarl-task", algorithms, check=check_task_overrides
            ),
        }


KEY_VALUE_OPTIONS: tuple[str, ...] = tuple(
    "--" + f.name.replace("_", "-") for f in dataclasses.fields(OverrideOptions) if f.default == ()
)
"""The options that take KEY=VALUE pairs.  Given twice, tyro would keep only the last one's pairs, silently."""
