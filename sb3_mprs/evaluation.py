"""``evaluate``: one evaluation API for trained models, heuristics and callables.

Every UAV acts on its own ``"local"`` observation only: an SB3 model gets the local batch with
the ``"state"`` entry zeroed (a centralised-critic policy never reads it to act; a policy that
does is not decentralised and is scored as such).  Episodes are seeded ``seed, seed+1, ...``,
so two policies evaluated with the same seed face the same target starts.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from sb3_mprs.envs.config import SearchConfig, make_config
from sb3_mprs.envs.uav_search import UAVSearchEnv

METRICS = (
    "detection_rate",
    "global_return",
    "episode_length",
    "first_detection_step",
    "false_confirmations",
    "objective",
)
"""The per-episode metrics :func:`evaluate` summarises (mean and 95% bootstrap CI each)."""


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


def objective(first_detection_steps: list[int] | np.ndarray, max_steps: int) -> float:
    """The paper's task objective: finds within the horizon minus the normalised sum of first-detection times.

    ``sum_j I(t_j <= T) - sum_j t_j / T`` with a target never found counted at ``t_j = T``
    (it contributes ``0 - 1``), so the objective lies in ``[-n_targets, n_targets)``.
    """
    t = np.asarray(first_detection_steps, dtype=np.float64)
    found = t >= 0
    times = np.where(found, t, max_steps)
    return float(found.sum() - times.sum() / max_steps)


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


def _actor(policy: Any, deterministic: bool) -> Callable[[dict[str, np.ndarray]], np.ndarray]:
    """Turn a model, a heuristic or a callable into ``f({"local": (N, L), "state": zeros}) -> actions (N,)``."""
    if hasattr(policy, "predict"):

        def act(obs: dict[str, np.ndarray]) -> np.ndarray:
            actions, _ = policy.predict(obs, deterministic=deterministic)
            return np.asarray(actions).reshape(-1)

        return act
    if callable(policy):
        return lambda obs: np.asarray(policy(obs["local"])).reshape(-1)
    raise TypeError(
        f"policy must have SB3's predict(obs, state, episode_start, deterministic) or be a callable "
        f"local_obs_batch -> actions, got {type(policy).__name__}"
    )


def run_episode(env: UAVSearchEnv, act: Callable[[dict[str, np.ndarray]], np.ndarray], seed: int) -> dict[str, Any]:
    """One episode; returns the episode's metrics row."""
    obs, _ = env.reset(seed=seed)
    agents = env.possible_agents
    zeros = np.zeros((len(agents), env.state_space.shape[0]), dtype=np.float32)
    metrics: dict[str, Any] = {}
    while env.agents:
        local = np.stack([obs[a]["local"] for a in agents])
        actions = act({"local": local, "state": zeros})
        if actions.shape != (len(agents),):
            raise ValueError(f"the policy returned actions of shape {actions.shape}, expected ({len(agents)},)")
        obs, _, _, _, infos = env.step({a: int(u) for a, u in zip(agents, actions, strict=True)})
        if not env.agents:
            metrics = infos[agents[0]]["search"]
    steps = np.asarray(metrics["first_detection_steps"])
    found_steps = steps[steps >= 0]
    return {
        "seed": seed,
        "detection_rate": metrics["detection_rate"],
        "global_return": metrics["global_return"],
        "episode_length": metrics["episode_length"],
        "first_detection_step": float(found_steps.mean()) if found_steps.size else None,
        "false_confirmations": metrics["false_confirmations"],
        "objective": objective(steps, env.config.max_steps),
        "n_found": metrics["n_found"],
        "n_escaped": metrics["n_escaped"],
    }


def evaluate(
    policy: Any,
    scenario_or_config: str | SearchConfig = "4v6",
    n_episodes: int = 100,
    seed: int = 0,
    deterministic: bool = True,
    **overrides: Any,
) -> EvaluationResult:
    """Score a policy on the search world.

    :param policy: an ``MPRSPPO``/``PPO`` model, a heuristic from :mod:`sb3_mprs.baselines`
        (anything with SB3's ``predict``), or a callable ``local_obs_batch (N, L) -> actions (N,)``
    :param scenario_or_config: a scenario name or a :class:`SearchConfig`
    :param n_episodes: episodes, seeded ``seed .. seed + n_episodes - 1``
    :param seed: first episode seed
    :param deterministic: greedy actions (passed to ``predict``)
    :param overrides: :class:`SearchConfig` fields to override
    :return: an :class:`EvaluationResult`
    """
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, int) or n_episodes < 1:
        raise ValueError(f"n_episodes must be an int >= 1, got {n_episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    config = make_config(scenario_or_config, **overrides)
    env = UAVSearchEnv(config)
    act = _actor(policy, deterministic)
    episodes = [run_episode(env, act, seed + e) for e in range(n_episodes)]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no silent NaN in a summary
        summary = summarise(episodes, seed=seed)
    return EvaluationResult(episodes=episodes, summary=summary)
