"""``evaluate``: one evaluation API for trained models, heuristics and callables.

Each episode is :func:`sb3_mprs.rollout.run_episode` (or, for a model, many at once with the same rows:
:func:`sb3_mprs.rollout.run_episodes`): every UAV acts on its own ``"local"``
observation only, the policy being called through SB3's ``predict`` with the ``"state"`` entry
zeroed (see :mod:`sb3_mprs.rollout`).  Episodes are seeded ``seed, seed+1, ...``, so two policies
evaluated with the same seed face the same target starts.  A privileged policy that needs the env
(:class:`~sb3_mprs.baselines.OraclePolicy`, the ceiling that sees the targets) is handed it by
:func:`~sb3_mprs.rollout.run_episode` after each reset, so it is evaluated like any other.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from sb3_mprs._validation import SEED_MAX, check_bool, check_int
from sb3_mprs.envs.config import SearchConfig, make_config
from sb3_mprs.envs.uav_search import UAVSearchEnv
from sb3_mprs.rollout import PolicyLike, acts_on_teams, as_policy, objective, run_episode, run_episodes

__all__ = [
    "METRICS",
    "EvaluationResult",
    "bootstrap_ci",
    "evaluate",
    "objective",
    "run_episode",
    "summarise",
]

METRICS = (
    "detection_rate",
    "global_return",
    "episode_length",
    "first_detection_step",
    "false_confirmations",
    "objective",
)
"""The per-episode metrics :func:`evaluate` summarises (mean and 95% bootstrap CI each)."""

N_ENVS = 64
"""At most this many episodes are played together by default (:func:`evaluate`'s ``n_envs``)."""


@dataclass(frozen=True)
class EvaluationResult:
    """Per-episode rows and their summary.

    :param episodes: one dict per episode with every metric of :data:`METRICS` (``first_detection_step``
        is the mean step of the episode's finds, ``None`` when nothing was found) plus
        ``n_found``, ``n_escaped`` and ``seed``
    :param summary: ``{metric: {"mean", "ci_low", "ci_high", "n"}}``, 95% bootstrap CIs
    """

    episodes: list[dict[str, Any]]
    summary: dict[str, dict[str, float]]

    def row(self, metric: str) -> str:
        """``mean [ci_low, ci_high]`` of one metric, for tables."""
        s = self.summary[metric]
        return f"{s['mean']:.3f} [{s['ci_low']:.3f}, {s['ci_high']:.3f}]"


def bootstrap_ci(values: np.ndarray, confidence: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap CI of the mean (scipy.stats.bootstrap, 2000 resamples); a constant sample gives a point."""
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        raise ValueError("bootstrap_ci needs at least one value")
    if values.size == 1 or np.ptp(values) == 0.0:
        return float(values[0]), float(values[0])
    res = stats.bootstrap(
        (values,), np.mean, confidence_level=confidence, n_resamples=2000, method="percentile", random_state=seed
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def summarise(episodes: list[dict[str, Any]], seed: int = 0) -> dict[str, dict[str, float]]:
    """Mean and 95% bootstrap CI of every metric over the episodes (missing values skipped, never NaN)."""
    summary: dict[str, dict[str, float]] = {}
    for metric in METRICS:
        values = np.array([e[metric] for e in episodes if e.get(metric) is not None], dtype=np.float64)
        if values.size == 0:
            continue
        low, high = bootstrap_ci(values, seed=seed)
        summary[metric] = {"mean": float(values.mean()), "ci_low": low, "ci_high": high, "n": int(values.size)}
    return summary


def _check_spaces(policy: Any, env: UAVSearchEnv) -> None:
    """``ValueError`` when a model's observation space is not this world's (SB3 fails mid-episode, naming neither)."""
    space = getattr(policy, "observation_space", None)
    if space is None or not hasattr(space, "spaces"):
        return
    world = env.observation_space(env.possible_agents[0])
    have = {k: getattr(v, "shape", None) for k, v in space.spaces.items()}
    need = {k: getattr(v, "shape", None) for k, v in world.spaces.items()}
    if have != need:
        c = env.config
        raise ValueError(
            f"the model observes {have}, this world {need} ({c.n_uavs} UAVs, {c.n_targets} targets, {c.grid_size} x "
            f"{c.grid_size} grid, local_obs={c.local_obs!r}): evaluate it on the world it was trained on"
        )


def evaluate(
    policy: PolicyLike,
    scenario_or_config: str | SearchConfig = "4v6",
    n_episodes: int = 100,
    seed: int = 0,
    deterministic: bool = True,
    n_envs: int | None = None,
    **overrides: Any,
) -> EvaluationResult:
    """Score a policy on the search world.

    :param policy: an ``MPRSPPO``/``PPO`` model, a heuristic from :mod:`sb3_mprs.baselines` (the
        oracle too: it is handed the env, :class:`sb3_mprs.rollout.EnvAwarePolicy`), an exported
        actor (anything with SB3's ``predict``: :class:`sb3_mprs.rollout.Policy`), or a callable
        ``local_obs_batch (N, L) -> actions (N,)``
    :param scenario_or_config: a scenario name or a :class:`SearchConfig`
    :param n_episodes: episodes, seeded ``seed .. seed + n_episodes - 1``
    :param seed: first episode seed, in ``[0, 2147483647]`` (train's bound)
    :param deterministic: greedy actions (passed to ``predict``)
    :param n_envs: episodes played together (:func:`sb3_mprs.rollout.run_episodes`: the same rows, faster);
        ``None``: up to :data:`N_ENVS` for a policy that acts on teams (:func:`sb3_mprs.rollout.acts_on_teams`: an
        SB3 model, the BenchMARL policy) with deterministic actions, else 1, one episode at a time
        (:func:`sb3_mprs.rollout.run_episode`)
    :param overrides: :class:`SearchConfig` fields to override
    :return: an :class:`EvaluationResult`
    :raises TypeError: a ``policy`` with neither ``predict`` nor a call, or arguments of the wrong type
    :raises ValueError: ``n_episodes`` not in ``[1, 2147483647]``, ``seed`` not in ``[0, 2147483647]``, ``n_envs``
        not in ``[1, 2147483647]`` or above 1 for a policy that does not act on teams, or actions of the wrong
        shape or range
    """
    check_int("n_episodes", n_episodes, 1, SEED_MAX)
    check_int("seed", seed, 0, SEED_MAX)  # (seed + n_episodes - 1 < 2**32, NumPy's bound, follows)
    seed = int(seed)
    deterministic = check_bool("deterministic", deterministic)
    check_int("n_envs", n_envs, 1, SEED_MAX, allow_none=True)
    actor = as_policy(policy)
    teams = acts_on_teams(policy)
    if n_envs is not None and n_envs > 1 and not teams:
        raise ValueError(
            f"n_envs={n_envs} plays episodes together, which needs a policy that acts on teams (an SB3 model, the "
            f"BenchMARL policy, or one with acts_on_teams = True; see sb3_mprs.rollout.acts_on_teams), not "
            f"{type(policy).__name__}: give n_envs=1 or None"
        )
    config = make_config(scenario_or_config, **overrides)
    env = UAVSearchEnv(config)
    _check_spaces(policy, env)
    together = (min(N_ENVS, n_episodes) if teams and deterministic else 1) if n_envs is None else n_envs
    seeds = range(seed, seed + n_episodes)
    if together > 1:
        episodes = run_episodes(config, actor, seeds, deterministic, together)
    else:
        episodes = [run_episode(env, actor, s, deterministic) for s in seeds]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no silent NaN in a summary
        summary = summarise(episodes, seed=seed)
    return EvaluationResult(episodes=episodes, summary=summary)
