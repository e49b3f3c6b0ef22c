"""A warm start from a planner: behaviour cloning before PPO, and a decaying imitation term after it.

:class:`~sb3_mprs.MPRSPPO` (``warm_start=planner``) runs, before its first PPO rollout:

1. :func:`collect_demonstrations`: the planner flies the training VecEnv for ``steps`` agent-steps
   (they count in the budget: ``num_timesteps`` starts there);
2. :func:`behaviour_clone`: the actor is fitted to the planner's actions by maximum likelihood
   (cross-entropy), after the policy's input normalisers have seen the demonstrations;
3. the first ``critic_rollouts`` PPO updates train the critic only (the actor's parameters are
   frozen), so the advantages that later move the actor come from a critic of the cloned policy;
4. every later PPO update is followed by one pass of a cross-entropy term to the planner's actions
   *on the rollout's own observations* (the planner labels the states the learner visits, as in
   DAgger), with a weight that falls linearly from ``bc_coef`` to 0 over ``decay_steps`` agent-steps.

The planner is any :class:`~sb3_mprs.rollout.Policy` whose ``predict`` reads a batch of raw local
observations (``GreedyBeliefPolicy(config)``); under SB3's ``VecNormalize`` it is given the raw ones.

The demonstrations are made with the VecEnv itself rather than the ``imitation`` library:
``imitation`` 1.0 requires ``stable-baselines3~=2.2`` and ``gymnasium~=0.29``, older than this
package's (SB3 2.3+, Gymnasium 1.x), and its BC trainer adds nothing that the few lines of
:func:`behaviour_clone` do not.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from sb3_mprs.mprs_ppo.arguments import WARM_START_CHECKS, check_warm_start_kwargs

__all__ = ["WarmStartConfig", "behaviour_clone", "collect_demonstrations", "planner_actions"]


@dataclass(frozen=True)
class WarmStartConfig:
    """How :class:`~sb3_mprs.MPRSPPO` starts from a planner (``warm_start_kwargs``)."""

    steps: int = 100_000
    """agent-steps of demonstrations flown by the planner (counted in the training budget; >= 1)"""
    epochs: int = 10
    """passes of behaviour cloning over the demonstrations"""
    batch_size: int = 512
    """minibatch of behaviour cloning and of the imitation term"""
    learning_rate: float = 1e-3
    """Adam learning rate of behaviour cloning (the imitation term uses the PPO optimizer)"""
    critic_rollouts: int = 5
    """first PPO updates with the actor frozen (the critic learns the cloned policy's values)"""
    bc_coef: float = 1.0
    """initial weight of the imitation term after each PPO update (0: none)"""
    decay_steps: int = 1_000_000
    """agent-steps after the warm start over which the imitation weight falls linearly to 0"""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # the one table of checks, torch-free (the command line's too)
            WARM_START_CHECKS[f.name](f"WarmStartConfig.{f.name}", getattr(self, f.name))

    @classmethod
    def build(cls, kwargs: dict[str, Any] | None) -> WarmStartConfig:
        """From ``warm_start_kwargs``; an unknown key is a ``ValueError`` naming the allowed ones."""
        kwargs = dict(kwargs) if isinstance(kwargs, Mapping) else kwargs
        check_warm_start_kwargs("warm_start_kwargs", kwargs, field="WarmStartConfig.{key}")
        return cls(**(kwargs or {}))

    def bc_weight(self, steps_since: int) -> float:
        """The imitation term's weight ``steps_since`` agent-steps after the warm start."""
        return self.bc_coef * max(0.0, 1.0 - steps_since / self.decay_steps)


def _raw_local(env: VecEnv, obs: dict[str, np.ndarray]) -> np.ndarray:
    """The local observations as the env made them (``VecNormalize`` keeps the originals)."""
    while isinstance(env, VecNormalize) or hasattr(env, "venv"):
        if isinstance(env, VecNormalize):
            return env.get_original_obs()["local"]  # type: ignore[index]
        env = env.venv  # type: ignore[attr-defined]
    return obs["local"]


def planner_actions(planner: Any, local: np.ndarray) -> np.ndarray:
    """The planner's deterministic actions ``(B,)`` for raw local observations ``(B, L)``."""
    actions, _ = planner.predict(local, deterministic=True)
    actions = np.asarray(actions, dtype=np.int64).reshape(-1)
    if actions.shape != (len(local),):
        raise ValueError(
            f"the warm-start planner returned actions of shape {actions.shape} for {len(local)} observations"
        )
    return actions


def collect_demonstrations(
    env: VecEnv, planner: Any, n_agent_steps: int
) -> tuple[dict[str, np.ndarray], np.ndarray, int]:
    """Fly the planner in ``env`` for at least ``n_agent_steps`` agent-steps (whole VecEnv steps).

    :return: the observations the policy sees (``{key: (M, ...)}``), the planner's actions ``(M,)``,
        and the agent-steps flown (``M``, a multiple of ``env.num_envs``)
    """
    n_steps = -(-n_agent_steps // env.num_envs)
    obs: Any = env.reset()
    if not isinstance(obs, dict) or "local" not in obs:
        raise TypeError("the warm start needs Dict observations with a 'local' entry (make_vec_env's)")
    stored: dict[str, list[np.ndarray]] = {k: [] for k in obs}
    actions: list[np.ndarray] = []
    try:
        planner_actions(planner, _raw_local(env, obs))
    except (ValueError, TypeError, KeyError) as err:
        raise ValueError(
            f"warm_start: the planner {planner!r} cannot read this env's local observations ({err}); the search "
            "heuristics read the rich local observation (SearchConfig.local_obs='rich') only"
        ) from err
    for _ in range(n_steps):
        act = planner_actions(planner, _raw_local(env, obs))
        for k, v in obs.items():
            stored[k].append(np.array(v, copy=True))
        actions.append(act)
        obs, _, _, _ = env.step(act)
    batch = {k: np.concatenate(v) for k, v in stored.items()}
    return batch, np.concatenate(actions), n_steps * env.num_envs


def _log_likelihood(policy: Any, obs: dict[str, th.Tensor], actions: th.Tensor) -> th.Tensor:
    return policy.get_distribution(obs).log_prob(actions)


def behaviour_clone(
    policy: Any,
    observations: dict[str, np.ndarray],
    actions: np.ndarray,
    config: WarmStartConfig,
    seed: int | None = None,
) -> dict[str, float]:
    """Fit the actor of ``policy`` to ``actions`` by maximum likelihood (Adam, minibatches).

    The policy's input normalisers (``update_statistics``) see the demonstrations first, so the
    clone is fitted on the inputs it will act on.

    :return: ``{"bc/loss": final epoch's mean negative log-likelihood, "bc/accuracy": share of the
        demonstrations whose most likely action is the planner's}``
    """
    device = policy.device
    obs = {k: th.as_tensor(v, device=device).float() for k, v in observations.items()}
    acts = th.as_tensor(actions, device=device).long()
    if getattr(policy, "feature_norm", False) and hasattr(policy, "update_statistics"):
        policy.update_statistics(obs)
    optimizer = th.optim.Adam(actor_parameters(policy), lr=config.learning_rate)
    rng = np.random.default_rng(seed)
    n = len(acts)
    policy.set_training_mode(True)
    loss_sum = 0.0
    for _ in range(config.epochs):
        order = th.as_tensor(rng.permutation(n), device=device)
        loss_sum, batches = 0.0, 0
        for start in range(0, n, config.batch_size):
            idx = order[start : start + config.batch_size]
            loss = -_log_likelihood(policy, {k: v[idx] for k, v in obs.items()}, acts[idx]).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            loss_sum, batches = loss_sum + float(loss.detach()), batches + 1
        loss_sum /= max(batches, 1)
    policy.set_training_mode(False)
    with th.no_grad():
        correct = 0
        for start in range(0, n, 4096):
            sl = slice(start, start + 4096)
            dist = policy.get_distribution({k: v[sl] for k, v in obs.items()})
            correct += int((dist.get_actions(deterministic=True) == acts[sl]).sum())
    return {"bc/loss": loss_sum, "bc/accuracy": correct / n}


def _is_critic(name: str) -> bool:
    return name.startswith(("vf_features_extractor", "mlp_extractor.value_net", "value_net"))


def actor_parameters(policy: Any) -> list[th.nn.Parameter]:
    """The parameters of the actor (everything but the critic's extractor, MLP and value head)."""
    return [p for name, p in policy.named_parameters() if not _is_critic(name)]


def imitation_step(
    policy: Any,
    observations: dict[str, th.Tensor],
    actions: th.Tensor,
    weight: float,
    batch_size: int,
    max_grad_norm: float,
    rng: np.random.Generator,
) -> float:
    """One pass of ``weight`` x the cross-entropy to ``actions`` over ``observations``, with the policy's optimizer.

    :return: the pass's mean cross-entropy
    """
    n = len(actions)
    order = th.as_tensor(rng.permutation(n), device=actions.device)
    total, batches = 0.0, 0
    for start in range(0, n, batch_size):
        idx = order[start : start + batch_size]
        loss = -_log_likelihood(policy, {k: v[idx] for k, v in observations.items()}, actions[idx]).mean()
        policy.optimizer.zero_grad()
        (weight * loss).backward()
        th.nn.utils.clip_grad_norm_(policy.parameters(), max_grad_norm)
        policy.optimizer.step()
        total, batches = total + float(loss.detach()), batches + 1
    return total / max(batches, 1)


def imitation_update(model: Any) -> None:
    """One pass of ``model``'s (an :class:`~sb3_mprs.MPRSPPO`) decaying cross-entropy to the planner's actions on
    its rollout's observations, after a PPO update."""
    from sb3_mprs.shaping.callback import unnormalized

    weight = model.warm_start_config.bc_weight(model.num_timesteps - model._warm_start_end)
    model.logger.record("bc/weight", weight)
    if weight <= 0:
        return
    buffer = model.rollout_buffer
    n = buffer.buffer_size * buffer.n_envs
    stored: Any = buffer.observations  # a DictRolloutBuffer's
    observations = {k: v.reshape(n, -1) for k, v in stored.items()}
    raw_local = unnormalized(model.get_vec_normalize_env(), "local", observations["local"])
    labels = planner_actions(model.warm_start, raw_local)
    batch = {k: th.as_tensor(v, device=model.device).float() for k, v in observations.items()}
    loss = imitation_step(
        model.policy,
        batch,
        th.as_tensor(labels, device=model.device),
        weight,
        model.warm_start_config.batch_size,
        model.max_grad_norm,
        np.random.default_rng(model.num_timesteps),
    )
    model.logger.record("bc/imitation_loss", loss)
